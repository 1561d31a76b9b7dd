-- difluxd database schema, version 5: stable ids for the central store.
--
-- Every observation, result and attempt gets a UUID (version 4, random), so that a copy of
-- the station's rows elsewhere (the network's central store) names them independently of
-- SQLite's row numbers. Rows stored before this version get theirs here; new rows get theirs
-- from the triggers below as they are inserted, and a UUID once given never changes. Sets,
-- readings, planned positions and quality flags are named through their observation or
-- result (set index, sequence number).
--
-- The UUID expression is written out in each statement: SQLite has no user functions, and a
-- shared view read through a subquery may be evaluated once per statement, which would give
-- every backfilled row the same UUID; random functions in the statement itself run per row.
ALTER TABLE observations ADD COLUMN uuid TEXT;
ALTER TABLE results ADD COLUMN uuid TEXT;
ALTER TABLE attempts ADD COLUMN uuid TEXT;

UPDATE observations SET uuid =
        lower(hex(randomblob(4))) || '-' || lower(hex(randomblob(2))) || '-4'
        || substr(lower(hex(randomblob(2))), 2) || '-'
        || substr('89ab', 1 + (abs(random()) % 4), 1) || substr(lower(hex(randomblob(2))), 2)
        || '-' || lower(hex(randomblob(6)));
UPDATE results SET uuid =
        lower(hex(randomblob(4))) || '-' || lower(hex(randomblob(2))) || '-4'
        || substr(lower(hex(randomblob(2))), 2) || '-'
        || substr('89ab', 1 + (abs(random()) % 4), 1) || substr(lower(hex(randomblob(2))), 2)
        || '-' || lower(hex(randomblob(6)));
UPDATE attempts SET uuid =
        lower(hex(randomblob(4))) || '-' || lower(hex(randomblob(2))) || '-4'
        || substr(lower(hex(randomblob(2))), 2) || '-'
        || substr('89ab', 1 + (abs(random()) % 4), 1) || substr(lower(hex(randomblob(2))), 2)
        || '-' || lower(hex(randomblob(6)));

CREATE UNIQUE INDEX observations_uuid ON observations (uuid);
CREATE UNIQUE INDEX results_uuid ON results (uuid);
CREATE UNIQUE INDEX attempts_uuid ON attempts (uuid);

CREATE TRIGGER observations_new_uuid AFTER INSERT ON observations WHEN NEW.uuid IS NULL
BEGIN
    UPDATE observations SET uuid =
        lower(hex(randomblob(4))) || '-' || lower(hex(randomblob(2))) || '-4'
        || substr(lower(hex(randomblob(2))), 2) || '-'
        || substr('89ab', 1 + (abs(random()) % 4), 1) || substr(lower(hex(randomblob(2))), 2)
        || '-' || lower(hex(randomblob(6)))
    WHERE id = NEW.id;
END;
CREATE TRIGGER results_new_uuid AFTER INSERT ON results WHEN NEW.uuid IS NULL
BEGIN
    UPDATE results SET uuid =
        lower(hex(randomblob(4))) || '-' || lower(hex(randomblob(2))) || '-4'
        || substr(lower(hex(randomblob(2))), 2) || '-'
        || substr('89ab', 1 + (abs(random()) % 4), 1) || substr(lower(hex(randomblob(2))), 2)
        || '-' || lower(hex(randomblob(6)))
    WHERE id = NEW.id;
END;
CREATE TRIGGER attempts_new_uuid AFTER INSERT ON attempts WHEN NEW.uuid IS NULL
BEGIN
    UPDATE attempts SET uuid =
        lower(hex(randomblob(4))) || '-' || lower(hex(randomblob(2))) || '-4'
        || substr(lower(hex(randomblob(2))), 2) || '-'
        || substr('89ab', 1 + (abs(random()) % 4), 1) || substr(lower(hex(randomblob(2))), 2)
        || '-' || lower(hex(randomblob(6)))
    WHERE id = NEW.id;
END;

-- Once given, a UUID is the row's name for good.
CREATE TRIGGER observations_uuid_fixed BEFORE UPDATE OF uuid ON observations
    WHEN OLD.uuid IS NOT NULL AND NEW.uuid IS NOT OLD.uuid
BEGIN
    SELECT RAISE(ABORT, 'an observation''s uuid never changes');
END;
CREATE TRIGGER results_uuid_fixed BEFORE UPDATE OF uuid ON results
    WHEN OLD.uuid IS NOT NULL AND NEW.uuid IS NOT OLD.uuid
BEGIN
    SELECT RAISE(ABORT, 'a result''s uuid never changes');
END;
CREATE TRIGGER attempts_uuid_fixed BEFORE UPDATE OF uuid ON attempts
    WHEN OLD.uuid IS NOT NULL AND NEW.uuid IS NOT OLD.uuid
BEGIN
    SELECT RAISE(ABORT, 'an attempt''s uuid never changes');
END;

-- difluxd database schema, version 6: every imported file, by its content.
--
-- A manual DI file is imported once: its SHA-256 is the key, so a second import of the same
-- content, under any name, finds the observation the first one stored. The file name is the
-- one it was first imported from, for the message that says so.
CREATE TABLE imports (
    content_sha256 TEXT PRIMARY KEY CHECK (length(content_sha256) = 64),
    observation_id INTEGER NOT NULL REFERENCES observations (id),
    file           TEXT NOT NULL,
    imported_at    TEXT NOT NULL
);
CREATE INDEX imports_observation ON imports (observation_id);

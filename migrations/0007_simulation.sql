-- difluxd database schema, version 7: a simulation's database says so.
--
-- Observations of the simulated instrument and of the real one never share a database. The
-- first simulated run (`difluxd observe --simulate`, `run --simulate`) on a new or empty
-- database writes this one row; a simulated run refuses a database without it that holds
-- anything (observations, attempts, a daemon's state), and a run on the real instrument
-- refuses a database with it. A database made before this version has no row: a station's
-- stays a station's, and a simulation's of that time is refused by simulated runs too (its
-- observations cannot be told from real ones).
CREATE TABLE simulation (
    id        INTEGER PRIMARY KEY CHECK (id = 1),
    marked_at TEXT NOT NULL                -- when the first simulated run claimed it
);

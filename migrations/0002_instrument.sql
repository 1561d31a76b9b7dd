-- difluxd database schema, version 2: which instrument made an observation.
--
-- The automatic theodolite's observations and manual DI measurements (imported from MagPy's
-- DI text format) live side by side, so that the two can be compared. Every observation made
-- before this column existed was made by the automatic instrument.
ALTER TABLE observations ADD COLUMN instrument TEXT NOT NULL DEFAULT 'automatic'
    CHECK (length(instrument) BETWEEN 1 AND 64);
CREATE INDEX observations_instrument ON observations (instrument, started_at);

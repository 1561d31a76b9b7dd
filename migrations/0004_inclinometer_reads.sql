-- difluxd database schema, version 4: how many inclinometer readings each reading's dips average.
--
-- The station reads the inclinometer throughout the fluxgate's averaging and stores the mean
-- dips; this column says how many readings they average. Readings stored before it existed
-- took one inclinometer reading after the fluxgate's, and read as NULL.
ALTER TABLE readings ADD COLUMN inclinometer_reads INTEGER
    CHECK (inclinometer_reads IS NULL OR inclinometer_reads >= 1);

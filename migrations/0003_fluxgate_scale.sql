-- difluxd database schema, version 3: the fluxgate scale value of each result.
--
-- Sets may carry scale readings (kind 'scale': the working axis turned a known angle across a
-- position's null), from which the reduction measures the probe's scale value. Every result
-- records the scale value it used; its uncertainty is present only when it was measured.
-- Results computed before this column existed assumed a scale value of 1 and read as NULL.
ALTER TABLE results ADD COLUMN fluxgate_scale REAL
    CHECK (fluxgate_scale IS NULL OR fluxgate_scale BETWEEN 0.5 AND 1.5);
ALTER TABLE results ADD COLUMN sigma_fluxgate_scale REAL;

-- The central store, version 2: a station role's row-level security finds its station once
-- per statement instead of once per row.
--
-- Version 1's policies compare each row's station with diflux_station_code(), a function
-- PostgreSQL cannot inline, so every row a station inserts or reads ran the function's own
-- query on `stations`. As a scalar subquery the same condition is an init plan, evaluated
-- once per statement and then a constant; what each role may read and insert is unchanged.
DO $$
DECLARE
    t text;
BEGIN
    FOREACH t IN ARRAY ARRAY['observations', 'plans', 'plan_positions', 'sets', 'readings',
                             'results', 'quality_flags', 'attempts']
    LOOP
        EXECUTE format('ALTER POLICY own_rows_read ON %I '
                       'USING (station = (SELECT diflux_station_code()))', t);
        EXECUTE format('ALTER POLICY own_rows_insert ON %I '
                       'WITH CHECK (station = (SELECT diflux_station_code()))', t);
    END LOOP;
END
$$;

-- The network's central store, version 1: every station's observations, as each station's
-- SQLite database holds them (migrations/ at the repository root), in one PostgreSQL database.
--
-- Every row carries its station (the IAGA code) and is named by stable ids the station gave
-- it: an observation, a result and an attempt by their UUIDs; a set, a reading, a planned
-- position and a quality flag by their observation or result and their index. Nothing
-- depends on the stations' row numbers. Instants are timestamptz (the stations store them to
-- the microsecond, which timestamptz keeps), angles radians (_rad), fields nT (_nt).
--
-- Rows are only ever added: a station's sync inserts what the store does not hold yet, and a
-- reprocess at the station adds results beside the older ones. Only observations that ended
-- (complete, aborted or failed) are sent, so no row here changes state.
--
-- Roles: each station logs in as its own role, a member of diflux_station, registered in
-- `stations`; row-level security lets it read and insert its own rows only, and it may
-- neither update nor delete any. diflux_reader reads everything (the network's views).

-- Roles belong to the whole server, not to one database: another database of the same
-- server may have created them, even at the same moment.
DO $$
DECLARE
    r text;
BEGIN
    FOREACH r IN ARRAY ARRAY['diflux_station', 'diflux_reader']
    LOOP
        BEGIN
            EXECUTE format('CREATE ROLE %I NOLOGIN', r);
        EXCEPTION WHEN duplicate_object OR unique_violation THEN
            NULL;
        END;
    END LOOP;
END
$$;

-- The stations of the network and the role each one logs in as.
CREATE TABLE stations (
    code          text PRIMARY KEY CHECK (code ~ '^[A-Z]{3}$'),   -- IAGA code
    role          text NOT NULL UNIQUE,
    name          text,
    registered_at timestamptz NOT NULL DEFAULT now()
);

-- One row per observation that ended at its station.
CREATE TABLE observations (
    station           text NOT NULL REFERENCES stations (code),
    uuid              uuid NOT NULL,
    station_row       bigint NOT NULL,      -- the station's own row number, shown in exports
    scheduled_at      timestamptz,          -- the scheduled run it served; NULL when manual
    trigger           text NOT NULL
                      CHECK (trigger IN ('schedule', 'retry', 'catch-up', 'postponed', 'manual')),
    attempt           integer NOT NULL CHECK (attempt >= 1),
    started_at        timestamptz NOT NULL,
    ended_at          timestamptz,          -- NULL when a crash aborted it
    status            text NOT NULL CHECK (status IN ('complete', 'aborted', 'failed')),
    reason            text,                 -- why it failed or was aborted
    instrument        text NOT NULL CHECK (length(instrument) BETWEEN 1 AND 64),
    config_text       text NOT NULL,        -- the whole configuration file it ran with
    software_version  text NOT NULL,
    instrument_time_s double precision,
    moves             integer,
    received_at       timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (station, uuid),
    CHECK (status <> 'complete' OR (ended_at IS NOT NULL AND instrument_time_s IS NOT NULL))
);
-- A station's last observation, and its observations of a period.
CREATE INDEX observations_station_started ON observations (station, started_at);

-- The plan a complete observation followed.
CREATE TABLE plans (
    station               text NOT NULL,
    observation_uuid      uuid NOT NULL,
    basis                 text NOT NULL CHECK (basis IN ('last-baseline', 'configured')),
    predicted_d_rad       double precision NOT NULL,
    predicted_i_rad       double precision NOT NULL,
    sets                  integer NOT NULL CHECK (sets >= 1),
    readings_per_position integer NOT NULL CHECK (readings_per_position >= 1),
    PRIMARY KEY (station, observation_uuid),
    FOREIGN KEY (station, observation_uuid) REFERENCES observations (station, uuid)
        ON DELETE CASCADE
);

-- The target angles of every planned stop, in the plan's order.
CREATE TABLE plan_positions (
    station          text NOT NULL,
    observation_uuid uuid NOT NULL,
    seq              integer NOT NULL,      -- order of the stop within the plan
    set_index        integer NOT NULL,
    position         text NOT NULL,
    phi_rad          double precision NOT NULL,
    beta_rad         double precision NOT NULL,
    PRIMARY KEY (station, observation_uuid, seq),
    FOREIGN KEY (station, observation_uuid) REFERENCES plans (station, observation_uuid)
        ON DELETE CASCADE
);

-- One row per measured set.
CREATE TABLE sets (
    station          text NOT NULL,
    observation_uuid uuid NOT NULL,
    set_index        integer NOT NULL,
    station_row      bigint NOT NULL,       -- the station's own row number, shown in exports
    started_at       timestamptz NOT NULL,
    ended_at         timestamptz NOT NULL,
    PRIMARY KEY (station, observation_uuid, set_index),
    FOREIGN KEY (station, observation_uuid) REFERENCES observations (station, uuid)
        ON DELETE CASCADE
);

-- Every raw reading of a set, as measured.
CREATE TABLE readings (
    station            text NOT NULL,
    observation_uuid   uuid NOT NULL,
    set_index          integer NOT NULL,
    seq                integer NOT NULL,
    position           text NOT NULL,
    kind               text NOT NULL
                       CHECK (kind IN ('mark', 'declination', 'inclination', 'scale')),
    started_at         timestamptz NOT NULL,
    ended_at           timestamptz NOT NULL,
    phi_rad            double precision NOT NULL,
    beta_rad           double precision NOT NULL,
    fluxgate_mean_nt   double precision,
    fluxgate_std_nt    double precision,
    fluxgate_n         integer,
    dip_along_rad      double precision,
    dip_across_rad     double precision,
    inclinometer_reads integer,
    tilt_a_rad         double precision,
    tilt_b_rad         double precision,
    var_orientation    text CHECK (var_orientation IN ('HEZ', 'XYZ')),
    var_h_x_nt         double precision,
    var_e_y_nt         double precision,
    var_z_nt           double precision,
    scalar_f_nt        double precision,    -- pier difference NOT added
    repointed          boolean NOT NULL,
    detail             text,                -- JSON text, as the station stored it
    PRIMARY KEY (station, observation_uuid, set_index, seq),
    FOREIGN KEY (station, observation_uuid, set_index)
        REFERENCES sets (station, observation_uuid, set_index) ON DELETE CASCADE,
    CHECK ((var_orientation IS NULL) = (var_h_x_nt IS NULL)),
    CHECK ((fluxgate_mean_nt IS NULL) = (fluxgate_n IS NULL))
);

-- Reduction results of a set: every method and algorithm version, in the order the station
-- stored them (seq); the last of a set is its current result.
CREATE TABLE results (
    station              text NOT NULL,
    uuid                 uuid NOT NULL,
    station_row          bigint NOT NULL,     -- the station's own row number, shown in exports
    observation_uuid     uuid NOT NULL,
    set_index            integer NOT NULL,
    method               text NOT NULL,
    seq                  integer NOT NULL,    -- place among the set's results, 0 the first
    algorithm_version    text NOT NULL,
    computed_at          timestamptz NOT NULL,
    reference_time       timestamptz NOT NULL,
    d_rad                double precision NOT NULL,
    i_rad                double precision NOT NULL,
    f_nt                 double precision NOT NULL,
    h_nt                 double precision NOT NULL,
    z_nt                 double precision NOT NULL,
    orientation          text NOT NULL CHECK (orientation IN ('HEZ', 'XYZ')),
    baseline_h_nt        double precision,
    baseline_d_rad       double precision,
    baseline_x_nt        double precision,
    baseline_y_nt        double precision,
    baseline_z_nt        double precision NOT NULL,
    baseline_f_nt        double precision,
    s0_nt                double precision,
    delta_h_nt           double precision,
    epsilon_z_nt         double precision,
    s0_d_nt              double precision,
    s0_i_nt              double precision,
    epsilon_z_d_nt       double precision,
    epsilon_z_i_nt       double precision,
    residual_rms_nt      double precision,
    tilt_a_rad           double precision,
    tilt_b_rad           double precision,
    sigma_d_rad          double precision,
    sigma_i_rad          double precision,
    sigma_s0_nt          double precision,
    sigma_delta_h_nt     double precision,
    sigma_epsilon_z_nt   double precision,
    fluxgate_scale       double precision,
    sigma_fluxgate_scale double precision,
    received_at          timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (station, uuid),
    UNIQUE (station, observation_uuid, set_index, method, algorithm_version),
    UNIQUE (station, observation_uuid, set_index, seq),
    FOREIGN KEY (station, observation_uuid, set_index)
        REFERENCES sets (station, observation_uuid, set_index) ON DELETE CASCADE,
    CHECK (
        (orientation = 'HEZ' AND baseline_h_nt IS NOT NULL AND baseline_d_rad IS NOT NULL
            AND baseline_x_nt IS NULL AND baseline_y_nt IS NULL)
        OR (orientation = 'XYZ' AND baseline_x_nt IS NOT NULL AND baseline_y_nt IS NOT NULL
            AND baseline_h_nt IS NULL AND baseline_d_rad IS NULL)
    )
);
-- A station's results of a period (a station-year of baselines).
CREATE INDEX results_station_reference ON results (station, reference_time);

-- Quality flags raised on a result, in the order the station stored them.
CREATE TABLE quality_flags (
    station     text NOT NULL,
    result_uuid uuid NOT NULL,
    seq         integer NOT NULL,
    code        text NOT NULL,
    severity    text NOT NULL CHECK (severity IN ('warning', 'bad')),
    message     text NOT NULL,
    value       double precision,
    limit_value double precision,
    PRIMARY KEY (station, result_uuid, seq),
    FOREIGN KEY (station, result_uuid) REFERENCES results (station, uuid) ON DELETE CASCADE
);

-- Scheduled runs that produced no complete observation.
CREATE TABLE attempts (
    station          text NOT NULL REFERENCES stations (code),
    uuid             uuid NOT NULL,
    scheduled_at     timestamptz,
    at               timestamptz NOT NULL,
    outcome          text NOT NULL CHECK (outcome IN ('failed', 'aborted', 'skipped', 'postponed')),
    stage            text NOT NULL,
    reason           text NOT NULL,
    observation_uuid uuid,
    received_at      timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (station, uuid),
    FOREIGN KEY (station, observation_uuid) REFERENCES observations (station, uuid)
        ON DELETE SET NULL (observation_uuid)
);
-- A station's attempts of a period (the quality of the last week).
CREATE INDEX attempts_station_at ON attempts (station, at);

-- The station whose role is logged in (NULL for any other role).
CREATE FUNCTION diflux_station_code() RETURNS text
    LANGUAGE sql STABLE
    AS $$ SELECT code FROM stations WHERE role = current_user $$;

ALTER TABLE stations ENABLE ROW LEVEL SECURITY;
CREATE POLICY own_station ON stations FOR SELECT TO diflux_station USING (role = current_user);
CREATE POLICY read_all ON stations FOR SELECT TO diflux_reader USING (true);
GRANT SELECT ON stations TO diflux_station, diflux_reader;

DO $$
DECLARE
    t text;
BEGIN
    FOREACH t IN ARRAY ARRAY['observations', 'plans', 'plan_positions', 'sets', 'readings',
                             'results', 'quality_flags', 'attempts']
    LOOP
        EXECUTE format('ALTER TABLE %I ENABLE ROW LEVEL SECURITY', t);
        EXECUTE format('CREATE POLICY own_rows_read ON %I FOR SELECT TO diflux_station '
                       'USING (station = diflux_station_code())', t);
        EXECUTE format('CREATE POLICY own_rows_insert ON %I FOR INSERT TO diflux_station '
                       'WITH CHECK (station = diflux_station_code())', t);
        EXECUTE format('CREATE POLICY read_all ON %I FOR SELECT TO diflux_reader USING (true)', t);
        EXECUTE format('GRANT SELECT, INSERT ON %I TO diflux_station', t);
        EXECUTE format('GRANT SELECT ON %I TO diflux_reader', t);
    END LOOP;
END
$$;

-- The sync checks the schema version before it sends anything.
GRANT SELECT ON _sqlx_migrations TO diflux_station, diflux_reader;

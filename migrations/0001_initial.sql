-- difluxd database schema, version 1.
--
-- Conventions: instants are UTC text in RFC 3339 with exactly six fractional digits
-- ('2026-12-12T01:00:00.000000Z'), so they sort as text; angles are radians (_rad), field
-- values nanotesla (_nt), durations seconds (_s). Raw values are stored as measured: the pier
-- difference is applied in the reduction, never to stored readings.

-- One row per started observation. It is inserted as 'running' when the observation starts;
-- its readings, results and flags are written together with the change to 'complete' in one
-- transaction. 'failed' (a device or data problem) and 'aborted' (shutdown, or found
-- 'running' at start-up after a crash) observations keep no readings.
CREATE TABLE observations (
    id                INTEGER PRIMARY KEY,
    scheduled_at      TEXT,                -- the scheduled run this serves; NULL when manual
    trigger           TEXT NOT NULL
                      CHECK (trigger IN ('schedule', 'retry', 'catch-up', 'postponed', 'manual')),
    attempt           INTEGER NOT NULL DEFAULT 1 CHECK (attempt >= 1),
    started_at        TEXT NOT NULL,
    ended_at          TEXT,                -- NULL while running, or aborted by a crash
    status            TEXT NOT NULL
                      CHECK (status IN ('running', 'complete', 'aborted', 'failed')),
    reason            TEXT,                -- why it failed or was aborted
    station           TEXT NOT NULL,       -- IAGA code
    config_text       TEXT NOT NULL,       -- the whole configuration file it ran with
    software_version  TEXT NOT NULL,
    instrument_time_s REAL,                -- instrument time of the whole observation
    moves             INTEGER,             -- motor moves it took
    CHECK (status <> 'running' OR ended_at IS NULL),
    CHECK (status NOT IN ('complete', 'failed') OR ended_at IS NOT NULL),
    CHECK (status <> 'complete' OR instrument_time_s IS NOT NULL)
);
CREATE INDEX observations_started ON observations (started_at);
CREATE INDEX observations_scheduled ON observations (scheduled_at);
-- Only one observation can be running: the instrument is one.
CREATE UNIQUE INDEX observations_one_running ON observations (status) WHERE status = 'running';

-- The plan a complete observation followed: where the null was predicted and why.
CREATE TABLE plans (
    observation_id        INTEGER PRIMARY KEY REFERENCES observations (id) ON DELETE CASCADE,
    basis                 TEXT NOT NULL CHECK (basis IN ('last-baseline', 'configured')),
    predicted_d_rad       REAL NOT NULL,
    predicted_i_rad       REAL NOT NULL,
    sets                  INTEGER NOT NULL CHECK (sets >= 1),
    readings_per_position INTEGER NOT NULL CHECK (readings_per_position >= 1)
);

-- The target angles of every planned stop.
CREATE TABLE plan_positions (
    observation_id INTEGER NOT NULL REFERENCES plans (observation_id) ON DELETE CASCADE,
    set_index      INTEGER NOT NULL,
    seq            INTEGER NOT NULL,       -- order of the stop within its set
    position       TEXT NOT NULL,          -- MarkUp, MarkDown, D1..D4, I1..I4, ...
    phi_rad        REAL NOT NULL,
    beta_rad       REAL NOT NULL,
    PRIMARY KEY (observation_id, set_index, seq)
);

-- One row per measured set (mark, four D positions, four I positions).
CREATE TABLE sets (
    id             INTEGER PRIMARY KEY,
    observation_id INTEGER NOT NULL REFERENCES observations (id) ON DELETE CASCADE,
    set_index      INTEGER NOT NULL,
    started_at     TEXT NOT NULL,
    ended_at       TEXT NOT NULL,
    UNIQUE (observation_id, set_index)
);

-- Every reading of a set, raw, with the variometer and scalar values used to reduce it.
CREATE TABLE readings (
    id               INTEGER PRIMARY KEY,
    set_id           INTEGER NOT NULL REFERENCES sets (id) ON DELETE CASCADE,
    seq              INTEGER NOT NULL,
    position         TEXT NOT NULL,
    kind             TEXT NOT NULL CHECK (kind IN ('mark', 'declination', 'inclination', 'scale')),
    started_at       TEXT NOT NULL,        -- start of the averaging interval
    ended_at         TEXT NOT NULL,        -- its end
    phi_rad          REAL NOT NULL,        -- vertical-axis encoder, zero offset applied
    beta_rad         REAL NOT NULL,        -- horizontal-axis encoder, zero offset applied
    fluxgate_mean_nt REAL,                 -- NULL for mark readings
    fluxgate_std_nt  REAL,
    fluxgate_n       INTEGER,
    dip_along_rad    REAL,                 -- inclinometer, along the sensor azimuth
    dip_across_rad   REAL,                 -- inclinometer, across it
    tilt_a_rad       REAL,                 -- vertical-axis tilt used for this reading
    tilt_b_rad       REAL,
    var_orientation  TEXT CHECK (var_orientation IN ('HEZ', 'XYZ')),
    var_h_x_nt       REAL,                 -- variometer at this reading's time: H or X
    var_e_y_nt       REAL,                 -- E or Y
    var_z_nt         REAL,                 -- Z
    scalar_f_nt      REAL,                 -- F from the scalar source, pier difference NOT added
    repointed        INTEGER NOT NULL DEFAULT 0 CHECK (repointed IN (0, 1)),
    detail           TEXT,                 -- JSON with further raw data (e.g. the laser scan)
    UNIQUE (set_id, seq),
    CHECK ((var_orientation IS NULL) = (var_h_x_nt IS NULL)),
    CHECK ((fluxgate_mean_nt IS NULL) = (fluxgate_n IS NULL))
);

-- Reduction results of a set. Reprocessing adds rows (a newer algorithm_version) and never
-- changes old ones; the newest row of a set is its current result.
CREATE TABLE results (
    id                INTEGER PRIMARY KEY,
    set_id            INTEGER NOT NULL REFERENCES sets (id) ON DELETE CASCADE,
    method            TEXT NOT NULL,        -- e.g. 'exact', 'first-order'
    algorithm_version TEXT NOT NULL,
    computed_at       TEXT NOT NULL,
    reference_time    TEXT NOT NULL,        -- instant D, I and F refer to
    d_rad             REAL NOT NULL,
    i_rad             REAL NOT NULL,
    f_nt              REAL NOT NULL,        -- at the DI pier (pier difference applied)
    h_nt              REAL NOT NULL,
    z_nt              REAL NOT NULL,
    orientation       TEXT NOT NULL CHECK (orientation IN ('HEZ', 'XYZ')),
    baseline_h_nt     REAL,                 -- HEZ: H0
    baseline_d_rad    REAL,                 -- HEZ: D0
    baseline_x_nt     REAL,                 -- XYZ: X0
    baseline_y_nt     REAL,                 -- XYZ: Y0
    baseline_z_nt     REAL NOT NULL,        -- Z0
    baseline_f_nt     REAL,                 -- scalar baseline: F (DI pier) - F (scalar)
    s0_nt             REAL,
    delta_h_nt        REAL,
    epsilon_z_nt      REAL,
    s0_d_nt           REAL,                 -- S0 from the D half alone
    s0_i_nt           REAL,                 -- S0 from the I half alone
    epsilon_z_d_nt    REAL,                 -- eps*Z from the D half
    epsilon_z_i_nt    REAL,                 -- eps*Z from the I half
    residual_rms_nt   REAL,
    tilt_a_rad        REAL,
    tilt_b_rad        REAL,
    sigma_d_rad       REAL,
    sigma_i_rad       REAL,
    sigma_s0_nt       REAL,
    sigma_delta_h_nt  REAL,
    sigma_epsilon_z_nt REAL,
    UNIQUE (set_id, method, algorithm_version),
    CHECK (
        (orientation = 'HEZ' AND baseline_h_nt IS NOT NULL AND baseline_d_rad IS NOT NULL
            AND baseline_x_nt IS NULL AND baseline_y_nt IS NULL)
        OR (orientation = 'XYZ' AND baseline_x_nt IS NOT NULL AND baseline_y_nt IS NOT NULL
            AND baseline_h_nt IS NULL AND baseline_d_rad IS NULL)
    )
);
CREATE INDEX results_set ON results (set_id);

-- Quality flags raised by the checks on one result. A result with a 'bad' flag is not a
-- good baseline.
CREATE TABLE quality_flags (
    id          INTEGER PRIMARY KEY,
    result_id   INTEGER NOT NULL REFERENCES results (id) ON DELETE CASCADE,
    code        TEXT NOT NULL,             -- e.g. 'residual-rms', 's0-halves', 'baseline-jump'
    severity    TEXT NOT NULL CHECK (severity IN ('warning', 'bad')),
    message     TEXT NOT NULL,
    value       REAL,
    limit_value REAL
);
CREATE INDEX quality_flags_result ON quality_flags (result_id);

-- Scheduled runs that did not produce a complete observation: failed before or during the
-- observation, aborted, skipped (disturbance, missed while down) or postponed.
CREATE TABLE attempts (
    id             INTEGER PRIMARY KEY,
    scheduled_at   TEXT,
    at             TEXT NOT NULL,
    outcome        TEXT NOT NULL CHECK (outcome IN ('failed', 'aborted', 'skipped', 'postponed')),
    stage          TEXT NOT NULL,          -- config, pre-check, mark, declination, ..., schedule
    reason         TEXT NOT NULL,
    observation_id INTEGER REFERENCES observations (id) ON DELETE SET NULL
);
CREATE INDEX attempts_at ON attempts (at);
CREATE INDEX attempts_scheduled ON attempts (scheduled_at);

-- What the daemon is doing, for `difluxd status`: one row, rewritten by the daemon whenever
-- its state changes and at every watchdog ping. A stale heartbeat means it is not running.
CREATE TABLE daemon_state (
    id               INTEGER PRIMARY KEY CHECK (id = 1),
    pid              INTEGER NOT NULL,
    software_version TEXT NOT NULL,
    started_at       TEXT NOT NULL,        -- when this daemon process started
    heartbeat_at     TEXT NOT NULL,        -- its last sign of life
    state            TEXT NOT NULL,        -- e.g. idle, observing, postponed, stopping, stopped
    detail           TEXT,                 -- e.g. the position being measured
    next_run_at      TEXT                  -- next scheduled observation
);

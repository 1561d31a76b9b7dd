//! The database schema: the SQL files of `migrations/`, compiled into the binary.

use sqlx::SqlSafeStr;
use sqlx::migrate::{Migration, MigrationType, Migrator};

/// Lists the migrations compiled into the binary, in order: the version, name and SQL text
/// of each file of `migrations/`.
pub const MIGRATIONS: &[(i64, &str, &str)] = &[
    (
        1,
        "initial",
        include_str!("../../../migrations/0001_initial.sql"),
    ),
    (
        2,
        "instrument",
        include_str!("../../../migrations/0002_instrument.sql"),
    ),
    (
        3,
        "fluxgate_scale",
        include_str!("../../../migrations/0003_fluxgate_scale.sql"),
    ),
    (
        4,
        "inclinometer_reads",
        include_str!("../../../migrations/0004_inclinometer_reads.sql"),
    ),
    (
        5,
        "stable_ids",
        include_str!("../../../migrations/0005_stable_ids.sql"),
    ),
    (
        6,
        "imports",
        include_str!("../../../migrations/0006_imports.sql"),
    ),
    (
        7,
        "simulation",
        include_str!("../../../migrations/0007_simulation.sql"),
    ),
];

pub(crate) fn migrator() -> Migrator {
    migrator_of(MIGRATIONS)
}

/// A migrator of `migrations` (version, name, SQL), in their order: the station's, a part of
/// them, or another database's.
pub fn migrator_of(migrations: &[(i64, &'static str, &'static str)]) -> Migrator {
    Migrator::with_migrations(
        migrations
            .iter()
            .map(|(version, name, sql)| {
                Migration::new(
                    *version,
                    (*name).into(),
                    MigrationType::Simple,
                    sql.into_sql_str(),
                    false,
                )
            })
            .collect(),
    )
}

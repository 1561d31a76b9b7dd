//! The network at scale: a synthetic network (by default 150 stations, ten years of nightly
//! observations of two sets with their raw readings and results) sent into an empty central
//! store through the real sync, then the network's views on it. Prints one table: sync
//! throughput, the store's size, the time of `network status` and of one station-year's
//! export. Needs the PostgreSQL server of `scripts/postgres.sh` (`DIFLUX_POSTGRES_URL`):
//!
//! ```sh
//! DIFLUX_POSTGRES_URL=... cargo bench -p diflux-central --bench network -- \
//!     [--stations 150] [--years 10] [--jobs 2]
//! ```
//!
//! One station's decade is written once through the station store and copied for every
//! station under its own code, so the stations' histories are alike (the same stable ids
//! under each station's code, which the central store keys by station first); the sync of
//! each copy is the real one, batch size the default.

#[path = "../../diflux-store/tests/it/support.rs"]
mod fixtures;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use diflux_central::testing::{fresh_database, server_url};
use diflux_central::{
    Central, CentralStation, DEFAULT_BATCH_SIZE, StatusOptions, SyncReport, sync,
};
use diflux_reports::{DateRange, export, load_sets};
use diflux_store::Store;
use fixtures::{raw_pool, store_complete};
use jiff::{SignedDuration, Timestamp};

/// The size of the network, from the command line.
struct Size {
    stations: usize,
    years: i64,
    jobs: usize,
}

fn parse_size() -> Size {
    let mut size = Size {
        stations: 150,
        years: 10,
        jobs: 2,
    };
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        // cargo bench passes --bench to every benchmark binary.
        if arg == "--bench" {
            continue;
        }
        let value = args.next().unwrap_or_default();
        let number: usize = value
            .parse()
            .unwrap_or_else(|_| panic!("{arg} {value:?}: expected a positive whole number"));
        match arg.as_str() {
            "--stations" if (1..=17576).contains(&number) => size.stations = number,
            "--years" if number >= 1 => size.years = number as i64,
            "--jobs" if number >= 1 => size.jobs = number,
            _ => panic!("{arg} {value}: expected --stations 1..17576, --years 1.., --jobs 1.."),
        }
    }
    size
}

/// The `i`-th three-letter station code: AAA, AAB, ...
fn code(i: usize) -> String {
    let letter = |k: usize| (b'A' + (k % 26) as u8) as char;
    [letter(i / 676), letter(i / 26), letter(i)]
        .iter()
        .collect()
}

/// The first night of the synthetic history.
fn first_night() -> Timestamp {
    "2016-01-01T01:00:00Z".parse().unwrap()
}

/// Writes one station's nightly history of `nights` observations of two sets.
async fn write_template(path: &Path, nights: i64) {
    let store = Store::open(path).await.unwrap();
    for night in 0..nights {
        let at = first_night() + SignedDuration::from_hours(24 * night);
        store_complete(&store, &at.to_string(), 2).await;
    }
    store.close().await;
}

/// Copies the template for station `code` (the observations' station code rewritten).
async fn station_copy(template: &Path, dir: &Path, code: &str) -> PathBuf {
    let path = dir.join(format!("{code}.sqlite"));
    std::fs::copy(template, &path).unwrap();
    let pool = raw_pool(&path).await;
    sqlx::query("UPDATE observations SET station = ?")
        .bind(code)
        .execute(&pool)
        .await
        .unwrap();
    pool.close().await;
    path
}

/// The median of `runs` timings of `f`.
async fn median<F, Fut>(runs: usize, mut f: F) -> Duration
where
    F: FnMut() -> Fut,
    Fut: Future<Output = ()>,
{
    let mut times = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t0 = Instant::now();
        f().await;
        times.push(t0.elapsed());
    }
    times.sort();
    times[runs / 2]
}

fn main() {
    let Some(url) = server_url() else { return };
    let size = parse_size();
    // One thread: the syncs wait on the server and SQLite's own threads, not on this one.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(run(&url, &size));
}

async fn run(url: &str, size: &Size) {
    let nights = 365 * size.years + size.years / 4;
    let dir = tempfile::tempdir().unwrap();
    let template = dir.path().join("template.sqlite");
    let t0 = Instant::now();
    write_template(&template, nights).await;
    let written = t0.elapsed();

    let db = fresh_database(url, "network_bench").await;
    let mut configs = Vec::new();
    for i in 0..size.stations {
        let code = code(i);
        let config = db.station(&code, dir.path()).await;
        configs.push((code, config));
    }

    // The syncs, `jobs` stations at a time, each station's a fresh copy of the template.
    let t0 = Instant::now();
    let mut totals = SyncReport::default();
    for chunk in configs.chunks(size.jobs) {
        let mut tasks = tokio::task::JoinSet::new();
        for (code, config) in chunk {
            let path = station_copy(&template, dir.path(), code).await;
            let (code, config) = (code.clone(), config.clone());
            tasks.spawn(async move {
                let store = Store::open(&path).await.unwrap();
                let central = Central::connect_station(&config).await.unwrap();
                let report = sync(&store, &central, &code, DEFAULT_BATCH_SIZE)
                    .await
                    .unwrap();
                central.close().await;
                store.close().await;
                std::fs::remove_file(&path).unwrap();
                report
            });
        }
        while let Some(report) = tasks.join_next().await {
            let report = report.unwrap();
            assert_eq!(report.backlog.observations, 0);
            totals.sent.observations += report.sent.observations;
            totals.sent.results += report.sent.results;
            totals.batches += report.batches;
        }
    }
    let synced = t0.elapsed();

    let admin = &db.admin;
    let counts = admin.row_counts(&code(0)).await.unwrap();
    let bytes: i64 = sqlx::query_scalar("SELECT pg_database_size(current_database())")
        .fetch_one(admin.pool())
        .await
        .unwrap();

    let end = first_night() + SignedDuration::from_hours(24 * nights);
    let options = StatusOptions::at(end);
    let status_time = median(21, || async {
        let status = admin.network_status(&options).await.unwrap();
        assert_eq!(status.len(), size.stations);
    })
    .await;

    let last_year = (2016 + size.years - 1).to_string();
    let range =
        DateRange::parse(&format!("{last_year}-01-01"), &format!("{last_year}-12-31")).unwrap();
    let station = CentralStation::new(admin.clone(), &code(0));
    let (rows, _) = load_sets(&station, &range).await.unwrap();
    let year_sets = rows.len();
    assert!(year_sets >= 2 * 360, "{year_sets} sets in {last_year}");
    let export_time = median(5, || async {
        let (rows, _) = load_sets(&station, &range).await.unwrap();
        assert_eq!(export::csv(&rows).lines().count(), year_sets + 1);
    })
    .await;

    let observations = totals.sent.observations as f64;
    let per_s = observations / synced.as_secs_f64();
    let full = 150.0 * 10.0 * 365.25;
    let per_obs = bytes as f64 / observations;
    println!(
        "network benchmark: {} stations x {} years ({nights} nights each)",
        size.stations, size.years
    );
    println!("| quantity | value |");
    println!("|---|---|");
    println!(
        "| station history written (one station, SQLite) | {:.1} s |",
        written.as_secs_f64()
    );
    println!(
        "| per station: observations / sets / readings / results / flags | {} / {} / {} / {} / {} |",
        counts.observations, counts.sets, counts.readings, counts.results, counts.quality_flags
    );
    println!(
        "| observations synced | {} in {} batches |",
        totals.sent.observations, totals.batches
    );
    println!(
        "| sync time ({} stations at a time) | {:.1} s |",
        size.jobs,
        synced.as_secs_f64()
    );
    println!("| sync throughput | {per_s:.0} observations/s |");
    println!(
        "| full network (150 x 10 years, {full:.0} observations) at this rate | {:.1} min |",
        full / per_s / 60.0
    );
    println!(
        "| store size | {:.1} MiB ({:.1} kB per observation) |",
        bytes as f64 / 1048576.0,
        per_obs / 1000.0
    );
    println!(
        "| store size of the full network at this size per observation | {:.1} GiB |",
        full * per_obs / 1073741824.0
    );
    println!(
        "| network status ({} stations), median of 21 | {:.1} ms |",
        size.stations,
        status_time.as_secs_f64() * 1000.0
    );
    println!(
        "| one station-year export ({year_sets} sets, load + CSV), median of 5 | {:.1} ms |",
        export_time.as_secs_f64() * 1000.0
    );
    drop(station);
    remove(url, db).await;
}

/// Drops the benchmark's database and its stations' roles: at full size they fill gigabytes
/// of the test server.
async fn remove(url: &str, db: diflux_central::testing::TestDatabase) {
    let name = db.name.clone();
    db.admin.close().await;
    let server = Central::connect_url(url).await.unwrap();
    sqlx::query(sqlx::AssertSqlSafe(format!("DROP DATABASE {name}")))
        .execute(server.pool())
        .await
        .unwrap();
    let roles: Vec<String> =
        sqlx::query_scalar("SELECT rolname::text FROM pg_roles WHERE rolname LIKE $1")
            .bind(format!("{name}\\_%"))
            .fetch_all(server.pool())
            .await
            .unwrap();
    for role in roles {
        sqlx::query(sqlx::AssertSqlSafe(format!("DROP ROLE \"{role}\"")))
            .execute(server.pool())
            .await
            .unwrap();
    }
    server.close().await;
}

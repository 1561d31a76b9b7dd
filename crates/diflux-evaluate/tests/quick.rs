//! The benchmark's quick mode: three nights with each strategy, on the real protocol links.

use diflux_evaluate::stats::{Which, column, completed};
use diflux_evaluate::{RunOptions, Sources, nights, run_nights};
use diflux_model::angles::ARCSEC;
use diflux_sequencer::{Order, Strategy};

/// The conventional strategy with a null of 3″: the benchmark's 0.5″ (`CONVENTIONAL`) is a
/// hunt that fails now and then (1 night in 100: the field moves the null while it hunts),
/// which the benchmark counts; this test checks the machinery, so every night must complete.
const CONVENTIONAL_3_ARCSEC: Strategy = Strategy::IterateToNull {
    tolerance: 3.0 * ARCSEC,
    max_iterations: 30,
};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_nights_with_each_strategy() {
    let dir = std::env::temp_dir().join(format!("diflux-evaluate-test-{}", std::process::id()));
    let options = RunOptions::new(50.0, &dir);
    let all = nights(3);
    let nz = run_nights(&all, Strategy::NearZero, Sources::All, &options, 3)
        .await
        .unwrap();
    let it = run_nights(&all, CONVENTIONAL_3_ARCSEC, Sources::All, &options, 3)
        .await
        .unwrap();
    let one_tour_options = RunOptions {
        near_zero_order: Order::OneTour,
        ..options.clone()
    };
    let one = run_nights(&all, Strategy::NearZero, Sources::All, &one_tour_options, 3)
        .await
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    for (name, o) in [
        ("near-zero", &nz),
        ("iterate-to-null", &it),
        ("near-zero in one tour", &one),
    ] {
        for r in o {
            assert!(r.is_ok(), "{name}: {r:?}");
        }
        for which in [Which::Exact, Which::FirstOrder] {
            let d = column(o, which, |e| e.d_arcsec);
            let i = column(o, which, |e| e.i_arcsec);
            let z0 = column(o, which, |e| e.z0_nt);
            assert_eq!(d.n, 3, "{name} {which:?}: every night reduced");
            // Sane bounds: a few arcsec, a nT or so (the real figures are the benchmark's).
            assert!(
                d.max_abs < 6.0 && i.max_abs < 6.0,
                "{name} {which:?}: D {d:?} I {i:?}"
            );
            assert!(z0.max_abs < 2.0, "{name} {which:?}: Z0 {z0:?}");
        }
    }
    // The same moves in the other order: the fine mark scans, 8 positions, 2 scale readings.
    for (n, o) in completed(&nz).iter().zip(completed(&one)) {
        assert_eq!(
            (n.moves, n.position_moves),
            (o.moves, o.position_moves),
            "{o:?}"
        );
    }
    let (a, b) = (completed(&nz), completed(&it));
    let fine = diflux_config::Config::simulated().mark.fine_scan_steps as usize;
    for (n, c) in a.iter().zip(&b) {
        // The fine mark scan in each face finds the mark.
        assert_eq!(n.moves - n.position_moves, 2 * fine, "{n:?}");
        // One move to each of the 8 positions, and one to each of the 2 scale readings.
        assert_eq!(n.position_moves, 10, "{n:?}");
        // Iterating to a null costs corrections: the stops scatter by up to 10′.
        assert!(c.position_moves > n.position_moves, "{c:?} vs {n:?}");
        assert!(n.positions_time_s > 0.0 && n.positions_time_s < n.instrument_time_s);
    }
}

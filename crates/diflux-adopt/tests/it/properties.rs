//! Properties of the robust fit over random lines, noise and outliers.

use diflux_adopt::calendar::{days_in_year, unix_from_doy};
use diflux_adopt::{AdoptConfig, Method, Observation, Status, WeightFunction, fit};
use proptest::prelude::*;

fn config(method: Method, weight: WeightFunction) -> AdoptConfig {
    AdoptConfig {
        method,
        weight,
        ..AdoptConfig::default()
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// A line with bounded noise and up to 10 % gross outliers is recovered, and every gross
    /// outlier is rejected, whatever the weight function or curve.
    ///
    /// The noise comes in pairs of opposite sign on neighbouring observations, so that it has
    /// no local mean: an arbitrary bounded sequence may hold a run of one sign, which a local
    /// curve rightly follows (a run of ten values near −0.45 at the start of the year moves the
    /// spline by 0.35 there).
    #[test]
    fn line_with_outliers(
        level in -30_000.0f64..30_000.0,
        slope_per_year in -20.0f64..20.0,
        noise in prop::collection::vec(-0.5f64..0.5, 60),
        outliers in prop::collection::btree_set(0usize..120, 0..12),
        big in 20.0f64..1000.0,
        spline in any::<bool>(),
        weight in prop_oneof![Just(WeightFunction::Tukey), Just(WeightFunction::Huber), Just(WeightFunction::None)],
    ) {
        let year = 2025;
        let truth = |doy: f64| level + slope_per_year * doy / 365.0;
        let mut obs: Vec<Observation> = (0..120)
            .map(|i| {
                let doy = 1.0 + 3.0 * i as f64 + 0.9;
                let e = if i % 2 == 0 { noise[i / 2] } else { -noise[i / 2] };
                Observation::at_doy(year, doy, truth(doy) + e, "auto")
            })
            .collect();
        for (k, &i) in outliers.iter().enumerate() {
            obs[i].value += if k % 2 == 0 { big } else { -big };
        }
        let method = if spline { Method::Spline } else { Method::Polynomial };
        let a = fit(&obs, &[], &config(method, weight)).unwrap();
        for &i in &outliers {
            prop_assert_eq!(a.residuals[i].status, Status::Rejected);
        }
        let daily = a.daily_values(year);
        prop_assert_eq!(daily.len() as u32, days_in_year(year));
        // Inside the observed span the error stays well under the noise bound.
        for dv in &daily[5..355] {
            let doy = f64::from(dv.doy) + 0.5;
            let err = (dv.value.unwrap() - truth(doy)).abs();
            prop_assert!(err < 0.35, "day {} error {}", dv.doy, err);
        }
        // Residuals are observed minus adopted, for every observation.
        for r in &a.residuals {
            let adopted = a.value_at(r.time).unwrap();
            prop_assert!((r.residual.unwrap() - (r.value - adopted)).abs() < 1e-9 * (1.0 + level.abs()));
        }
    }

    /// Flagging any subset never changes the fit of the rest.
    #[test]
    fn flagged_subset_is_invisible(
        flags in prop::collection::vec(any::<bool>(), 60),
        garbage in -1e6f64..1e6,
    ) {
        prop_assume!(flags.iter().any(|f| !f));
        let clean: Vec<Observation> = (0..60)
            .map(|i| Observation::at_doy(2026, 1.0 + 5.0 * i as f64, 10.0 + 0.01 * i as f64 + 0.1 * ((i * 7 % 5) as f64 - 2.0), "auto"))
            .collect();
        let kept: Vec<Observation> = clean.iter().zip(&flags).filter(|(_, f)| !**f).map(|(o, _)| o.clone()).collect();
        let mut with_flags = clean.clone();
        for (o, &f) in with_flags.iter_mut().zip(&flags) {
            if f {
                o.value = garbage;
                o.flagged = true;
            }
        }
        let cfg = AdoptConfig::default();
        let a = fit(&kept, &[], &cfg).unwrap();
        let b = fit(&with_flags, &[], &cfg).unwrap();
        for d in [1.0, 100.0, 200.0, 300.0] {
            let t = unix_from_doy(2026, d);
            prop_assert!((a.value_at(t).unwrap() - b.value_at(t).unwrap()).abs() < 1e-9);
        }
    }
}

//! Renders a simulated year of nightly baselines, adopted with a robust spline, to SVG.
//!
//! `cargo run -p diflux-reports --example simulated_year -- docs/example-baselines.svg`
//! (without an argument the SVG goes to standard output). The fit's BLV comments are
//! printed to standard error.

use std::f64::consts::TAU;

use diflux_adopt::calendar::unix_from_doy;
use diflux_adopt::{
    AdoptConfig, ComponentFit, Discontinuity, Method, Observation, Smoothing, describe, fit,
};
use diflux_model::random::SplitMix64;
use diflux_reports::plot::{BaselinePlot, ComponentSeries, DifferenceSeries, Event, HealthSeries};

const YEAR: i32 = 2026;

/// One simulated component: truth as a function of day of year, noise, jump at the change.
struct Truth {
    level: f64,
    drift_per_year: f64,
    seasonal: f64,
    jump: f64,
    noise: f64,
    manual_bias: f64,
    manual_noise: f64,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1);
    let change_doy = 195.5; // 14 July, noon: variometer replaced
    let change = unix_from_doy(YEAR, change_doy);
    let truth = |c: &Truth, doy: f64| {
        c.level
            + c.drift_per_year * doy / 365.0
            + c.seasonal * (TAU * (doy - 100.0) / 365.0).sin()
            + if doy >= change_doy { c.jump } else { 0.0 }
    };
    let components = [
        (
            "N0",
            "N0: horizontal (north) baseline",
            "nT",
            "H",
            Truth {
                level: 20_948.0,
                drift_per_year: -3.0,
                seasonal: 1.2,
                jump: 4.5,
                noise: 0.35,
                manual_bias: 0.3,
                manual_noise: 0.5,
            },
        ),
        (
            "D0",
            "D0: declination baseline",
            "arcmin",
            "D",
            Truth {
                level: 3.20,
                drift_per_year: 0.08,
                seasonal: 0.03,
                jump: -0.35,
                noise: 0.02,
                manual_bias: -0.01,
                manual_noise: 0.03,
            },
        ),
        (
            "Z0",
            "Z0: vertical baseline",
            "nT",
            "Z",
            Truth {
                level: -152.0,
                drift_per_year: 2.0,
                seasonal: -0.8,
                jump: -3.0,
                noise: 0.3,
                manual_bias: -0.2,
                manual_noise: 0.4,
            },
        ),
        (
            "F0",
            "Scalar baseline: F(DI pier) − F(scalar)",
            "nT",
            "F",
            Truth {
                level: -1.8,
                drift_per_year: 0.0,
                seasonal: 0.15,
                jump: 0.0,
                noise: 0.12,
                manual_bias: 0.05,
                manual_noise: 0.15,
            },
        ),
    ];
    // Nights: every day at 22:00 UTC, except a maintenance gap in March.
    let nights: Vec<f64> = (1..=365)
        .filter(|d| !(68..=79).contains(d))
        .map(|d| f64::from(d) + 22.0 / 24.0)
        .collect();
    // Sets the quality checks flagged (disturbed nights), and bad sets they missed.
    let flagged_nights = [31usize, 95, 96, 160, 230, 288, 331];
    let missed = [(52usize, 1.0), (140, -1.0), (250, 1.0), (301, -1.0)];
    let manual_days = (0..13).map(|k| 12.0 + 28.0 * f64::from(k) + 10.0 / 24.0);

    let config = AdoptConfig {
        method: Method::Spline,
        knot_spacing_days: 30.0,
        smoothing: Smoothing::Fixed(1.0),
        sources: vec!["autodif".into()],
        ..AdoptConfig::default()
    };
    let discontinuities = [Discontinuity {
        time: change,
        reason: "variometer replaced".into(),
    }];
    let from = unix_from_doy(YEAR, 1.0);
    let to = unix_from_doy(YEAR + 1, 1.0);
    // Each noisy value takes the first deviate of a fresh pair.
    let mut noise = SplitMix64::new(2026);
    let mut fits = Vec::new();
    let mut plot = BaselinePlot {
        station: "SIM".into(),
        title: format!("SIM (simulated observatory) baselines {YEAR}: nightly automatic DI-flux"),
        subtitle: "Adopted: robust cubic spline per segment (knots every 30 d, Tukey weights, 3σ rejection); flagged sets excluded; manual DI not fitted".into(),
        from,
        to,
        events: vec![Event {
            time: change,
            label: "variometer replaced".into(),
        }],
        ..BaselinePlot::default()
    };
    for (id, title, unit, blv_name, c) in &components {
        let mut obs: Vec<Observation> = nights
            .iter()
            .map(|&doy| {
                Observation::at_doy(
                    YEAR,
                    doy,
                    truth(c, doy) + c.noise * noise.normal_pair().0,
                    "autodif",
                )
            })
            .collect();
        for &i in &flagged_nights {
            obs[i].value += 12.0 * c.noise * if i % 2 == 0 { 1.0 } else { -1.0 };
            obs[i].flagged = true;
        }
        for &(i, sign) in &missed {
            obs[i].value += 7.0 * c.noise * sign;
        }
        for doy in manual_days.clone() {
            let v = truth(c, doy) + c.manual_bias + c.manual_noise * noise.normal_pair().0;
            obs.push(Observation::at_doy(YEAR, doy, v, "manual"));
        }
        let adopted = fit(&obs, &discontinuities, &config)?;
        plot.components.push(ComponentSeries::from_adopted(
            id, title, unit, &adopted, from, to,
        ));
        // D differences read better in arcseconds.
        let (diff_unit, scale) = if *unit == "arcmin" {
            ("arcsec", 60.0)
        } else {
            (*unit, 1.0)
        };
        plot.differences.push(DifferenceSeries::from_adopted(
            id, id, diff_unit, &adopted, scale,
        ));
        fits.push((*blv_name, *unit, adopted));
    }
    // Instrument health: S0 follows temperature, the collimations stay put.
    let health =
        |level: f64, seasonal: f64, sigma: f64, noise: &mut SplitMix64| -> Vec<(f64, f64)> {
            nights
                .iter()
                .map(|&doy| {
                    let v = level
                        + seasonal * (TAU * (doy - 100.0) / 365.0).sin()
                        + sigma * noise.normal_pair().0;
                    (unix_from_doy(YEAR, doy), v)
                })
                .collect()
        };
    plot.health = vec![
        HealthSeries {
            id: "s0".into(),
            label: "S0".into(),
            points: health(2.4, 1.1, 0.25, &mut noise),
        },
        HealthSeries {
            id: "delta-h".into(),
            label: "δ·H".into(),
            points: health(-4.1, 0.0, 0.3, &mut noise),
        },
        HealthSeries {
            id: "eps-z".into(),
            label: "ε·Z".into(),
            points: health(6.3, 0.2, 0.35, &mut noise),
        },
    ];
    let svg = plot.to_svg()?;
    match out {
        Some(path) => std::fs::write(&path, svg)?,
        None => print!("{svg}"),
    }
    let named: Vec<ComponentFit<'_>> = fits
        .iter()
        .map(|(name, unit, fit)| ComponentFit { name, unit, fit })
        .collect();
    eprintln!("Comments:");
    for line in describe(&named) {
        eprintln!("{line}");
    }
    Ok(())
}

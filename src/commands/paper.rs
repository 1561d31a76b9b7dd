//! `difluxd paper`: the seed paper's simulation experiments, both methods side by side.

use crate::output::{self, outln};
use anyhow::Result;
use diflux_model::angles::ARCMIN;
use diflux_model::paper::{
    SweptStops, errors_arcsec, random_sweep, sweep_two_stops, synthetic_set, table3_field,
    table5_errors,
};
use diflux_model::{Kind, Method};

/// Prints Table 5, the two-stop sweeps and the random sweeps.
pub fn run(grid: usize, sets: usize, seed: u64) -> Result<()> {
    anyhow::ensure!(grid >= 2, "--grid must be at least 2");
    let truth = table3_field();
    outln!(
        "Field of seed Table 3: D = {:.3}', I = {:.3}', F = {:.1} nT (H = {:.2}, Z = {:.2} nT)\n",
        truth.declination / ARCMIN,
        truth.inclination / ARCMIN,
        truth.intensity,
        truth.horizontal(),
        truth.vertical()
    );

    outln!("Seed Table 5: stop errors and tilts of the paper, γ = ε = S0 = 0, exact rotations");
    let set = synthetic_set(&truth, &table5_errors());
    let (fo_d, fo_i) = errors_arcsec(&set, &truth, Method::FirstOrder)?;
    let (ex_d, ex_i) = errors_arcsec(&set, &truth, Method::Exact)?;
    outln!("| set | S1..S4 (nT) | first-order error | exact error | paper (first-order) |");
    outln!("|---|---|---|---|---|");
    for (kind, label, fo, ex, paper) in [
        (Kind::Declination, "D", fo_d, ex_d, "0.12″"),
        (Kind::Inclination, "I", fo_i, ex_i, "0.30″"),
    ] {
        let s: Vec<String> = set
            .readings
            .iter()
            .filter(|r| r.kind == kind)
            .map(|r| format!("{:.3}", r.s_nt))
            .collect();
        outln!(
            "| {label} | {} | {fo:+.3}″ | {ex:+.1e}″ | {paper} |",
            s.join(", ")
        );
    }

    // Nobody reads on (`| head`): the sweeps would be computed for nothing.
    if output::stdout_closed() {
        return Ok(());
    }
    outln!(
        "\nTwo stops varied over ±30′ (seed Figs. 4 and 5), {grid}×{grid} grid, all else nominal: max |error|"
    );
    outln!("| stops varied | uncompensated (eq. 12/13) | first-order | exact |");
    outln!("|---|---|---|---|");
    for (which, label) in [
        (SweptStops::DeclinationPhi12, "Δφ1, Δφ2 → D"),
        (SweptStops::InclinationBeta12, "Δβ1, Δβ2 → I"),
    ] {
        let r = sweep_two_stops(which, 30.0 * ARCMIN, grid)?;
        outln!(
            "| {label} | {:.1}″ | {:.3}″ | {:.1e}″ |",
            r.uncompensated,
            r.first_order,
            r.exact
        );
    }

    if output::stdout_closed() {
        return Ok(());
    }
    outln!(
        "\nRandom sets: every stop error, tilt and collimation within ±bound, S0 within ±50 nT ({sets} sets per bound, seed {seed}): max |error|"
    );
    outln!("| bound | first-order D | first-order I | exact D | exact I |");
    outln!("|---|---|---|---|---|");
    for (k, bound) in [10.0, 30.0, 60.0].into_iter().enumerate() {
        let r = random_sweep(bound * ARCMIN, sets, seed.wrapping_add(k as u64))?;
        outln!(
            "| ±{bound:.0}′ | {:.2}″ | {:.2}″ | {:.1e}″ | {:.1e}″ |",
            r.first_order.0,
            r.first_order.1,
            r.exact.0,
            r.exact.1
        );
    }
    Ok(())
}

//! Values to and from the database's rows: instants as text, checked numbers, and the
//! readings, results and observation summaries column by column.

use std::str::FromStr;

use jiff::Timestamp;
use sqlx::sqlite::SqliteRow;
use sqlx::{Row, Sqlite, Transaction};

use crate::error::{Ctx, Result};
use crate::{
    Baselines, FluxgateStats, ObservationSummary, QualityFlag, Reading, ReadingKind, SetResult,
    Status, StoreError, Trigger, VarOrientation, VariometerSample,
};

/// Formats an instant as the database stores it: UTC with six fractional digits, so that the
/// order of the texts is the order of the times.
pub fn format_ts(t: Timestamp) -> String {
    jiff::fmt::temporal::DateTimePrinter::new()
        .precision(Some(6))
        .timestamp_to_string(&t)
}

pub(crate) fn parse_ts(s: &str) -> Result<Timestamp> {
    Timestamp::from_str(s).map_err(|e| StoreError::Corrupt(format!("instant {s:?}: {e}")))
}

pub(crate) fn opt_ts(s: Option<String>) -> Result<Option<Timestamp>> {
    s.as_deref().map(parse_ts).transpose()
}

pub(crate) fn finite(what: &str, v: f64) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(StoreError::Invalid(format!("{what} = {v}")))
    }
}

pub(crate) fn finite_opt(what: &str, v: Option<f64>) -> Result<Option<f64>> {
    v.map(|v| finite(what, v)).transpose()
}

/// Reads one column, turning a missing or mistyped value into [`StoreError::Corrupt`].
pub(crate) fn col<'r, T>(r: &'r SqliteRow, name: &str) -> Result<T>
where
    T: sqlx::Decode<'r, Sqlite> + sqlx::Type<Sqlite>,
{
    r.try_get(name)
        .map_err(|e| StoreError::Corrupt(format!("column {name}: {e}")))
}

pub(crate) fn parse_enum<T>(what: &str, s: &str, f: fn(&str) -> Option<T>) -> Result<T> {
    f(s).ok_or_else(|| StoreError::Corrupt(format!("{what} {s:?}")))
}

/// Reads the tilt columns (A, B) of a reading or a result; `None` unless both are set.
fn tilt_from_row(r: &SqliteRow) -> Result<Option<(f64, f64)>> {
    Ok(
        match (
            col::<Option<f64>>(r, "tilt_a_rad")?,
            col::<Option<f64>>(r, "tilt_b_rad")?,
        ) {
            (Some(a), Some(b)) => Some((a, b)),
            _ => None,
        },
    )
}

pub(crate) fn summary_from_row(r: &SqliteRow) -> Result<ObservationSummary> {
    Ok(ObservationSummary {
        id: col(r, "id")?,
        scheduled_at: opt_ts(col(r, "scheduled_at")?)?,
        trigger: parse_enum("trigger", col(r, "trigger")?, Trigger::parse)?,
        attempt: col::<i64>(r, "attempt")? as u32,
        started_at: parse_ts(col(r, "started_at")?)?,
        ended_at: opt_ts(col(r, "ended_at")?)?,
        status: parse_enum("status", col(r, "status")?, Status::parse)?,
        reason: col(r, "reason")?,
        station: col(r, "station")?,
        software_version: col(r, "software_version")?,
        instrument_time_s: col(r, "instrument_time_s")?,
        moves: col::<Option<i64>>(r, "moves")?.map(|m| m as u32),
    })
}

pub(crate) async fn insert_reading(
    tx: &mut Transaction<'_, Sqlite>,
    set_id: i64,
    seq: usize,
    r: &Reading,
) -> Result<()> {
    let what = |f: &str| format!("reading {} {f}", r.position);
    sqlx::query(
        "INSERT INTO readings (set_id, seq, position, kind, started_at, ended_at, phi_rad, \
         beta_rad, fluxgate_mean_nt, fluxgate_std_nt, fluxgate_n, dip_along_rad, dip_across_rad, \
         inclinometer_reads, tilt_a_rad, tilt_b_rad, var_orientation, var_h_x_nt, var_e_y_nt, \
         var_z_nt, scalar_f_nt, repointed, detail) \
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(set_id)
    .bind(seq as i64)
    .bind(&r.position)
    .bind(r.kind.as_str())
    .bind(format_ts(r.started_at))
    .bind(format_ts(r.ended_at))
    .bind(finite(&what("phi"), r.phi_rad)?)
    .bind(finite(&what("beta"), r.beta_rad)?)
    .bind(finite_opt(
        &what("fluxgate mean"),
        r.fluxgate.map(|f| f.mean_nt),
    )?)
    .bind(finite_opt(
        &what("fluxgate std"),
        r.fluxgate.map(|f| f.std_nt),
    )?)
    .bind(r.fluxgate.map(|f| i64::from(f.n)))
    .bind(finite_opt(&what("dip along"), r.dip_along_rad)?)
    .bind(finite_opt(&what("dip across"), r.dip_across_rad)?)
    .bind(r.inclinometer_reads.map(i64::from))
    .bind(finite_opt(&what("tilt A"), r.tilt_rad.map(|t| t.0))?)
    .bind(finite_opt(&what("tilt B"), r.tilt_rad.map(|t| t.1))?)
    .bind(r.variometer.map(|v| v.orientation.as_str()))
    .bind(finite_opt(
        &what("variometer"),
        r.variometer.map(|v| v.h_x_nt),
    )?)
    .bind(finite_opt(
        &what("variometer"),
        r.variometer.map(|v| v.e_y_nt),
    )?)
    .bind(finite_opt(
        &what("variometer"),
        r.variometer.map(|v| v.z_nt),
    )?)
    .bind(finite_opt(&what("scalar F"), r.scalar_f_nt)?)
    .bind(r.repointed)
    .bind(r.detail.as_deref())
    .execute(&mut **tx)
    .await
    .ctx("storing a reading")?;
    Ok(())
}

pub(crate) fn reading_from_row(r: &SqliteRow) -> Result<Reading> {
    let mean: Option<f64> = col(r, "fluxgate_mean_nt")?;
    let fluxgate = match mean {
        Some(mean_nt) => Some(FluxgateStats {
            mean_nt,
            std_nt: col::<Option<f64>>(r, "fluxgate_std_nt")?.unwrap_or(f64::NAN),
            n: col::<Option<i64>>(r, "fluxgate_n")?.unwrap_or(0) as u32,
        }),
        None => None,
    };
    let orientation: Option<String> = col(r, "var_orientation")?;
    let variometer = match orientation {
        Some(o) => Some(VariometerSample {
            orientation: parse_enum("variometer orientation", &o, VarOrientation::parse)?,
            h_x_nt: col(r, "var_h_x_nt")?,
            e_y_nt: col(r, "var_e_y_nt")?,
            z_nt: col(r, "var_z_nt")?,
        }),
        None => None,
    };
    let tilt = tilt_from_row(r)?;
    Ok(Reading {
        position: col(r, "position")?,
        kind: parse_enum("reading kind", col(r, "kind")?, ReadingKind::parse)?,
        started_at: parse_ts(col(r, "started_at")?)?,
        ended_at: parse_ts(col(r, "ended_at")?)?,
        phi_rad: col(r, "phi_rad")?,
        beta_rad: col(r, "beta_rad")?,
        fluxgate,
        dip_along_rad: col(r, "dip_along_rad")?,
        dip_across_rad: col(r, "dip_across_rad")?,
        inclinometer_reads: col::<Option<i64>>(r, "inclinometer_reads")?.map(|n| n as u32),
        tilt_rad: tilt,
        variometer,
        scalar_f_nt: col(r, "scalar_f_nt")?,
        repointed: col(r, "repointed")?,
        detail: col(r, "detail")?,
    })
}

pub(crate) async fn insert_result(
    tx: &mut Transaction<'_, Sqlite>,
    set_id: i64,
    res: &SetResult,
) -> Result<i64> {
    let (orientation, bh, bd, bx, by, bz) = match res.baselines {
        Baselines::Hez { h_nt, d_rad, z_nt } => ("HEZ", Some(h_nt), Some(d_rad), None, None, z_nt),
        Baselines::Xyz { x_nt, y_nt, z_nt } => ("XYZ", None, None, Some(x_nt), Some(y_nt), z_nt),
    };
    let id = sqlx::query(
        "INSERT INTO results (set_id, method, algorithm_version, computed_at, reference_time, \
         d_rad, i_rad, f_nt, h_nt, z_nt, orientation, baseline_h_nt, baseline_d_rad, \
         baseline_x_nt, baseline_y_nt, baseline_z_nt, baseline_f_nt, s0_nt, delta_h_nt, \
         epsilon_z_nt, s0_d_nt, s0_i_nt, epsilon_z_d_nt, epsilon_z_i_nt, residual_rms_nt, \
         tilt_a_rad, tilt_b_rad, sigma_d_rad, sigma_i_rad, sigma_s0_nt, sigma_delta_h_nt, \
         sigma_epsilon_z_nt, fluxgate_scale, sigma_fluxgate_scale) VALUES (?, ?, ?, ?, ?, ?, ?, \
         ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(set_id)
    .bind(&res.method)
    .bind(&res.algorithm_version)
    .bind(format_ts(res.computed_at))
    .bind(format_ts(res.reference_time))
    .bind(finite("D", res.d_rad)?)
    .bind(finite("I", res.i_rad)?)
    .bind(finite("F", res.f_nt)?)
    .bind(finite("H", res.h_nt)?)
    .bind(finite("Z", res.z_nt)?)
    .bind(orientation)
    .bind(finite_opt("baseline H0", bh)?)
    .bind(finite_opt("baseline D0", bd)?)
    .bind(finite_opt("baseline X0", bx)?)
    .bind(finite_opt("baseline Y0", by)?)
    .bind(finite("baseline Z0", bz)?)
    .bind(finite_opt("scalar baseline", res.baseline_f_nt)?)
    .bind(finite_opt("S0", res.s0_nt)?)
    .bind(finite_opt("delta H", res.delta_h_nt)?)
    .bind(finite_opt("epsilon Z", res.epsilon_z_nt)?)
    .bind(finite_opt("S0 (D half)", res.s0_d_nt)?)
    .bind(finite_opt("S0 (I half)", res.s0_i_nt)?)
    .bind(finite_opt("epsilon Z (D half)", res.epsilon_z_d_nt)?)
    .bind(finite_opt("epsilon Z (I half)", res.epsilon_z_i_nt)?)
    .bind(finite_opt("residual RMS", res.residual_rms_nt)?)
    .bind(finite_opt("tilt A", res.tilt_rad.map(|t| t.0))?)
    .bind(finite_opt("tilt B", res.tilt_rad.map(|t| t.1))?)
    .bind(finite_opt("sigma D", res.sigma_d_rad)?)
    .bind(finite_opt("sigma I", res.sigma_i_rad)?)
    .bind(finite_opt("sigma S0", res.sigma_s0_nt)?)
    .bind(finite_opt("sigma delta H", res.sigma_delta_h_nt)?)
    .bind(finite_opt("sigma epsilon Z", res.sigma_epsilon_z_nt)?)
    .bind(finite_opt("fluxgate scale", res.fluxgate_scale)?)
    .bind(finite_opt(
        "sigma fluxgate scale",
        res.sigma_fluxgate_scale,
    )?)
    .execute(&mut **tx)
    .await
    .ctx("storing a result")?
    .last_insert_rowid();
    for f in &res.flags {
        sqlx::query(
            "INSERT INTO quality_flags (result_id, code, severity, message, value, limit_value) \
             VALUES (?, ?, ?, ?, ?, ?)",
        )
        .bind(id)
        .bind(&f.code)
        .bind(f.severity.as_str())
        .bind(&f.message)
        .bind(f.value)
        .bind(f.limit)
        .execute(&mut **tx)
        .await
        .ctx("storing a quality flag")?;
    }
    Ok(id)
}

pub(crate) fn result_from_row(r: &SqliteRow, flags: Vec<QualityFlag>) -> Result<SetResult> {
    let orientation: &str = col(r, "orientation")?;
    let baselines = match orientation {
        "HEZ" => Baselines::Hez {
            h_nt: col(r, "baseline_h_nt")?,
            d_rad: col(r, "baseline_d_rad")?,
            z_nt: col(r, "baseline_z_nt")?,
        },
        "XYZ" => Baselines::Xyz {
            x_nt: col(r, "baseline_x_nt")?,
            y_nt: col(r, "baseline_y_nt")?,
            z_nt: col(r, "baseline_z_nt")?,
        },
        o => return Err(StoreError::Corrupt(format!("result orientation {o:?}"))),
    };
    let tilt = tilt_from_row(r)?;
    Ok(SetResult {
        method: col(r, "method")?,
        algorithm_version: col(r, "algorithm_version")?,
        computed_at: parse_ts(col(r, "computed_at")?)?,
        reference_time: parse_ts(col(r, "reference_time")?)?,
        d_rad: col(r, "d_rad")?,
        i_rad: col(r, "i_rad")?,
        f_nt: col(r, "f_nt")?,
        h_nt: col(r, "h_nt")?,
        z_nt: col(r, "z_nt")?,
        baselines,
        baseline_f_nt: col(r, "baseline_f_nt")?,
        s0_nt: col(r, "s0_nt")?,
        delta_h_nt: col(r, "delta_h_nt")?,
        epsilon_z_nt: col(r, "epsilon_z_nt")?,
        s0_d_nt: col(r, "s0_d_nt")?,
        s0_i_nt: col(r, "s0_i_nt")?,
        epsilon_z_d_nt: col(r, "epsilon_z_d_nt")?,
        epsilon_z_i_nt: col(r, "epsilon_z_i_nt")?,
        residual_rms_nt: col(r, "residual_rms_nt")?,
        tilt_rad: tilt,
        sigma_d_rad: col(r, "sigma_d_rad")?,
        sigma_i_rad: col(r, "sigma_i_rad")?,
        sigma_s0_nt: col(r, "sigma_s0_nt")?,
        sigma_delta_h_nt: col(r, "sigma_delta_h_nt")?,
        sigma_epsilon_z_nt: col(r, "sigma_epsilon_z_nt")?,
        fluxgate_scale: col(r, "fluxgate_scale")?,
        sigma_fluxgate_scale: col(r, "sigma_fluxgate_scale")?,
        flags,
    })
}

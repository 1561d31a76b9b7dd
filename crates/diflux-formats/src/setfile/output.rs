//! The result document `difluxd reduce` prints.

use diflux_model::angles::{ARCSEC, DEG};
use diflux_model::time::checked_timestamp;
use diflux_model::{Baseline, Method, Reduction};
use serde_json::{Value, json};

fn time_text(seconds: f64) -> String {
    match checked_timestamp(seconds) {
        Some(t) => t
            .round(jiff::Unit::Millisecond)
            .map(|t| {
                let whole = t.strftime("%Y-%m-%dT%H:%M:%S");
                format!("{whole}.{:03}Z", t.subsec_millisecond())
            })
            .unwrap_or_default(),
        None => format!("{seconds}"),
    }
}

fn baseline_json(b: &Baseline) -> Value {
    match *b {
        Baseline::Hez { n0, d0, z0 } => json!({"N0_nT": n0, "D0_deg": d0 / DEG, "Z0_nT": z0}),
        Baseline::Xyz { x0, y0, z0 } => json!({"X0_nT": x0, "Y0_nT": y0, "Z0_nT": z0}),
    }
}

/// The result as a JSON value (field names of `docs/reduce-format.md`).
pub fn result_json(r: &Reduction, circle_offset: Option<f64>) -> Value {
    let f = &r.field;
    let mut out = json!({
        "method": match r.method { Method::Exact => "exact", Method::FirstOrder => "first-order" },
        "reference_time": time_text(r.reference_time),
        "D_deg": f.declination / DEG,
        "I_deg": f.inclination / DEG,
        "F_nT": f.intensity,
        "H_nT": f.horizontal(),
        "Z_nT": f.vertical(),
        "sensor_offset_nT": r.sensor_offset_nt,
        "delta_h_nT": r.delta_h_nt,
        "epsilon_z_nT": r.epsilon_z_nt,
        "gamma_arcsec": r.gamma / ARCSEC,
        "epsilon_arcsec": r.epsilon / ARCSEC,
        "d_half": {"sensor_offset_nT": r.d_half.sensor_offset_nt, "epsilon_z_nT": r.d_half.epsilon_z_nt},
        "i_half": {"sensor_offset_nT": r.i_half.sensor_offset_nt, "epsilon_z_nT": r.i_half.epsilon_z_nt},
        "residual_rms_nT": r.residual_rms_nt,
        "residuals_nT": r.residuals_nt,
        "positions": r.positions.iter().map(|p| p.to_string()).collect::<Vec<_>>(),
        "iterations": r.iterations,
        "fluxgate_scale": {"value": r.fluxgate_scale.value, "scale_readings": r.fluxgate_scale.readings},
    });
    let map = out.as_object_mut().expect("object");
    map.insert(
        "uncertainty".into(),
        match &r.uncertainty {
            None => Value::Null,
            Some(u) => {
                let mut v = json!({
                    "D_arcsec": u.declination / ARCSEC,
                    "I_arcsec": u.inclination / ARCSEC,
                    "F_nT": u.intensity_nt,
                    "H_nT": u.horizontal_nt,
                    "Z_nT": u.vertical_nt,
                    "sensor_offset_nT": u.sensor_offset_nt,
                    "delta_h_nT": u.delta_h_nt,
                    "epsilon_z_nT": u.epsilon_z_nt,
                });
                if r.fluxgate_scale.readings > 0 {
                    v["fluxgate_scale"] = json!(u.fluxgate_scale);
                }
                if let (Some(s), Some(b)) = (u.baseline, r.baseline) {
                    v["baseline"] = match b {
                        Baseline::Hez { .. } => {
                            json!({"N0_nT": s[0], "D0_arcsec": s[1] / ARCSEC, "Z0_nT": s[2]})
                        }
                        Baseline::Xyz { .. } => {
                            json!({"X0_nT": s[0], "Y0_nT": s[1], "Z0_nT": s[2]})
                        }
                    };
                }
                v
            }
        },
    );
    if let Some(b) = &r.baseline {
        map.insert("baseline".into(), baseline_json(b));
    }
    if let Some(off) = circle_offset {
        map.insert("circle_offset_deg".into(), json!(off / DEG));
    }
    out
}

/// The result as pretty-printed JSON text.
pub fn render_result(r: &Reduction, circle_offset: Option<f64>) -> String {
    serde_json::to_string_pretty(&result_json(r, circle_offset))
        .expect("JSON values always serialise")
}

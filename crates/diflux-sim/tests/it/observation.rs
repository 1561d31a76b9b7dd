//! A whole D/I set driven through the protocols, reduced with the first-order formulas of
//! the instrument-model note: the result matches the simulator's true field to within what
//! the formulas neglect (±10′ stop scatter, collimation, the unmodelled error terms, the
//! 0.2 % scale error). This ties the simulator's physics, encoders, zeros and truth together.

use std::f64::consts::PI;
use std::time::Duration;

use crate::support::{Serial, fast_config, start};
use diflux_model::angles::{ARCSEC, DEG, wrap_pi};
use diflux_model::instrument::alidade_dip;
use diflux_protocol::DeviceProfiles;
use diflux_protocol::fluxgate::{FluxgateReading, FluxgateRequest};
use diflux_protocol::modbus::Request;
use diflux_protocol::motor::MotorCommand;

struct Reading {
    phi: f64,
    beta: f64,
    s: f64,
    t: f64,
}

async fn go(bus: &mut Serial, unit: u8, enc_rad: f64) {
    let p = DeviceProfiles::default().motor;
    bus.rtu(unit, &p.write_target(p.angle_to_counts(enc_rad)))
        .await
        .unwrap();
    bus.rtu(unit, &p.write_command(MotorCommand::MoveAbsolute))
        .await
        .unwrap();
    loop {
        let s = p.decode_status(
            bus.regs(
                unit,
                &Request::ReadInput {
                    address: 2,
                    count: 1,
                },
            )
            .await[0],
        );
        if !s.moving {
            assert!(s.in_position);
            return;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn first_order_reduction_of_a_simulated_set_recovers_the_true_field() {
    let mut cfg = fast_config();
    cfg.clock.speed = 200.0;
    // Stop scatter on (its draws are seeded): the near-zero method's point.
    cfg.instrument.stop_scatter_arcmin = 10.0;
    let (_dir, h) = start("observation", cfg).await;
    let d = h.devices();
    let mut bus = Serial::open(&d.rs485).unwrap();
    let mut flux = Serial::open(&d.fluxgate).unwrap();
    let truth = h.truth();
    let profiles = DeviceProfiles::default();
    let enc = &profiles.encoder;
    let (az0, el0) = (truth.azimuth_zero(), truth.elevation_zero());
    let f0 = truth.field_at(h.clock().now_s());
    let (dd, ii) = (f0.declination, f0.inclination);

    let mut read = async |phi_true: f64, beta_true: f64| -> Reading {
        go(&mut bus, 1, phi_true - az0).await;
        go(&mut bus, 2, beta_true - el0).await;
        let a = enc.counts_to_angle(
            enc.decode_position(&bus.regs(11, &enc.read_position()).await)
                .unwrap(),
        );
        let b = enc.counts_to_angle(
            enc.decode_position(&bus.regs(12, &enc.read_position()).await)
                .unwrap(),
        );
        let t = h.clock().now_s();
        let line = flux
            .query(
                &FluxgateRequest::Average(10).encode(),
                Duration::from_secs(3),
            )
            .await
            .unwrap();
        let r = FluxgateReading::parse(&line, 10, &profiles.fluxgate)
            .unwrap()
            .checked(&profiles.fluxgate)
            .unwrap();
        Reading {
            phi: a + az0,
            // β relative to its nominal value, so the formulas see e.g. −33° rather than 327°.
            beta: beta_true + wrap_pi(b + el0 - beta_true),
            s: r.mean_nt,
            t: t + 0.5,
        }
    };

    let i = fast_config().instrument;
    let (ta, tb) = (i.tilt_a_arcsec * ARCSEC, i.tilt_b_arcsec * ARCSEC);
    // Declination: D1..D4.
    let dset = [
        read(dd + PI / 2.0, 0.0).await,
        read(dd + 1.5 * PI, 0.0).await,
        read(dd + 1.5 * PI, PI).await,
        read(dd + PI / 2.0, PI).await,
    ];
    let f = truth.field_at(dset[1].t);
    let (hh, zz) = (f.horizontal(), f.vertical());
    let t: Vec<f64> = dset.iter().map(|r| alidade_dip(r.phi, ta, tb)).collect();
    let mean_phi = dset
        .iter()
        .map(|r| dd + PI + wrap_pi(r.phi - dd - PI))
        .sum::<f64>()
        / 4.0;
    let (s1, s2, s3, s4) = (dset[0].s, dset[1].s, dset[2].s, dset[3].s);
    let (b1, b2, b3, b4) = (
        dset[0].beta,
        dset[1].beta,
        dset[2].beta - PI,
        dset[3].beta - PI,
    );
    let d_est = mean_phi - PI + (s1 - s2 + s3 - s4) / (4.0 * hh)
        - zz * (-b1 + b2 + b3 - b4) / (4.0 * hh)
        - zz * (t[0] - t[1] - t[2] + t[3]) / (4.0 * hh);
    let d_true = truth.field_at(0.5 * (dset[0].t + dset[3].t)).declination;
    let d_err = (d_est - d_true) / ARCSEC;

    // Inclination: I1..I4.
    let iset = [
        read(dd, PI / 2.0 - ii).await,
        read(dd, 1.5 * PI - ii).await,
        read(dd + PI, ii - PI / 2.0).await,
        read(dd + PI, ii + PI / 2.0).await,
    ];
    let f = truth.field_at(iset[1].t);
    let (hh, zz, ff) = (f.horizontal(), f.vertical(), f.intensity);
    let t: Vec<f64> = iset.iter().map(|r| alidade_dip(r.phi, ta, tb)).collect();
    let b: Vec<f64> = iset.iter().map(|r| r.beta).collect();
    let (s1, s2, s3, s4) = (iset[0].s, iset[1].s, iset[2].s, iset[3].s);
    let i_est = PI / 2.0 + (-b[0] - b[1] + b[2] + b[3]) / 4.0 - (s1 - s2 - s3 + s4) / (4.0 * ff)
        + (zz * (t[0] * b[0].cos() - t[1] * b[1].cos() - t[2] * b[2].cos() + t[3] * b[3].cos())
            - hh * (ta * f.declination.cos() - tb * f.declination.sin())
                * (b[0].sin() - b[1].sin() - b[2].sin() + b[3].sin()))
            / (4.0 * ff);
    let i_true = truth.field_at(0.5 * (iset[0].t + iset[3].t)).inclination;
    let i_err = (i_est - i_true) / ARCSEC;

    eprintln!("first-order D error {d_err:.2}″, I error {i_err:.2}″");
    // Residuals are near-zero readings, as the method wants.
    for r in dset.iter().chain(iset.iter()) {
        assert!(r.s.abs() < 200.0, "residual {} nT", r.s);
    }
    // The stops really scattered (else this would test nothing about the compensation).
    let scatter = wrap_pi(dset[0].phi - (dd + PI / 2.0)).abs() / DEG * 60.0;
    assert!(scatter > 0.01 && scatter <= 10.0, "stop error {scatter}′");
    assert!(d_err.abs() < 8.0, "D error {d_err}″");
    assert!(i_err.abs() < 5.0, "I error {i_err}″");
    // The truth recorded every reading with its pose.
    assert_eq!(truth.readings().len(), 8);
}

//! The runner carries out a [`Sequencer`]'s actions on the devices. Any device failure stops
//! the sequence, which parks the instrument (best effort) and reports what was measured so far.

use crate::clock::Clock;
use diflux_config::Config;
use diflux_devices::{Axis, DeviceError, DeviceErrorKind, Devices, END_ZONE};
use diflux_model::angles::wrap_pi;
use diflux_protocol::fluxgate::FluxgateProfile;
use diflux_sequencer::{
    Action, Event, Measurement, Note, Observation, SequenceError, Sequencer, Settle, Travel,
};
use tokio::sync::watch;

/// The timing and sign settings the runner applies to the devices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSettings {
    /// The wait after a move to a D or I position before the fluxgate reading (instrument
    /// seconds).
    pub settle_s: f64,
    /// The wait after a mark-scan move before the laser reading (instrument seconds).
    pub mark_settle_s: f64,
    /// The number of fluxgate samples averaged per reading.
    pub fluxgate_samples: u16,
    /// The time between the inclinometer readings taken throughout each fluxgate reading
    /// (instrument seconds).
    pub inclinometer_interval_s: f64,
    /// The sign of the probe's residual as mounted (`instrument.residual_sign`, +1 or −1), applied
    /// to every fluxgate reading; the driver passes the electronics' value on unchanged.
    pub residual_sign: f64,
}

impl RunSettings {
    /// Returns the run settings of a checked configuration for a fluxgate with the profile
    /// `fluxgate`: `plan.fluxgate_average_s` becomes a sample count at the profile's sample
    /// rate, at least one and at most the electronics' `max_samples`.
    pub fn from_config(config: &Config, fluxgate: &FluxgateProfile) -> Self {
        let samples = (config.plan.fluxgate_average_s * fluxgate.sample_rate_hz).round();
        Self {
            settle_s: config.instrument.settle_time_s,
            mark_settle_s: config.mark.settle_time_s,
            inclinometer_interval_s: config.instrument.inclinometer_interval_s,
            residual_sign: config.instrument.residual_sign as f64,
            fluxgate_samples: samples.clamp(1.0, f64::from(fluxgate.max_samples.max(1))) as u16,
        }
    }
}

/// What the runner reports while it works.
#[derive(Debug, Clone, PartialEq)]
pub enum Progress {
    /// A note from the sequence (mark found, reading kept, re-point).
    Sequence(Note),
    /// The instrument is parking.
    Parking,
}

/// How a run of the sequence ended.
#[derive(Debug)]
pub struct RunOutcome {
    /// Everything that was measured, complete or not.
    pub observation: Observation,
    /// Why it stopped early, if it did.
    pub error: Option<SequenceError>,
    /// The instrument time from the start to parked (seconds of the clock).
    pub instrument_time_s: f64,
    /// The Unix time of the start.
    pub started: f64,
}

/// Runs `sequencer` to its end on `devices`. `stop` becoming true ends the observation safely
/// (park, record) at the next step.
pub async fn run_sequence<C: Clock>(
    mut sequencer: Sequencer,
    devices: &Devices,
    clock: &C,
    settings: RunSettings,
    mut stop: watch::Receiver<bool>,
    mut progress: impl FnMut(Progress),
) -> RunOutcome {
    let started = clock.now();
    let mut action = sequencer.next(Event::Start);
    loop {
        if *stop.borrow_and_update()
            && !matches!(
                action,
                Action::Park { .. } | Action::Finished(_) | Action::Aborted(..)
            )
        {
            action = sequencer.stop("shutdown requested: observation ended safely");
        }
        let event = match &action {
            Action::Finished(_) | Action::Aborted(..) => break,
            Action::Park { phi, beta } => {
                progress(Progress::Parking);
                // Parking is best effort: a failing axis must not hide the original error.
                let (a, b) = tokio::join!(
                    devices.azimuth.move_to(*phi),
                    devices.elevation.move_to(*beta)
                );
                if let Err(e) = a.and(b) {
                    tracing::error!("parking failed: {e}");
                }
                Ok(Event::Parked)
            }
            Action::Move { phi, beta, settle } => {
                let settle_s = match settle {
                    Settle::Fluxgate => settings.settle_s,
                    Settle::Mark => settings.mark_settle_s,
                };
                move_and_settle(devices, clock, settle_s, *phi, *beta).await
            }
            Action::ReadMark => read_mark(devices, clock).await,
            Action::Measure { .. } => measure(devices, clock, settings).await,
        };
        action = match event {
            Ok(event) => sequencer.next(event),
            Err(e) => {
                tracing::error!("{e}");
                sequencer.stop(e.to_string())
            }
        };
        for note in sequencer.take_notes() {
            progress(Progress::Sequence(note));
        }
    }
    let instrument_time_s = clock.now() - started;
    match action {
        Action::Finished(observation) => RunOutcome {
            observation: *observation,
            error: None,
            instrument_time_s,
            started,
        },
        Action::Aborted(error, observation) => RunOutcome {
            observation: *observation,
            error: Some(error),
            instrument_time_s,
            started,
        },
        _ => unreachable!("the loop ends only on Finished or Aborted"),
    }
}

/// Reads from the axes' motors and encoders where their travel ends, which the sequence's
/// order of positions must not turn through.
pub async fn axis_travel(devices: &Devices) -> Result<Travel, DeviceError> {
    travel_of(&devices.azimuth, &devices.elevation).await
}

async fn travel_of(azimuth: &Axis, elevation: &Axis) -> Result<Travel, DeviceError> {
    let (phi, beta) = tokio::join!(azimuth.travel_end(), elevation.travel_end());
    Ok(Travel {
        phi_end: Some(phi?),
        beta_end: Some(beta?),
        end_zone: END_ZONE,
    })
}

async fn move_and_settle<C: Clock>(
    devices: &Devices,
    clock: &C,
    settle_s: f64,
    phi: f64,
    beta: f64,
) -> Result<Event, DeviceError> {
    let (a, b) = tokio::join!(
        move_unless_there(&devices.azimuth, phi),
        move_unless_there(&devices.elevation, beta)
    );
    a?;
    b?;
    clock.sleep(settle_s).await;
    let (pa, pb) = tokio::join!(
        devices.azimuth.encoder.read(),
        devices.elevation.encoder.read()
    );
    Ok(Event::Arrived {
        phi: pa?.angle,
        beta: pb?.angle,
    })
}

/// Moves `axis` to `target` unless its encoder already reads it: a correction of one axis
/// must not send the other one off again (every stop lands with its own scatter).
async fn move_unless_there(axis: &Axis, target: f64) -> Result<(), DeviceError> {
    let here = axis.encoder.read().await?;
    if wrap_pi(target - here.angle).abs() <= axis.encoder.resolution() {
        return Ok(());
    }
    axis.move_to(target).await.map(|_| ())
}

async fn read_mark<C: Clock>(devices: &Devices, clock: &C) -> Result<Event, DeviceError> {
    let detector = devices.mark_detector.as_ref().ok_or_else(|| DeviceError {
        device: "mark_detector".into(),
        kind: DeviceErrorKind::InvalidArgument("no mark detector is configured".into()),
    })?;
    let level = detector.read().await?.level;
    Ok(Event::MarkSignal {
        level,
        time: clock.now(),
    })
}

async fn measure<C: Clock>(
    devices: &Devices,
    clock: &C,
    settings: RunSettings,
) -> Result<Event, DeviceError> {
    let t0 = clock.now();
    let averaged = tokio::sync::Notify::new();
    let fluxgate = async {
        let reading = devices.fluxgate.measure(settings.fluxgate_samples).await;
        let t1 = clock.now();
        averaged.notify_one();
        (reading, t1)
    };
    // The inclinometer throughout the fluxgate's averaging, on its own link: the axes stand
    // still, so the mean of its readings is the tilt with its noise averaged down, at no cost
    // in time (the tilt fitted from the set's dips carries the largest share of D's error).
    let dips = async {
        let (mut along, mut across, mut reads) = (0.0, 0.0, 0u32);
        loop {
            let tilt = devices.inclinometer.read().await?;
            (along, across, reads) = (along + tilt.along, across + tilt.across, reads + 1);
            // The averaging's end (even one that came during the reading) ends the series.
            tokio::select! {
                _ = clock.sleep(settings.inclinometer_interval_s) => {}
                _ = averaged.notified() => break,
            }
        }
        let n = f64::from(reads);
        Ok::<_, DeviceError>((along / n, across / n, reads))
    };
    let ((fluxgate, t1), dips) = tokio::join!(fluxgate, dips);
    let (fluxgate, saturated) = match fluxgate {
        Ok(r) => (Some(r), false),
        Err(e) if matches!(e.kind, DeviceErrorKind::Saturated) => (None, true),
        Err(e) => return Err(e),
    };
    let (dip_along, dip_across, dip_reads) = dips?;
    let (pa, pb) = tokio::join!(
        devices.azimuth.encoder.read(),
        devices.elevation.encoder.read()
    );
    let (pa, pb) = (pa?, pb?);
    let scalar_nt = devices
        .scalar
        .as_ref()
        .and_then(|s| s.latest())
        .map(|r| r.field_nt);
    Ok(Event::Measured(Measurement {
        time: 0.5 * (t0 + t1),
        duration_s: t1 - t0,
        phi: pa.angle,
        beta: pb.angle,
        s_nt: fluxgate.map_or(f64::NAN, |f| settings.residual_sign * f.mean_nt),
        s_std_nt: fluxgate.map_or(f64::NAN, |f| f.std_nt),
        samples: fluxgate.map_or(0, |f| u32::from(f.samples)),
        saturated,
        dip_along,
        dip_across,
        dip_reads,
        scalar_nt,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use diflux_devices::fake::{FAKE_MOTOR_COUNTS, FakeEncoder, FakeMotor};
    use diflux_model::angles::{ARCMIN, DEG};
    use std::sync::Arc;
    use std::time::Duration;

    /// The order of positions is chosen by the turns `Travel` predicts: they must be the
    /// turns the axis makes, ends and end zone included.
    #[tokio::test]
    async fn the_travel_predicts_the_turns_the_axes_make() {
        let count = std::f64::consts::TAU / f64::from(FAKE_MOTOR_COUNTS);
        let targets: [f64; 9] = [
            0.0,
            0.5,
            33.0,
            90.0,
            180.0,
            213.0,
            327.0,
            359.9,
            -4.0 / 60.0,
        ];
        for zero in [3.0 * ARCMIN, -3.0 * ARCMIN, 20.0 * ARCMIN, 100.0 * DEG] {
            let motor = |name| FakeMotor::new(name, Duration::from_millis(1));
            let (ma, mb) = (motor("motor_azimuth"), motor("motor_elevation"));
            let encoder = |name, m: &Arc<FakeMotor>| {
                let e = FakeEncoder::following(name, m.clone(), 1 << 24);
                e.set_offset(zero);
                e
            };
            let axis = |m: &Arc<FakeMotor>, e| Axis::new(m.clone(), e, DEG, Duration::from_secs(1));
            let azimuth = axis(&ma, encoder("encoder_azimuth", &ma));
            let elevation = axis(&mb, encoder("encoder_elevation", &mb));
            let travel = travel_of(&azimuth, &elevation).await.unwrap();
            assert!(
                (travel.beta_end.unwrap() - zero.rem_euclid(std::f64::consts::TAU)).abs() < 1e-6
            );
            // Every target after every other, each move from where the last came to rest.
            let mut rest = elevation.move_to(0.0).await.unwrap().encoder.angle;
            let mut from = 0.0;
            for to in targets
                .iter()
                .flat_map(|&a| targets.map(|b| [a, b]))
                .flatten()
            {
                // A half turn is as long either way (to the end zone): which way rounding
                // picks is no prediction.
                if (to - from).abs() == 180.0 {
                    continue;
                }
                elevation.move_to(to * DEG).await.unwrap();
                let predicted = travel.beta_turn(rest, to * DEG);
                assert!(
                    (mb.last_turn() - predicted.angle).abs() < 4.0 * count,
                    "zero {zero}: {from}° to {to}° turned {}°, predicted {}°",
                    mb.last_turn() / DEG,
                    predicted.angle / DEG
                );
                (rest, from) = (predicted.rest, to);
            }
        }
    }
}

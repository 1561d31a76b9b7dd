//! `device move` and `device stop`: an axis turned to an encoder angle with its progress, as
//! text or as JSON lines, and stopped.

use std::f64::consts::{PI, TAU};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use diflux_devices::traits::MotorState;
use diflux_devices::{Axis, END_ZONE};
use diflux_sequencer::Travel;
use serde_json::{Value as Json, json};
use tokio::signal::unix::{SignalKind, signal};
use tokio::time::Instant;

use super::{Which, connect_axis};
use crate::output::outln;
use crate::settings::Settings;

/// How often a move shows its progress (wall clock).
const PROGRESS_EVERY: Duration = Duration::from_millis(250);

fn wrap_pi(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

/// The motor's state in one word: `fault`, `stall`, `moving`, `in_position` or `stopped`.
fn state_word(m: &MotorState) -> &'static str {
    match m {
        MotorState { stall: true, .. } => "stall",
        MotorState { fault: true, .. } => "fault",
        MotorState { moving: true, .. } => "moving",
        MotorState {
            in_position: true, ..
        } => "in_position",
        _ => "stopped",
    }
}

/// The present time as the JSON lines give it (RFC 3339, UTC, to the millisecond).
fn now() -> String {
    let t = jiff::Timestamp::now();
    t.round(jiff::Unit::Millisecond).unwrap_or(t).to_string()
}

/// How a move ended.
enum Outcome<'a> {
    /// The axis stopped at the target.
    Reached,
    /// A signal cut the move short and the motor was stopped.
    Stopped { signal: &'a str },
    /// The move, or the stop after a signal, failed.
    Failed {
        signal: Option<&'a str>,
        error: &'a anyhow::Error,
    },
}

/// Where a move's output goes: text lines, or one JSON object per line.
struct Report<'a> {
    axis: &'a Axis,
    which: Which,
    json: bool,
    target: f64,
    /// The motor's zero in the encoder's frame (progress shows the motor in that frame).
    offset: f64,
    started: Instant,
}

impl Report<'_> {
    fn elapsed_s(&self) -> f64 {
        (self.started.elapsed().as_secs_f64() * 1000.0).round() / 1000.0
    }

    fn motor_counts(&self, position: f64) -> u64 {
        (position / self.axis.motor.resolution()).round() as u64
    }

    /// The motor's state as a JSON object.
    fn motor_json(&self, m: &MotorState) -> Json {
        json!({
            "state": state_word(m),
            "position_deg": (m.position + self.offset).rem_euclid(TAU).to_degrees(),
            "motor_deg": m.position.to_degrees(),
            "motor_counts": self.motor_counts(m.position),
            "status_word": m.status_word,
            "fault_code": m.fault_code,
        })
    }

    /// One progress line: the motor's position (in the encoder's frame) while it moves.
    async fn progress(&self) {
        // A failed progress read is not the move's failure; the move reports its own.
        let Ok(m) = self.axis.motor.state().await else {
            return;
        };
        if self.json {
            let mut line = json!({
                "event": "progress",
                "axis": self.which.name(),
                "time": now(),
                "elapsed_s": self.elapsed_s(),
            });
            merge(&mut line, self.motor_json(&m));
            outln!("{line}");
        } else if m.moving {
            outln!(
                "  moving, near {:.4}°",
                (m.position + self.offset).rem_euclid(TAU).to_degrees()
            );
        }
    }

    /// The final line of a move: where the axis rests (as far as it can be read) and how
    /// the move ended.
    async fn end(&self, outcome: &Outcome<'_>, rest: Option<(&MotorState, f64, u32)>) {
        if !self.json {
            return;
        }
        let (kind, signal, error) = match outcome {
            Outcome::Reached => ("reached", None, None),
            Outcome::Stopped { signal } => ("stopped", Some(*signal), None),
            Outcome::Failed { signal, error } => ("failed", *signal, Some(format!("{error:#}"))),
        };
        // After a failure the axis is read again, if it can be, to say where it rests.
        let read;
        let rest = match rest {
            Some(r) => Some(r),
            None => {
                read = self.rest().await;
                read.as_ref().map(|(m, angle, counts)| (m, *angle, *counts))
            }
        };
        let mut line = json!({
            "event": "end",
            "axis": self.which.name(),
            "time": now(),
            "elapsed_s": self.elapsed_s(),
            "outcome": kind,
            "signal": signal,
            "error": error,
            "target_deg": self.target.to_degrees(),
            "encoder_deg": Json::Null,
            "encoder_counts": Json::Null,
            "from_target_arcsec": Json::Null,
            "motor": Json::Null,
        });
        if let Some((m, angle, counts)) = rest {
            merge(
                &mut line,
                json!({
                    "encoder_deg": angle.to_degrees(),
                    "encoder_counts": counts,
                    "from_target_arcsec": wrap_pi(angle - self.target).to_degrees() * 3600.0,
                    "motor": self.motor_json(m),
                }),
            );
        }
        outln!("{line}");
    }

    /// The motor's state and the encoder's angle and counts, if both can be read.
    async fn rest(&self) -> Option<(MotorState, f64, u32)> {
        let m = self.axis.motor.state().await.ok()?;
        let e = self.axis.encoder.read().await.ok()?;
        Some((m, e.angle, e.counts))
    }
}

/// Sets every key of the object `more` in the object `line`.
fn merge(line: &mut Json, more: Json) {
    if let (Some(line), Json::Object(more)) = (line.as_object_mut(), more) {
        line.extend(more);
    }
}

/// Turns the axis until its encoder reads `target` radians, as the station does (the axis
/// never turns through the end of its travel; a target just beyond the end stops at the
/// end), showing progress as text or, with `json`, as JSON lines; Ctrl-C or SIGTERM stops
/// the motor.
pub async fn move_axis(s: &Settings, which: Which, target: f64, json: bool) -> Result<()> {
    let axis = connect_axis(s, which)?;
    let e0 = axis.encoder.read().await?;
    let m0 = axis.motor.state().await?;
    let end = axis.travel_end().await?;
    let travel = Travel {
        phi_end: Some(end),
        beta_end: Some(end),
        end_zone: END_ZONE,
    };
    let turn = travel.phi_turn(e0.angle, target);
    let at_end = wrap_pi(turn.rest - target).abs() > 1e-9;
    let report = Report {
        axis: &axis,
        which,
        json,
        target,
        // The motor's zero is not the encoder's: progress shows the motor's position in the
        // encoder's frame (the encoder itself is read once the axis has stopped).
        offset: wrap_pi(e0.angle - m0.position),
        started: Instant::now(),
    };
    if json {
        let line = json!({
            "event": "start",
            "axis": which.name(),
            "time": now(),
            "encoder_deg": e0.angle.to_degrees(),
            "encoder_counts": e0.counts,
            "target_deg": target.to_degrees(),
            "turn_deg": turn.angle.to_degrees(),
            "travel_end_deg": end.to_degrees(),
            "stops_at_end": at_end,
            "motor": report.motor_json(&m0),
        });
        outln!("{line}");
    } else {
        outln!(
            "{}: encoder at {:.6}°, to {:.6}°: turning {:.4}° (the travel ends at {:.4}°, \
             which the axis never turns through)",
            which.name(),
            e0.angle.to_degrees(),
            target.to_degrees(),
            turn.angle.to_degrees(),
            end.to_degrees()
        );
        if at_end {
            outln!(
                "the target lies within {:.0}′ beyond the end of the travel: the axis stops at \
                 the end, {:.6}°, as the station's moves do",
                END_ZONE.to_degrees() * 60.0,
                end.to_degrees()
            );
        }
    }
    let mut term = signal(SignalKind::terminate()).context("cannot handle SIGTERM")?;
    let mut int = signal(SignalKind::interrupt()).context("cannot handle SIGINT")?;
    let mut progress = tokio::time::interval(PROGRESS_EVERY);
    let mv = axis.move_to(target);
    tokio::pin!(mv);
    loop {
        tokio::select! {
            stop = &mut mv => return reached(&report, stop).await,
            _ = progress.tick() => report.progress().await,
            _ = int.recv() => return interrupted(&report, "Ctrl-C", "SIGINT").await,
            _ = term.recv() => return interrupted(&report, "SIGTERM", "SIGTERM").await,
        }
    }
}

/// Reports the end of a move that ran to its end, or failed.
async fn reached(
    report: &Report<'_>,
    stop: diflux_devices::DeviceResult<diflux_devices::AxisStop>,
) -> Result<()> {
    let stop = match stop {
        Ok(stop) => stop,
        Err(e) => {
            let e = anyhow::Error::from(e);
            let outcome = Outcome::Failed {
                signal: None,
                error: &e,
            };
            report.end(&outcome, None).await;
            return Err(e);
        }
    };
    let rest = (&stop.motor, stop.encoder.angle, stop.encoder.counts);
    report.end(&Outcome::Reached, Some(rest)).await;
    if !report.json {
        outln!(
            "stopped: encoder {:.6}° ({} counts), {:+.2}″ from the target",
            stop.encoder.angle.to_degrees(),
            stop.encoder.counts,
            wrap_pi(stop.encoder.angle - report.target).to_degrees() * 3600.0
        );
    }
    Ok(())
}

/// Stops the motor after the move was cut short by `what` (the signal `signal`), and fails
/// naming where the axis came to rest.
async fn interrupted(report: &Report<'_>, what: &str, signal: &str) -> Result<()> {
    let axis = report.axis;
    let stopped = async {
        axis.motor.stop().await?;
        let rest = wait_stopped(axis).await?;
        let e = axis.encoder.read().await?;
        anyhow::Ok((rest, e))
    }
    .await;
    let (rest, e) = match stopped {
        Ok(r) => r,
        Err(error) => {
            let error = error.context(format!("{what}: the move could not be stopped"));
            let outcome = Outcome::Failed {
                signal: Some(signal),
                error: &error,
            };
            report.end(&outcome, None).await;
            return Err(error);
        }
    };
    report
        .end(
            &Outcome::Stopped { signal },
            Some((&rest, e.angle, e.counts)),
        )
        .await;
    bail!(
        "{what}: the move was stopped; the axis came to rest with its encoder at {:.6}° ({})",
        e.angle.to_degrees(),
        describe_state(&rest)
    )
}

/// Polls the motor until it no longer moves, within the axis's move timeout.
async fn wait_stopped(axis: &Axis) -> Result<MotorState> {
    let deadline = Instant::now() + axis.move_timeout;
    loop {
        let m = axis.motor.state().await?;
        if !m.moving {
            return Ok(m);
        }
        if Instant::now() >= deadline {
            bail!(
                "{} still moving {} s after the stop command (status word {:#06x})",
                axis.motor.name(),
                axis.move_timeout.as_secs(),
                m.status_word
            );
        }
        tokio::time::sleep(axis.motor.poll_interval()).await;
    }
}

fn describe_state(m: &MotorState) -> String {
    let mut what = vec![if m.in_position {
        "in position"
    } else {
        "stopped"
    }];
    if m.fault {
        what.push("fault");
    }
    if m.stall {
        what.push("stall");
    }
    format!(
        "motor {}, status word {:#06x}, fault code {:#06x}",
        what.join(", "),
        m.status_word,
        m.fault_code
    )
}

/// Stops the axis, waits until it is still, and shows where its encoder is.
pub async fn stop_axis(s: &Settings, which: Which) -> Result<()> {
    let axis = connect_axis(s, which)?;
    axis.motor.stop().await?;
    let rest = wait_stopped(&axis).await?;
    let e = axis.encoder.read().await?;
    outln!(
        "{}: stopped; encoder {:.6}° ({} counts); {}",
        which.name(),
        e.angle.to_degrees(),
        e.counts,
        describe_state(&rest)
    );
    Ok(())
}

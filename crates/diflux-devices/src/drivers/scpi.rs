//! Fluxgate electronics with an analog output read through a SCPI digital voltmeter
//! (`ScpiVoltmeter`), over a raw TCP socket or a serial line.
//!
//! The voltmeter is configured before the first reading and again after any link failure
//! (it may have been power-cycled); `SYST:ERR?` is read after each configuration command,
//! so that a refused setting is reported with the command that caused it.

use std::time::Duration;

use async_trait::async_trait;
use diflux_protocol::scpi::{self, Averaging, ReadCommand, ScpiVoltmeter};
use tokio::sync::Mutex;

use super::fluxgate::{check_sample_count, check_summary};
use super::protocol_kind;
use crate::error::{DeviceError, DeviceErrorKind, DeviceResult};
use crate::traits::{Device, DeviceKind, Fluxgate, FluxgateReading, Identity, Location};
use crate::transport::LineLink;

/// Most entries read from the error queue after one command (a queue that never empties is
/// itself a fault).
const MAX_QUEUED_ERRORS: usize = 20;

/// A fluxgate read through a SCPI voltmeter.
#[derive(Debug)]
pub struct ScpiFluxgate {
    name: String,
    line: LineLink,
    timeout: Duration,
    profile: ScpiVoltmeter,
    time_scale: f64,
    probe_samples: u16,
    /// How many times a query is sent again after a lost, late or cut reply.
    repeats: u32,
    /// The sample count the voltmeter is configured for; `None` until it is configured.
    configured: Mutex<Option<u16>>,
}

impl ScpiFluxgate {
    pub(crate) fn new(
        name: &str,
        line: LineLink,
        timeout: Duration,
        profile: ScpiVoltmeter,
        time_scale: f64,
        probe_samples: u16,
        repeats: u32,
    ) -> Self {
        Self {
            name: name.to_string(),
            line,
            timeout,
            profile,
            time_scale,
            probe_samples,
            repeats,
            configured: Mutex::new(None),
        }
    }

    /// Returns the wall-clock timeout of a measurement over `samples`: the acquisition time
    /// plus the request timeout as margin.
    pub fn timeout_for(&self, samples: u16) -> Duration {
        let acquisition = f64::from(samples) * self.profile.sample_s() / self.time_scale;
        Duration::from_secs_f64(acquisition) + self.timeout
    }

    fn err(&self, kind: impl Into<DeviceErrorKind>) -> DeviceError {
        DeviceError::new(&self.name, kind)
    }

    /// Sends a query and decodes its reply with `decode`, again after a lost, late or cut
    /// reply or one `decode` finds garbled, up to `repeats`.
    async fn query_with<T>(
        &self,
        command: &str,
        timeout: Duration,
        decode: impl Fn(&[u8]) -> Result<T, diflux_protocol::ProtocolError>,
    ) -> DeviceResult<T> {
        self.query_repeating(command, timeout, self.repeats, decode)
            .await
    }

    /// Sends the query of an acquisition once: the station times the reading by the call,
    /// and a repeated acquisition would be the samples of a later window than that.
    async fn acquisition<T>(
        &self,
        command: &str,
        timeout: Duration,
        decode: impl Fn(&[u8]) -> Result<T, diflux_protocol::ProtocolError>,
    ) -> DeviceResult<T> {
        self.query_repeating(command, timeout, 0, decode).await
    }

    async fn query_repeating<T>(
        &self,
        command: &str,
        timeout: Duration,
        repeats: u32,
        decode: impl Fn(&[u8]) -> Result<T, diflux_protocol::ProtocolError>,
    ) -> DeviceResult<T> {
        let request = self.profile.command(command);
        super::repeating(
            &self.name,
            &self.line,
            repeats,
            || self.line.query_line(&request, timeout),
            |line| decode(line).map_err(protocol_kind),
        )
        .await
        .map_err(|e| self.err(e))
    }

    async fn send(&self, command: &str) -> DeviceResult<()> {
        self.line
            .send(&self.profile.command(command), self.timeout)
            .await
            .map_err(|e| self.err(e))
    }

    /// Sends a configuration command and reads the error queue it may have filled.
    async fn configure_with(&self, command: &str) -> DeviceResult<()> {
        self.send(command).await?;
        self.check_errors(command).await
    }

    /// Reads `SYST:ERR?` until the queue is empty; the first entry is the error reported.
    async fn check_errors(&self, after: &str) -> DeviceResult<()> {
        let mut first = None;
        for _ in 0..MAX_QUEUED_ERRORS {
            match self
                .query_with("SYST:ERR?", self.timeout, scpi::parse_error)
                .await?
            {
                None => break,
                Some((code, message)) => {
                    first.get_or_insert((code, message));
                }
            }
        }
        match first {
            None => Ok(()),
            Some((code, message)) => Err(self.err(DeviceErrorKind::InstrumentError {
                command: after.to_string(),
                code,
                message,
            })),
        }
    }

    /// Configures the voltmeter for `samples` per reading, fully the first time and only the
    /// sample count afterwards.
    async fn configure(&self, configured: &mut Option<u16>, samples: u16) -> DeviceResult<()> {
        match *configured {
            Some(n) if n == samples => return Ok(()),
            Some(_) => self.configure_with(&format!("SAMP:COUN {samples}")).await?,
            None => {
                for command in self.profile.configuration(samples) {
                    self.configure_with(&command).await?;
                }
            }
        }
        *configured = Some(samples);
        Ok(())
    }

    /// Reads one measurement's volts: every sample, or the instrument's statistics.
    async fn acquire(&self, samples: u16) -> DeviceResult<(f64, f64, Vec<f64>)> {
        let acquisition = self.timeout_for(samples);
        match self.profile.averaging {
            Averaging::Driver => {
                let values = match self.profile.read_command {
                    ReadCommand::Read => {
                        self.acquisition("READ?", acquisition, scpi::parse_values)
                            .await?
                    }
                    ReadCommand::Fetch => {
                        self.send("INIT").await?;
                        self.acquisition("FETC?", acquisition, scpi::parse_values)
                            .await?
                    }
                };
                if values.len() != usize::from(samples) {
                    return Err(self.err(DeviceErrorKind::BadReply(
                        diflux_protocol::ProtocolError::Mismatch(format!(
                            "{} readings, {samples} requested",
                            values.len()
                        )),
                    )));
                }
                let (mean, std) = scpi::mean_and_std(&values);
                Ok((mean, std, values))
            }
            Averaging::Instrument => {
                self.send("CALC:AVER:CLE").await?;
                self.send("INIT").await?;
                self.acquisition("*OPC?", acquisition, |line| Ok(line.to_vec()))
                    .await?;
                let number = |v: Vec<f64>| -> DeviceResult<f64> {
                    match v.as_slice() {
                        [x] => Ok(*x),
                        _ => Err(self.err(DeviceErrorKind::BadReply(
                            diflux_protocol::ProtocolError::Mismatch(format!(
                                "{} values where one was expected",
                                v.len()
                            )),
                        ))),
                    }
                };
                let values = |command| self.query_with(command, self.timeout, scpi::parse_values);
                let mean = number(values("CALC:AVER:AVER?").await?)?;
                let std = number(values("CALC:AVER:SDEV?").await?)?;
                let count = number(values("CALC:AVER:COUN?").await?)?;
                if count != f64::from(samples) {
                    return Err(self.err(DeviceErrorKind::BadReply(
                        diflux_protocol::ProtocolError::Mismatch(format!(
                            "statistics over {count} readings, {samples} requested"
                        )),
                    )));
                }
                Ok((mean, std, vec![mean]))
            }
        }
    }
}

#[async_trait]
impl Device for ScpiFluxgate {
    fn name(&self) -> &str {
        &self.name
    }

    fn kind(&self) -> DeviceKind {
        DeviceKind::Fluxgate
    }

    fn location(&self) -> Location {
        Location {
            port: self.line.endpoint().to_string(),
            address: "SCPI".into(),
        }
    }

    async fn identify(&self) -> DeviceResult<Identity> {
        let id = self
            .query_with("*IDN?", self.timeout, scpi::parse_identity)
            .await?;
        Ok(Identity {
            model: format!("{} {}", id.manufacturer, id.model),
            firmware: id.firmware,
            serial: Some(id.serial),
        })
    }

    async fn check(&self) -> DeviceResult<String> {
        check_summary(self.measure(self.probe_samples).await)
    }
}

#[async_trait]
impl Fluxgate for ScpiFluxgate {
    async fn measure(&self, samples: u16) -> DeviceResult<FluxgateReading> {
        check_sample_count(samples, self.profile.max_samples).map_err(|k| self.err(k))?;
        let mut configured = self.configured.lock().await;
        let result = async {
            self.configure(&mut configured, samples).await?;
            self.acquire(samples).await
        }
        .await;
        let (mean_v, std_v, values) = match result {
            Ok(r) => r,
            Err(e) => {
                if matches!(e.kind, DeviceErrorKind::Link(_)) {
                    // After a lost link the voltmeter may have restarted with its defaults.
                    *configured = None;
                }
                return Err(e);
            }
        };
        if values.iter().any(|v| scpi::is_overload(*v)) || mean_v.abs() > self.profile.range_v {
            return Err(self.err(DeviceErrorKind::Saturated));
        }
        Ok(FluxgateReading {
            mean_nt: self.profile.nt(mean_v),
            std_nt: std_v * self.profile.scale_nt_per_v.abs(),
            samples,
            status: 0,
        })
    }
}

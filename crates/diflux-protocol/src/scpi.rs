//! Fluxgate electronics with an analog output read through a SCPI digital voltmeter (raw
//! socket, usually TCP port 5025, or a serial line): the commands that configure the
//! voltmeter, the replies it gives, and the conversion of volts to nT.
//!
//! Configuration: `*RST` (optional), `*CLS`, `CONF:<function> <range>`,
//! `<function>:NPLC <nplc>`, `SAMP:COUN <n>`, for instrument-side averaging
//! `CALC:AVER:STAT ON`, then the profile's extra commands; afterwards `SYST:ERR?` is read
//! until it answers `+0,"No error"`, and any other entry fails the configuration. A reading
//! is `READ?` (or `INIT` and `FETC?`), which answers the n readings as comma-separated NR3
//! numbers; with instrument-side averaging, `INIT`, `*OPC?` and then `CALC:AVER:AVER?`,
//! `CALC:AVER:SDEV?` and `CALC:AVER:COUN?`.

use serde::{Deserialize, Serialize};

use crate::error::{ProtocolError, garbled};
use crate::line::{NumberFormat, parse_number};

/// The value a SCPI instrument returns for an overloaded input (9.9E+37).
pub const OVERLOAD: f64 = 9.9e37;

/// The command that reads the values of a measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReadCommand {
    /// `READ?`: trigger and return the readings in one query.
    Read,
    /// `INIT`, then `FETC?`: start the measurement, then fetch its readings.
    Fetch,
}

/// Where the samples of one fluxgate reading are averaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Averaging {
    /// The voltmeter returns every sample; the driver computes mean and deviation.
    Driver,
    /// The voltmeter's statistics (`CALC:AVER`) give mean, deviation and count.
    Instrument,
}

/// A SCPI digital voltmeter reading the analog output of fluxgate electronics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScpiVoltmeter {
    /// The line terminator of commands and replies.
    pub terminator: String,
    /// The measurement function, as written after `CONF:` (`VOLT:DC`).
    pub function: String,
    /// The measuring range (V); the fluxgate's output must stay within it.
    pub range_v: f64,
    /// Integration time in power-line cycles.
    pub nplc: f64,
    /// The mains frequency (Hz) the power-line cycles count.
    pub line_frequency_hz: f64,
    /// Extra time per sample beyond the integration (autozero, settling), s.
    pub overhead_s: f64,
    /// How a measurement is read.
    pub read_command: ReadCommand,
    /// Where the samples are averaged.
    pub averaging: Averaging,
    /// The fluxgate's output scale: nT per volt.
    pub scale_nt_per_v: f64,
    /// Added after scaling, nT.
    pub offset_nt: f64,
    /// Most samples one measurement may ask for.
    pub max_samples: u16,
    /// Whether the configuration starts with `*RST`.
    pub reset: bool,
    /// Commands sent after the standard configuration, in order (trigger, autozero, filter).
    pub setup: Vec<String>,
}

impl Default for ScpiVoltmeter {
    fn default() -> Self {
        Self {
            terminator: "\n".into(),
            function: "VOLT:DC".into(),
            range_v: 10.0,
            nplc: 1.0,
            line_frequency_hz: 50.0,
            overhead_s: 0.0,
            read_command: ReadCommand::Read,
            averaging: Averaging::Driver,
            scale_nt_per_v: 100.0,
            offset_nt: 0.0,
            max_samples: 1000,
            reset: true,
            setup: Vec::new(),
        }
    }
}

/// The identity a voltmeter answers to `*IDN?`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScpiIdentity {
    /// Manufacturer.
    pub manufacturer: String,
    /// Model.
    pub model: String,
    /// Serial number.
    pub serial: String,
    /// Firmware version.
    pub firmware: String,
}

impl ScpiVoltmeter {
    /// Returns the seconds one sample takes.
    pub fn sample_s(&self) -> f64 {
        self.nplc / self.line_frequency_hz + self.overhead_s
    }

    /// Returns the samples per second, what the station uses to turn an averaging time into a
    /// sample count.
    pub fn sample_rate_hz(&self) -> f64 {
        1.0 / self.sample_s()
    }

    /// Frames a command.
    pub fn command(&self, text: &str) -> Vec<u8> {
        format!("{text}{}", self.terminator).into_bytes()
    }

    /// Returns the configuration commands, in order, before `SYST:ERR?` is checked.
    pub fn configuration(&self, samples: u16) -> Vec<String> {
        let mut out = Vec::new();
        if self.reset {
            out.push("*RST".to_string());
        }
        out.push("*CLS".to_string());
        out.push(format!("CONF:{} {}", self.function, self.range_v));
        out.push(format!("{}:NPLC {}", self.function, self.nplc));
        out.push(format!("SAMP:COUN {samples}"));
        if self.averaging == Averaging::Instrument {
            out.push("CALC:AVER:STAT ON".to_string());
        }
        out.extend(self.setup.iter().cloned());
        out
    }

    /// Returns the longest reply a measurement can give: `max_samples` NR3 numbers and their
    /// commas.
    pub fn longest_reply(&self) -> usize {
        usize::from(self.max_samples) * 24 + 64
    }

    /// Returns the volts of a reading in nT.
    pub fn nt(&self, volts: f64) -> f64 {
        volts * self.scale_nt_per_v + self.offset_nt
    }

    /// Checks the settings; the error names the field.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let positive = |name, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err((name, "must be > 0".to_string()))
            }
        };
        positive("range_v", self.range_v)?;
        positive("nplc", self.nplc)?;
        positive("line_frequency_hz", self.line_frequency_hz)?;
        if !(self.overhead_s.is_finite() && self.overhead_s >= 0.0) {
            return Err(("overhead_s", "must be >= 0".into()));
        }
        if !(self.scale_nt_per_v.is_finite() && self.scale_nt_per_v != 0.0) {
            return Err(("scale_nt_per_v", "must be a finite non-zero number".into()));
        }
        if !self.offset_nt.is_finite() {
            return Err(("offset_nt", "must be finite".into()));
        }
        if self.max_samples == 0 {
            return Err(("max_samples", "must be > 0".into()));
        }
        if self.terminator.is_empty() || !self.terminator.ends_with('\n') {
            return Err((
                "terminator",
                "must end with a line feed (\"\\n\" or \"\\r\\n\")".into(),
            ));
        }
        if self.function.trim().is_empty() || self.function.contains(char::is_whitespace) {
            return Err(("function", "must be a SCPI header such as VOLT:DC".into()));
        }
        if let Some(bad) = self.setup.iter().find(|c| c.is_empty() || c.contains('\n')) {
            return Err(("setup", format!("command {bad:?} is empty or spans lines")));
        }
        Ok(())
    }
}

/// Returns a reply line without its terminator.
pub fn reply_text(line: &[u8]) -> Result<&str, ProtocolError> {
    let text = std::str::from_utf8(line)
        .map_err(|_| garbled("SCPI reply", "not text"))?
        .trim_end_matches(['\r', '\n']);
    if line.last() != Some(&b'\n') {
        return Err(ProtocolError::Truncated {
            what: "SCPI reply",
            needed: line.len() + 1,
            got: line.len(),
        });
    }
    Ok(text)
}

/// Parses the reply to `*IDN?`: manufacturer, model, serial, firmware.
pub fn parse_identity(line: &[u8]) -> Result<ScpiIdentity, ProtocolError> {
    let text = reply_text(line)?;
    let f: Vec<&str> = text.split(',').map(str::trim).collect();
    match f.as_slice() {
        [manufacturer, model, serial, firmware] if !model.is_empty() => Ok(ScpiIdentity {
            manufacturer: manufacturer.to_string(),
            model: model.to_string(),
            serial: serial.to_string(),
            firmware: firmware.to_string(),
        }),
        _ => Err(garbled(
            "*IDN? reply",
            format!("'{text}' is not manufacturer,model,serial,firmware"),
        )),
    }
}

/// Parses the reply to `SYST:ERR?`: `None` for `+0,"No error"`, else the code and message.
pub fn parse_error(line: &[u8]) -> Result<Option<(i32, String)>, ProtocolError> {
    let text = reply_text(line)?;
    let (code, message) = text
        .split_once(',')
        .ok_or_else(|| garbled("SYST:ERR? reply", format!("'{text}' has no comma")))?;
    let code: i32 = code
        .trim()
        .parse()
        .map_err(|_| garbled("SYST:ERR? reply", format!("code '{code}' in '{text}'")))?;
    let message = message.trim().trim_matches('"').to_string();
    Ok((code != 0).then_some((code, message)))
}

/// Parses comma-separated NR1/NR2/NR3 numbers.
pub fn parse_values(line: &[u8]) -> Result<Vec<f64>, ProtocolError> {
    let text = reply_text(line)?;
    text.split(',')
        .map(|v| {
            parse_number(NumberFormat::Decimal, v.trim())
                .ok_or_else(|| garbled("SCPI reading", format!("'{v}' in '{text}'")))
        })
        .collect()
}

/// Returns the mean and sample standard deviation of `values` (deviation 0 for one value).
pub fn mean_and_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

/// Returns whether a reading is the instrument's overload value.
pub fn is_overload(volts: f64) -> bool {
    volts.abs() >= OVERLOAD * 0.99
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn configuration_sequence() {
        let v = ScpiVoltmeter {
            averaging: Averaging::Instrument,
            setup: vec!["TRIG:SOUR IMM".into()],
            ..ScpiVoltmeter::default()
        };
        assert_eq!(
            v.configuration(20),
            [
                "*RST",
                "*CLS",
                "CONF:VOLT:DC 10",
                "VOLT:DC:NPLC 1",
                "SAMP:COUN 20",
                "CALC:AVER:STAT ON",
                "TRIG:SOUR IMM"
            ]
        );
        assert_eq!(v.command("READ?"), b"READ?\n");
        assert!((v.sample_rate_hz() - 50.0).abs() < 1e-12);
        assert_eq!(v.nt(0.5), 50.0);
        assert!(v.validate().is_ok());
        let bad = ScpiVoltmeter {
            nplc: 0.0,
            ..ScpiVoltmeter::default()
        };
        assert_eq!(bad.validate().unwrap_err().0, "nplc");
    }

    #[test]
    fn replies() {
        let id = parse_identity(b"Keysight Technologies,34465A,MY12345678,A.03.01\n").unwrap();
        assert_eq!(
            (id.model.as_str(), id.serial.as_str()),
            ("34465A", "MY12345678")
        );
        assert!(parse_identity(b"just a name\n").is_err());
        assert_eq!(parse_error(b"+0,\"No error\"\n").unwrap(), None);
        assert_eq!(
            parse_error(b"-222,\"Data out of range\"\r\n").unwrap(),
            Some((-222, "Data out of range".into()))
        );
        assert!(parse_error(b"nonsense\n").is_err());
        assert_eq!(
            parse_values(b"+1.23450000E-01,-2.0E+00,+3\n").unwrap(),
            [0.12345, -2.0, 3.0]
        );
        assert!(parse_values(b"+1.0E+00,abc\n").is_err());
        assert!(matches!(
            parse_values(b"+1.0E+00"),
            Err(ProtocolError::Truncated { .. })
        ));
        assert!(is_overload(9.9e37) && !is_overload(10.5));
        let (m, s) = mean_and_std(&[1.0, 2.0, 3.0]);
        assert_eq!((m, s), (2.0, 1.0));
    }

    #[test]
    fn settings_from_toml() {
        let v: ScpiVoltmeter =
            toml::from_str("scale_nt_per_v = 200.0\naveraging = \"instrument\"\n").unwrap();
        assert_eq!(v.scale_nt_per_v, 200.0);
        assert_eq!(v.averaging, Averaging::Instrument);
        assert!(toml::from_str::<ScpiVoltmeter>("scale = 1.0\n").is_err());
    }
}

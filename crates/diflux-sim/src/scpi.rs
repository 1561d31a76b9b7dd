//! The SCPI digital voltmeter that reads the simulated fluxgate electronics' analog output,
//! volts = (nT − offset) / scale of the station's `ScpiVoltmeter`. It answers the commands of
//! `docs/devices.md` ("SCPI voltmeter") in their short or long forms, keeps an error queue,
//! and takes its samples at its configured integration time.

use std::collections::VecDeque;

use diflux_protocol::scpi::{OVERLOAD, ScpiVoltmeter};

use crate::world::World;

/// Identity the simulated voltmeter answers to `*IDN?`.
pub const IDENTITY: &str = "Diflux Simulated Instruments,DVM-SIM,SIM0004,1.00";

/// Most samples one measurement may take.
const MAX_COUNT: u16 = 50_000;

/// The voltmeter's settings and queues.
#[derive(Debug, Clone)]
pub struct VoltmeterState {
    range_v: f64,
    nplc: f64,
    count: u16,
    statistics: bool,
    statistics_values: Vec<f64>,
    last: Vec<f64>,
    errors: VecDeque<(i32, &'static str)>,
}

impl Default for VoltmeterState {
    fn default() -> Self {
        Self {
            range_v: 10.0,
            nplc: 10.0,
            count: 1,
            statistics: false,
            statistics_values: Vec::new(),
            last: Vec::new(),
            errors: VecDeque::new(),
        }
    }
}

impl VoltmeterState {
    /// Carries out a command that changes a setting; the error it queues, if refused.
    fn set(&mut self, header: &str, arg: &str) -> Result<(), (i32, &'static str)> {
        const OUT_OF_RANGE: (i32, &str) = (-222, "Data out of range");
        const ILLEGAL: (i32, &str) = (-224, "Illegal parameter value");
        let number = arg.parse::<f64>().ok().filter(|v| v.is_finite());
        let upper = header.to_ascii_uppercase();
        match header {
            h if header_is(h, "*RST") => {
                *self = VoltmeterState {
                    errors: std::mem::take(&mut self.errors),
                    ..VoltmeterState::default()
                };
            }
            h if header_is(h, "*CLS") => self.errors.clear(),
            h if header_is(h.split(':').next().unwrap_or(""), "CONFigure") => {
                let r = number.ok_or(ILLEGAL)?;
                if !(r > 0.0 && r <= 1000.0) {
                    return Err(OUT_OF_RANGE);
                }
                self.range_v = r;
                self.count = 1;
            }
            _ if upper.ends_with(":NPLC") || upper.ends_with(":NPLCYCLES") => {
                let n = number.ok_or(ILLEGAL)?;
                if !(0.001..=200.0).contains(&n) {
                    return Err(OUT_OF_RANGE);
                }
                self.nplc = n;
            }
            h if header_is(h, "SAMPle:COUNt") => {
                let n = arg.parse::<u16>().map_err(|_| ILLEGAL)?;
                if !(1..=MAX_COUNT).contains(&n) {
                    return Err(OUT_OF_RANGE);
                }
                self.count = n;
            }
            h if header_is(h, "CALCulate:AVERage:STATe") => {
                self.statistics = matches!(arg.to_ascii_uppercase().as_str(), "ON" | "1");
                self.statistics_values.clear();
            }
            h if header_is(h, "CALCulate:AVERage:CLEar") => self.statistics_values.clear(),
            // Settings a station's `setup` commonly adds, accepted as they are.
            h if header_is(h, "TRIGger:SOURce")
                || header_is(h, "TRIGger:COUNt")
                || header_is(h, "TRIGger:DELay")
                || header_is(h, "DISPlay")
                || upper.ends_with(":ZERO:AUTO")
                || upper.ends_with(":IMPEDANCE:AUTO")
                || upper.ends_with(":IMP:AUTO") => {}
            _ => return Err((-113, "Undefined header")),
        }
        Ok(())
    }
}

/// What the voltmeter does with one command line.
#[derive(Debug, Clone, PartialEq)]
pub enum ScpiStep {
    /// Nothing to answer.
    Silent,
    /// Answer this text (without terminator).
    Reply(String),
    /// Take `count` samples from instrument time `t_req`, lasting `duration_s`; then answer
    /// the values (`READ?`) or nothing (`INIT`).
    Measure {
        /// Samples.
        count: u16,
        /// Start (Unix s, instrument time).
        t_req: f64,
        /// Acquisition time (instrument s).
        duration_s: f64,
        /// Whether the values are the reply.
        reply: bool,
    },
}

/// Whether `header` is `pattern` in its short form (the upper-case part of each node) or its
/// long form, in any case, with an optional leading colon.
fn header_is(header: &str, pattern: &str) -> bool {
    let h: Vec<&str> = header.trim_start_matches(':').split(':').collect();
    let p: Vec<&str> = pattern.split(':').collect();
    h.len() == p.len()
        && h.iter().zip(&p).all(|(node, pat)| {
            let short: String = pat.chars().filter(|c| !c.is_ascii_lowercase()).collect();
            node.eq_ignore_ascii_case(&short) || node.eq_ignore_ascii_case(pat)
        })
}

fn format_values(values: &[f64]) -> String {
    values
        .iter()
        .map(|v| format!("{v:+.8E}"))
        .collect::<Vec<_>>()
        .join(",")
}

impl World {
    /// The station's voltmeter (the default one when the station has none).
    fn voltmeter(&self) -> ScpiVoltmeter {
        self.desc.voltmeter.clone().unwrap_or_default()
    }

    /// Answers one SCPI command line at instrument time `t`.
    pub fn scpi(&mut self, line: &str, t: f64) -> ScpiStep {
        let line = line.trim();
        if line.is_empty() {
            return ScpiStep::Silent;
        }
        let (header, arg) = line.split_once(' ').unwrap_or((line, ""));
        let meter = self.voltmeter();
        let v = &mut self.voltmeter_state;
        let reply = |text: String| ScpiStep::Reply(text);
        match header {
            h if header_is(h, "*IDN?") => reply(IDENTITY.into()),
            h if header_is(h, "*OPC?") => reply("1".into()),
            h if header_is(h, "CALCulate:AVERage:AVERage?") => {
                let s = &v.statistics_values;
                let mean = if s.is_empty() {
                    0.0
                } else {
                    s.iter().sum::<f64>() / s.len() as f64
                };
                reply(format_values(&[mean]))
            }
            h if header_is(h, "CALCulate:AVERage:SDEViation?") => {
                let (_, sd) = diflux_protocol::scpi::mean_and_std(&v.statistics_values);
                reply(format_values(&[sd]))
            }
            h if header_is(h, "CALCulate:AVERage:COUNt?") => {
                reply(format_values(&[v.statistics_values.len() as f64]))
            }
            h if header_is(h, "SYSTem:ERRor?") || header_is(h, "SYSTem:ERRor:NEXT?") => {
                reply(match v.errors.pop_front() {
                    Some((code, text)) => format!("{code:+},\"{text}\""),
                    None => "+0,\"No error\"".into(),
                })
            }
            h if header_is(h, "FETCh?") => reply(format_values(&v.last)),
            h if header_is(h, "READ?") || header_is(h, "INITiate") => {
                let sample_s = v.nplc / meter.line_frequency_hz + meter.overhead_s;
                ScpiStep::Measure {
                    count: v.count,
                    t_req: t,
                    duration_s: f64::from(v.count) * sample_s,
                    reply: header_is(header, "READ?"),
                }
            }
            _ => {
                if let Err(e) = v.set(header, arg.trim()) {
                    v.errors.push_back(e);
                }
                ScpiStep::Silent
            }
        }
    }

    /// Takes the samples of a measurement started at `t_req` and returns their volts, the
    /// overload value for a sample beyond the range (or of saturated electronics).
    pub fn scpi_measure(&mut self, count: u16, t_req: f64) -> Vec<f64> {
        let meter = self.voltmeter();
        let state = &self.voltmeter_state;
        let rate = 1.0 / (state.nplc / meter.line_frequency_hz + meter.overhead_s);
        let range = state.range_v;
        let statistics = state.statistics;
        let (samples, saturated) = self.fluxgate_samples(count, t_req, rate);
        let limit = self.desc.fluxgate.range_nt;
        let volts: Vec<f64> = samples
            .iter()
            .map(|nt| {
                let v = (nt - meter.offset_nt) / meter.scale_nt_per_v;
                // An electronics output at its limit, or beyond the input's 120 % over-range.
                if (saturated && nt.abs() >= limit) || v.abs() > 1.2 * range {
                    OVERLOAD
                } else {
                    v
                }
            })
            .collect();
        let state = &mut self.voltmeter_state;
        if statistics {
            state.statistics_values.extend(&volts);
        }
        state.last = volts.clone();
        volts
    }

    /// The reply text of a finished `READ?`.
    pub fn scpi_values(volts: &[f64]) -> String {
        format_values(volts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::SimConfig;

    #[test]
    fn headers_match_in_short_and_long_forms() {
        assert!(header_is("CONF:VOLT:DC", "CONFigure:VOLTage:DC"));
        assert!(header_is(":configure:voltage:dc", "CONFigure:VOLTage:DC"));
        assert!(header_is("SYST:ERR?", "SYSTem:ERRor?"));
        assert!(!header_is("SYST:ER?", "SYSTem:ERRor?"));
        assert!(header_is("*idn?", "*IDN?"));
    }

    #[test]
    fn configuration_errors_queue_and_measurements_scale() {
        let mut w = World::new(SimConfig::default().noiseless(), 1_797_033_600.0);
        let t = 1_797_033_600.0;
        assert_eq!(w.scpi("*IDN?", t), ScpiStep::Reply(IDENTITY.into()));
        assert_eq!(w.scpi("CONF:VOLT:DC 10", t), ScpiStep::Silent);
        assert_eq!(
            w.scpi("SYST:ERR?", t),
            ScpiStep::Reply("+0,\"No error\"".into())
        );
        w.scpi("SAMP:COUN 0", t);
        w.scpi("FOO:BAR", t);
        assert_eq!(
            w.scpi("SYST:ERR?", t),
            ScpiStep::Reply("-222,\"Data out of range\"".into())
        );
        assert_eq!(
            w.scpi("SYST:ERR?", t),
            ScpiStep::Reply("-113,\"Undefined header\"".into())
        );
        w.scpi("VOLT:DC:NPLC 1", t);
        w.scpi("SAMP:COUN 5", t);
        let ScpiStep::Measure {
            count, duration_s, ..
        } = w.scpi("READ?", t)
        else {
            panic!()
        };
        assert_eq!(count, 5);
        assert!((duration_s - 0.1).abs() < 1e-12, "5 samples of 1/50 s");
        // The default voltmeter: 100 nT per volt.
        let volts = w.scpi_measure(5, t);
        let nt = w.readings.last().unwrap().true_mean_nt;
        let mean = volts.iter().sum::<f64>() / 5.0;
        if nt.abs() < 1000.0 {
            assert!((mean * 100.0 - nt).abs() < 1e-6, "{mean} V for {nt} nT");
        } else {
            assert!(volts.iter().all(|v| *v == OVERLOAD));
        }
    }
}

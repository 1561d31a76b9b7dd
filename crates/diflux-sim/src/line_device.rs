//! Line devices described by template (`diflux_protocol::line`) as the simulator serves
//! them: a request is recognised by the description's request templates, and the reply is
//! written with the command's `reply_format`, each field's physical value turned back into
//! the number its conversion reads (raw = (physical − offset) / scale) and written in its
//! format (`LineCodec::write_reply`). The project's own `$BODY*HH` devices keep their exact
//! built-in lines. The scalar magnetometer's stream is written by its description in
//! `transport::scalar`.

use diflux_protocol::fluxgate::{self, FluxgateReading};
use diflux_protocol::inclinometer;
use diflux_protocol::line::{LineCodec, LineProtocol};
use diflux_protocol::mark;

use crate::faults::DeviceId;
use crate::world::{AsciiAction, World};

/// The compiled descriptions of the line devices that do not speak the built-in protocol.
#[derive(Debug, Clone, Default)]
pub struct DescribedLines {
    inclinometer: Option<LineCodec>,
    fluxgate: Option<LineCodec>,
    mark: Option<LineCodec>,
}

impl DescribedLines {
    /// Compiles each description that differs from its device's built-in one (a description
    /// that does not compile was refused when the station's configuration was checked; the
    /// device then keeps the built-in protocol).
    pub fn new(inclinometer: &LineProtocol, fluxgate: &LineProtocol, mark: &LineProtocol) -> Self {
        let described = |p: &LineProtocol, builtin: LineProtocol| {
            (*p != builtin).then(|| p.compile().ok()).flatten()
        };
        Self {
            inclinometer: described(inclinometer, inclinometer::default_line()),
            fluxgate: described(fluxgate, fluxgate::default_line()),
            mark: described(mark, mark::default_line()),
        }
    }

    /// The described codec of `dev`, if it has one.
    pub fn codec(&self, dev: DeviceId) -> Option<&LineCodec> {
        match dev {
            DeviceId::Inclinometer => self.inclinometer.as_ref(),
            DeviceId::Fluxgate => self.fluxgate.as_ref(),
            DeviceId::Mark => self.mark.as_ref(),
            _ => None,
        }
    }
}

/// The framed reply to `command` with `fields` (physical values), written by the
/// description (`LineCodec::write_reply`) so that its own reply pattern reads it back; `None`
/// when no way of writing the numbers matches the pattern.
fn reply_of(codec: &LineCodec, command: &str, fields: &[(&str, f64)]) -> Option<String> {
    String::from_utf8(codec.write_reply(command, fields)?).ok()
}

impl World {
    /// Answers one line to a device with a described protocol; a request that is no
    /// described command, or a reply the description cannot write, gets no answer.
    pub(crate) fn described_line(
        &mut self,
        dev: DeviceId,
        codec: &LineCodec,
        line: &[u8],
        t: f64,
    ) -> Option<AsciiAction> {
        let (command, args) = codec.parse_request(line).ok()?;
        let latency = self.cfg.inclinometer.latency_ms / 1000.0;
        let reply = |line: String| AsciiAction::Reply {
            line,
            delay_s: latency,
        };
        if command == "identify" {
            let (model, firmware, serial) = match dev {
                DeviceId::Inclinometer => ("SIM-TILT", "1.03", "SIM0001"),
                DeviceId::Fluxgate => ("SIM-FGE", "2.10", "SIM0002"),
                _ => ("SIM-MRK", "1.00", "SIM0003"),
            };
            let values = [
                ("model", model.to_string()),
                ("firmware", firmware.to_string()),
                ("serial", serial.to_string()),
            ];
            let line = codec.encode_reply("identify", &values).ok()?;
            return String::from_utf8(line).ok().map(reply);
        }
        self.advance(t);
        match (dev, command.as_str()) {
            (DeviceId::Inclinometer, inclinometer::READ) => {
                let r = self.tilt_reading(t);
                let fields = [
                    ("x", r.x_arcsec),
                    ("y", r.y_arcsec),
                    ("temperature", r.temperature_c),
                    ("status", f64::from(r.status)),
                ];
                reply_of(codec, &command, &fields).map(reply)
            }
            (DeviceId::Mark, mark::READ) => {
                let r = self.mark_reading(t);
                let fields = [
                    ("level", f64::from(r.level)),
                    ("status", f64::from(r.status)),
                ];
                reply_of(codec, &command, &fields).map(reply)
            }
            (DeviceId::Fluxgate, fluxgate::AVERAGE) => {
                let n: u16 = args.get("samples")?.parse().ok()?;
                (1..=self.desc.fluxgate.max_samples)
                    .contains(&n)
                    .then_some(AsciiAction::Average { n, t_req: t })
            }
            _ => None,
        }
    }

    /// The reply line of a finished fluxgate average, in the electronics' protocol.
    pub fn fluxgate_reply(&self, r: &FluxgateReading) -> Option<String> {
        match self.lines.codec(DeviceId::Fluxgate) {
            None => Some(r.encode()),
            Some(codec) => {
                let fields = [
                    ("mean", r.mean_nt),
                    ("std", r.std_nt),
                    ("samples", f64::from(r.samples)),
                    ("status", f64::from(r.status)),
                ];
                reply_of(codec, fluxgate::AVERAGE, &fields)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::SimConfig;
    use diflux_protocol::line::{Checksum, Conversion, Exchange, Framing, NumberFormat};
    use std::collections::BTreeMap;

    /// The TILT-9 of docs/devices.md: `GA;CRC\n` → `A X=+001234 Y=-000056 T=+19.25;CRC\n`.
    fn tilt9() -> LineProtocol {
        LineProtocol {
            framing: Framing {
                prefix: String::new(),
                checksum: Checksum::Crc16ModbusHex,
                checksum_separator: ";".into(),
                terminator: "\n".into(),
            },
            identify: Some(Exchange {
                request: "ID".into(),
                reply: r"^ID (?P<model>\S+) (?P<firmware>\S+) (?P<serial>\S+)$".into(),
                reply_format: Some("ID {model} {firmware} {serial}".into()),
            }),
            commands: BTreeMap::from([(
                "read".to_string(),
                Exchange {
                    request: "GA".into(),
                    reply: r"^A X=(?P<x>[-+][0-9]+) Y=(?P<y>[-+][0-9]+) T=(?P<temperature>[-+][0-9.]+)$"
                        .into(),
                    reply_format: Some("A X={x} Y={y} T={temperature}".into()),
                },
            )]),
            stream: None,
            error_reply: Some("^E (?P<code>[0-9]+)$".into()),
            fields: BTreeMap::from([
                (
                    "x".to_string(),
                    Conversion {
                        number: NumberFormat::Integer,
                        scale: 0.206264806,
                        offset: 0.0,
                        format: None,
                    },
                ),
                (
                    "y".to_string(),
                    Conversion {
                        number: NumberFormat::Integer,
                        scale: 0.206264806,
                        offset: 0.0,
                        format: None,
                    },
                ),
            ]),
            gap_ms: 0,
        }
    }

    #[test]
    fn a_described_inclinometer_answers_in_its_own_protocol() {
        let mut cfg = SimConfig::default().noiseless();
        cfg.profiles.inclinometer.line = tilt9();
        let mut w = World::new(cfg, 1_797_033_600.0);
        let codec = tilt9().compile().unwrap();
        let t = 1_797_033_600.0;
        let AsciiAction::Reply { line, .. } = w.ascii(
            DeviceId::Inclinometer,
            &codec.request("read", &[]).unwrap(),
            t,
        ) else {
            panic!("no reply");
        };
        let r = codec.reply("read", line.as_bytes()).unwrap();
        let truth = w.tilt_reading(t);
        // Whole µrad: within 0.11″.
        assert!(
            (r.required("x").unwrap() - truth.x_arcsec).abs() < 0.11,
            "{line}"
        );
        assert!(
            (r.required("y").unwrap() - truth.y_arcsec).abs() < 0.11,
            "{line}"
        );
        let AsciiAction::Reply { line, .. } = w.ascii(
            DeviceId::Inclinometer,
            &codec.identify_request().unwrap(),
            t,
        ) else {
            panic!("no identity");
        };
        assert!(line.starts_with("ID SIM-TILT 1.03 SIM0001;"), "{line}");
        // The built-in `$TLT?` is no longer understood.
        assert_eq!(
            w.ascii(DeviceId::Inclinometer, b"$TLT?*73\r\n", t),
            AsciiAction::Nothing
        );
    }
}

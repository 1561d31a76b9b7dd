//! The simulated world: the station field, the instrument's true state and every device's
//! answer, evaluated at instrument time. Transports call into it with the clock's `now`.

use std::collections::HashMap;
use std::f64::consts::TAU;

use diflux_model::angles::{ARCMIN, ARCSEC, DEG, wrap_pi, wrap_tau};
use diflux_model::instrument::{
    InstrumentErrors, Pose, frame_without_collimation, inclinometer_dips, sensor_axis,
};
use diflux_protocol::ExceptionCode;
use diflux_protocol::ascii::{self, Identity};
use diflux_protocol::encoder::EncoderStatus;
use diflux_protocol::fluxgate::{self, FluxgateReading, FluxgateRequest};
use diflux_protocol::inclinometer::{self, TiltReading};
use diflux_protocol::mark::{self, MarkReading};
use diflux_protocol::modbus::{RegRef, Request, Response, Table};
use diflux_protocol::regmap::Quantity;
use diflux_protocol::station::StationDescription;
use nalgebra::Vector3;
use serde::Serialize;

use crate::axis::{AxisParams, AxisSim};
use crate::config::SimConfig;
use crate::drive::DriveSim;
use crate::faults::{DeviceId, LinkFault};
use crate::line_device::DescribedLines;
use crate::rng::Rng;
use crate::station::field::FieldModel;
use crate::station::variometer::Variometer;

/// Which axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum AxisId {
    /// Vertical axis (φ).
    Azimuth = 0,
    /// Horizontal axis (β).
    Elevation = 1,
}

/// What the simulator knows about one fluxgate reading it served.
#[derive(Debug, Clone, Serialize)]
pub struct ReadingTruth {
    /// Request time (Unix s).
    pub t_start: f64,
    /// Reply time (Unix s).
    pub t_end: f64,
    /// Samples averaged.
    pub samples: u16,
    /// True azimuth φ of the sensor (radians) at mid-reading.
    pub phi_rad: f64,
    /// True β (radians) at mid-reading.
    pub beta_rad: f64,
    /// True field D (radians) at mid-reading.
    pub declination_rad: f64,
    /// True field I (radians) at mid-reading.
    pub inclination_rad: f64,
    /// True field F (nT) at mid-reading.
    pub intensity_nt: f64,
    /// Noise-free mean output (scale, offset and drift applied, no clamping) (nT).
    pub true_mean_nt: f64,
    /// Mean the electronics reported (nT).
    pub reported_mean_nt: f64,
    /// Whether the reading was flagged saturated.
    pub saturated: bool,
}

#[derive(Debug, Clone)]
pub(crate) struct LinkEntry {
    pub fault: LinkFault,
    pub remaining: Option<u32>,
}

/// An ASCII device's answer to one line.
#[derive(Debug, Clone, PartialEq)]
pub enum AsciiAction {
    /// Send `line` after `delay_s` instrument seconds.
    Reply {
        /// The reply line.
        line: String,
        /// Latency (instrument s).
        delay_s: f64,
    },
    /// Average `n` fluxgate samples starting at `t_req`, reply when done.
    Average {
        /// Samples.
        n: u16,
        /// Request time (Unix s).
        t_req: f64,
    },
    /// No answer: the line is no request the device's described protocol knows.
    Nothing,
}

/// The whole simulated state.
pub struct World {
    /// Configuration.
    pub cfg: SimConfig,
    /// Random draws.
    pub rng: Rng,
    /// True field at the DI pier.
    pub field: FieldModel,
    /// The variometer.
    pub vario: Variometer,
    /// Instrument errors (offset_nt = S0 at start).
    pub errors: InstrumentErrors,
    /// Instrument time at start (Unix s).
    pub t_start: f64,
    /// Azimuth and elevation axes.
    pub axes: [AxisSim; 2],
    /// Encoder counts frozen by a stuck-encoder fault.
    pub encoder_stuck: [Option<u32>; 2],
    /// Fluxgate forced into saturation.
    pub fluxgate_saturate: bool,
    /// Inclinometer forced out of range.
    pub inclinometer_out_of_range: bool,
    /// Variometer seconds before this instant are written as missing (Unix s).
    pub variometer_gap_until: f64,
    /// Fluxgate readings served.
    pub readings: Vec<ReadingTruth>,
    /// Every device as the simulator presents it.
    pub desc: StationDescription,
    /// The drives of the azimuth and elevation axes.
    pub drives: [DriveSim; 2],
    /// The SCPI voltmeter's settings and queues.
    pub voltmeter_state: crate::scpi::VoltmeterState,
    /// The line devices whose described protocol is not the built-in one.
    pub lines: DescribedLines,
    pub(crate) link: HashMap<DeviceId, LinkEntry>,
}

impl World {
    /// The world of a configuration at instrument time `t_start`.
    pub fn new(cfg: SimConfig, t_start: f64) -> Self {
        let mut rng = Rng::new(cfg.seed);
        let field = FieldModel::new(&cfg.field, &mut rng);
        let vario = Variometer::new(cfg.variometer.clone(), t_start);
        let i = &cfg.instrument;
        let errors = InstrumentErrors {
            gamma: i.gamma_arcsec * ARCSEC,
            epsilon: i.epsilon_arcsec * ARCSEC,
            offset_nt: cfg.fluxgate.offset_nt,
            wobble_e: i.wobble_e_arcsec * ARCSEC,
            wobble_f: i.wobble_f_arcsec * ARCSEC,
            encoder_k: i.encoder_k_arcsec * ARCSEC,
            axis_tilt_m: i.axis_tilt_m_arcsec * ARCSEC,
            encoder_g: i.encoder_g_arcsec * ARCSEC,
        };
        let desc = cfg.description();
        let params = |axis: usize| AxisParams {
            counts_per_rev: desc.motors[axis].counts_per_rev,
            settle_s: i.settle_s,
            scatter_rad: i.stop_scatter_arcmin * ARCMIN,
            scatter_per_rad: i.stop_scatter_per_degree_arcsec * ARCSEC / DEG,
            scatter_floor_rad: if i.stop_scatter_arcmin > 0.0 {
                i.stop_scatter_floor_arcsec * ARCSEC
            } else {
                0.0
            },
        };
        let axes = [
            AxisSim::new(params(0), i.initial_azimuth_deg * DEG, t_start),
            AxisSim::new(params(1), i.initial_elevation_deg * DEG, t_start),
        ];
        let drive = |axis: usize| {
            let counts = axes[axis].target;
            if cfg.station.is_none() {
                // The built-in controller also homes.
                DriveSim::of_profile(&cfg.profiles.motor, counts)
            } else {
                DriveSim::new(desc.motors[axis].clone(), counts, None)
            }
        };
        let drives = [drive(0), drive(1)];
        let lines = DescribedLines::new(
            &desc.inclinometer.line,
            &desc.fluxgate.line,
            &desc.mark.line,
        );
        Self {
            cfg,
            rng,
            field,
            vario,
            errors,
            t_start,
            axes,
            encoder_stuck: [None, None],
            fluxgate_saturate: false,
            inclinometer_out_of_range: false,
            variometer_gap_until: f64::NEG_INFINITY,
            readings: Vec::new(),
            desc,
            drives,
            voltmeter_state: crate::scpi::VoltmeterState::default(),
            lines,
            link: HashMap::new(),
        }
    }

    /// The device behind a Modbus unit ID.
    pub fn unit_device(&self, unit: u8) -> Option<DeviceId> {
        let u = &self.desc.units;
        [
            (Some(u.motor_azimuth), DeviceId::MotorAzimuth),
            (Some(u.motor_elevation), DeviceId::MotorElevation),
            (Some(u.encoder_azimuth), DeviceId::EncoderAzimuth),
            (Some(u.encoder_elevation), DeviceId::EncoderElevation),
            (u.inclinometer, DeviceId::Inclinometer),
        ]
        .into_iter()
        .find(|(u, _)| *u == Some(unit))
        .map(|(_, d)| d)
    }

    /// Unit IDs of the motors and encoders on the bus: azimuth motor, elevation motor,
    /// azimuth encoder, elevation encoder.
    pub fn units(&self) -> [u8; 4] {
        let u = &self.desc.units;
        [
            u.motor_azimuth,
            u.motor_elevation,
            u.encoder_azimuth,
            u.encoder_elevation,
        ]
    }

    /// Every unit ID served on the bus and the gateway.
    pub fn all_units(&self) -> Vec<u8> {
        self.desc
            .units
            .named()
            .into_iter()
            .map(|(_, u)| u)
            .collect()
    }

    /// Takes the pending link fault of a device (counting down a limited one).
    pub fn take_link_fault(&mut self, dev: DeviceId) -> Option<LinkFault> {
        let entry = self.link.get_mut(&dev)?;
        let fault = entry.fault;
        if let Some(n) = entry.remaining.as_mut() {
            *n -= 1;
            if *n == 0 {
                self.link.remove(&dev);
            }
        }
        Some(fault)
    }

    /// S0 at time t (drift included).
    pub fn offset_at(&self, t: f64) -> f64 {
        self.cfg.fluxgate.offset_nt
            + self.cfg.fluxgate.offset_drift_nt_per_hour * (t - self.t_start) / 3600.0
    }

    /// The instrument errors at time t (S0 with its drift).
    pub fn errors_at(&self, t: f64) -> InstrumentErrors {
        InstrumentErrors {
            offset_nt: self.offset_at(t),
            ..self.errors
        }
    }

    /// The true pose at time t.
    pub fn pose_at(&self, t: f64) -> Pose {
        let i = &self.cfg.instrument;
        Pose {
            phi: wrap_tau(self.axes[0].at(t).1 + i.azimuth_zero_deg * DEG),
            beta: self.axes[1].at(t).1 + i.elevation_zero_arcsec * ARCSEC,
            tilt_a: i.tilt_a_arcsec * ARCSEC,
            tilt_b: i.tilt_b_arcsec * ARCSEC,
        }
    }

    /// Noise-free fluxgate output (nT) at time t: scale × field along the axis + S0(t).
    pub fn fluxgate_true(&self, t: f64) -> f64 {
        let pose = self.pose_at(t);
        let u = sensor_axis(&pose, &self.errors);
        self.cfg.fluxgate.scale * u.dot(&self.field.vector(t)) + self.offset_at(t)
    }

    /// Noise-free scalar magnetometer value at time t (nT, at the scalar pier).
    pub fn scalar_true(&self, t: f64) -> f64 {
        self.field.vector(t).norm() - self.cfg.scalar.pier_difference_nt
    }

    /// The scalar magnetometer's sample at time t (noise included).
    pub fn scalar_sample(&mut self, t: f64) -> f64 {
        let n = self.rng.gauss(self.cfg.scalar.noise_nt);
        self.scalar_true(t) + n
    }

    /// The variometer line of second t: record (noise included) and scalar F, NaN in a gap.
    pub fn variometer_sample(&mut self, t: f64) -> [f64; 4] {
        if t < self.variometer_gap_until {
            return [f64::NAN; 4];
        }
        let v = self.field.vector(t);
        let r = self.vario.record(&v, t);
        let s = self.cfg.variometer.noise_nt;
        let f = self.scalar_sample(t);
        [
            r[0] + self.rng.gauss(s),
            r[1] + self.rng.gauss(s),
            r[2] + self.rng.gauss(s),
            f,
        ]
    }

    /// Brings the axes' motion up to time t.
    pub(crate) fn advance(&mut self, t: f64) {
        for a in &mut self.axes {
            a.advance(t);
        }
    }

    fn encoder_counts(&self, axis: usize, t: f64) -> u32 {
        if let Some(c) = self.encoder_stuck[axis] {
            return c;
        }
        self.desc.encoders[axis].angle_to_counts(self.axes[axis].at(t).1)
    }

    /// Freezes (or releases) an encoder at its count at time t.
    pub fn set_encoder_stuck(&mut self, axis: AxisId, stuck: bool, t: f64) {
        let i = axis as usize;
        self.encoder_stuck[i] = None;
        if stuck {
            self.encoder_stuck[i] = Some(self.encoder_counts(i, t));
        }
    }

    /// Readable registers of a device at time t: (table, address, value).
    fn registers(&mut self, dev: DeviceId, t: f64) -> Vec<(Table, u16, u16)> {
        match dev {
            DeviceId::MotorAzimuth => self.drives[0].registers(&self.axes[0], t),
            DeviceId::MotorElevation => self.drives[1].registers(&self.axes[1], t),
            DeviceId::EncoderAzimuth => self.encoder_registers(0, t),
            DeviceId::EncoderElevation => self.encoder_registers(1, t),
            DeviceId::Inclinometer => self.inclinometer_registers(t),
            _ => Vec::new(),
        }
    }

    /// The registers of the encoder of `axis` at time t, as its profile maps them.
    fn encoder_registers(&self, axis: usize, t: f64) -> Vec<(Table, u16, u16)> {
        let p = &self.desc.encoders[axis];
        let mut regs = Vec::new();
        // A count the position type cannot carry leaves the registers unmapped.
        let position = p
            .encode_position(self.encoder_counts(axis, t))
            .unwrap_or_default();
        let status = EncoderStatus {
            valid: true,
            error: false,
        };
        let reg = |r: RegRef, k: u16, w: u16| (r.table, r.address.wrapping_add(k), w);
        regs.extend((0u16..).zip(position).map(|(k, w)| reg(p.position, k, w)));
        regs.push(reg(p.status, 0, p.encode_status(&status)));
        if let Some(r) = p.counts_per_rev_readback {
            let [r0, r1] = p.word_order.split(p.counts_per_rev);
            regs.extend([reg(r, 0, r0), reg(r, 1, r1)]);
        }
        if let Some(r) = p.model {
            regs.push((r.table, r.address, 0x0E18));
        }
        if let Some(r) = p.firmware {
            regs.push((r.table, r.address, 0x0200));
        }
        regs
    }

    /// The registers of a Modbus inclinometer at time t (none for a line inclinometer).
    fn inclinometer_registers(&mut self, t: f64) -> Vec<(Table, u16, u16)> {
        let Some(map) = self.desc.inclinometer.registers.clone() else {
            return Vec::new();
        };
        let r = self.tilt_reading(t);
        let mut regs = Vec::new();
        let mut put = |q: &Quantity, value: f64| {
            if let Ok(words) = q.encode(value) {
                regs.extend(
                    (0u16..)
                        .zip(words)
                        .map(|(k, w)| (q.table, q.address.wrapping_add(k), w)),
                );
            }
        };
        put(&map.x, r.x_arcsec);
        put(&map.y, r.y_arcsec);
        if let Some(q) = &map.temperature {
            put(q, r.temperature_c);
        }
        if let Some(s) = map.status {
            regs.push((s.table, s.address, map.encode_status(r.status)));
        }
        if let Some(m) = map.model {
            regs.push((m.table, m.address, 0x0712));
        }
        if let Some(f) = map.firmware {
            regs.push((f.table, f.address, 0x0103));
        }
        regs
    }

    /// Answers a Modbus request to `unit` at time t; `None` if no device has that unit ID.
    pub fn modbus(&mut self, unit: u8, req: &Request, t: f64) -> Option<Response> {
        let dev = self.unit_device(unit)?;
        self.advance(t);
        let exception = |code| Response::Exception {
            function: req.function(),
            code,
        };
        Some(match req {
            Request::ReadHolding { address, count } | Request::ReadInput { address, count } => {
                let table = if matches!(req, Request::ReadHolding { .. }) {
                    Table::Holding
                } else {
                    Table::Input
                };
                let regs = self.registers(dev, t);
                let values: Option<Vec<u16>> = (0..*count)
                    .map(|k| {
                        let a = address.checked_add(k)?;
                        regs.iter()
                            .find(|(tb, ad, _)| *tb == table && *ad == a)
                            .map(|r| r.2)
                    })
                    .collect();
                match values {
                    Some(values) => Response::Registers {
                        function: req.function(),
                        values,
                    },
                    None => exception(ExceptionCode::IllegalDataAddress),
                }
            }
            Request::WriteSingle { address, value } => {
                match self.write(dev, &[(*address, *value)], t) {
                    Ok(()) => Response::WriteSingle {
                        address: *address,
                        value: *value,
                    },
                    Err(c) => exception(c),
                }
            }
            Request::WriteMultiple { address, values } => {
                let Some(pairs) = values
                    .iter()
                    .enumerate()
                    .map(|(k, v)| address.checked_add(k as u16).map(|a| (a, *v)))
                    .collect::<Option<Vec<_>>>()
                else {
                    return Some(exception(ExceptionCode::IllegalDataAddress));
                };
                match self.write(dev, &pairs, t) {
                    Ok(()) => Response::WriteMultiple {
                        address: *address,
                        count: values.len() as u16,
                    },
                    Err(c) => exception(c),
                }
            }
        })
    }

    fn write(&mut self, dev: DeviceId, pairs: &[(u16, u16)], t: f64) -> Result<(), ExceptionCode> {
        let axis = match dev {
            DeviceId::MotorAzimuth => 0,
            DeviceId::MotorElevation => 1,
            _ => return Err(ExceptionCode::IllegalDataAddress),
        };
        self.drives[axis].write(&mut self.axes[axis], pairs, t, &mut self.rng)
    }

    /// Makes an axis's controller report a drive fault at time t.
    pub fn motor_fault(&mut self, axis: AxisId, t: f64) {
        self.axes[axis as usize].drive_fault(t);
    }

    /// Answers one line to an ASCII device at time t.
    pub fn ascii(&mut self, dev: DeviceId, line: &[u8], t: f64) -> AsciiAction {
        if let Some(codec) = self.lines.codec(dev).cloned() {
            return self
                .described_line(dev, &codec, line, t)
                .unwrap_or(AsciiAction::Nothing);
        }
        let reply = |line: String, delay_s: f64| AsciiAction::Reply { line, delay_s };
        let (cmd, args) = match ascii::parse_request(line) {
            Ok(r) => r,
            Err(diflux_protocol::ProtocolError::BadChecksum { .. }) => {
                return reply(ascii::encode_error(ascii::ERR_CHECKSUM), 0.005);
            }
            Err(_) => return reply(ascii::encode_error(ascii::ERR_UNKNOWN_COMMAND), 0.005),
        };
        let latency = self.cfg.inclinometer.latency_ms / 1000.0;
        if cmd == "IDN?" && args.is_empty() {
            let (model, firmware, serial) = match dev {
                DeviceId::Inclinometer => ("DFX-TLT2", "1.03", "SIM0001"),
                DeviceId::Fluxgate => ("DFX-FGE1", "2.10", "SIM0002"),
                _ => ("DFX-MRK1", "1.00", "SIM0003"),
            };
            let id = Identity {
                model: model.into(),
                firmware: firmware.into(),
                serial: serial.into(),
            };
            return reply(id.encode(), latency);
        }
        self.advance(t);
        match (dev, cmd.as_str()) {
            (DeviceId::Inclinometer, "TLT?") if args.is_empty() => {
                reply(self.tilt_reading(t).encode(), latency)
            }
            (DeviceId::Mark, "MRK?") if args.is_empty() => {
                reply(self.mark_reading(t).encode(), latency)
            }
            (DeviceId::Inclinometer, "TLT?") | (DeviceId::Mark, "MRK?") => {
                reply(ascii::encode_error(ascii::ERR_BAD_ARGUMENT), 0.005)
            }
            (DeviceId::Fluxgate, "AVG") => {
                match FluxgateRequest::parse(line, &self.desc.fluxgate) {
                    Ok(FluxgateRequest::Average(n)) => AsciiAction::Average { n, t_req: t },
                    _ => reply(ascii::encode_error(ascii::ERR_BAD_ARGUMENT), 0.005),
                }
            }
            _ => reply(ascii::encode_error(ascii::ERR_UNKNOWN_COMMAND), 0.005),
        }
    }

    /// The inclinometer's reading at time t.
    pub fn tilt_reading(&mut self, t: f64) -> TiltReading {
        let c = &self.cfg.inclinometer;
        let pose = self.pose_at(t);
        let (along, across) = inclinometer_dips(pose.phi, pose.tilt_a, pose.tilt_b);
        let mut x = along / ARCSEC + c.offset_x_arcsec + self.rng.gauss(c.noise_arcsec);
        let mut y = across / ARCSEC + c.offset_y_arcsec + self.rng.gauss(c.noise_arcsec);
        let range = self.desc.inclinometer.range_arcsec;
        let mut status = 0;
        if self.inclinometer_out_of_range {
            x = range;
            status |= inclinometer::STATUS_X_RANGE;
        }
        if x.abs() > range {
            x = x.clamp(-range, range);
            status |= inclinometer::STATUS_X_RANGE;
        }
        if y.abs() > range {
            y = y.clamp(-range, range);
            status |= inclinometer::STATUS_Y_RANGE;
        }
        TiltReading {
            x_arcsec: x,
            y_arcsec: y,
            temperature_c: c.temperature_c,
            status,
        }
    }

    /// The mark detector's level at time t.
    pub fn mark_reading(&mut self, t: f64) -> MarkReading {
        let m = &self.cfg.mark;
        let level = self.mark_level_true(t) + self.rng.gauss(m.noise);
        let full = f64::from(self.desc.mark.full_scale);
        let mut status = 0;
        if level >= full {
            status |= mark::STATUS_SATURATED;
        }
        MarkReading {
            level: level.clamp(0.0, full).round() as u16,
            status,
        }
    }

    /// Noise-free mark signal at time t: peaked where the laser (parallel to the sensor axis,
    /// in either face) points at the mark.
    pub fn mark_level_true(&self, t: f64) -> f64 {
        let m = &self.cfg.mark;
        // The laser sits on the horizontal-axis frame with the fluxgate: its line of sight is
        // that frame's x axis, through the same rigid-body chain (tilt, encoder errors,
        // trunnion tilt, wobble), without the fluxgate's own collimation.
        let frame = frame_without_collimation(&self.pose_at(t), &self.errors_at(t));
        let los = frame.row(0);
        let az = los[1].atan2(los[0]);
        let el = (-los[2]).asin();
        let daz = wrap_pi(az - m.azimuth_deg * DEG) * el.cos() / (m.width_arcsec * ARCSEC);
        let del = wrap_pi(el - m.elevation_deg * DEG) / (m.width_elevation_arcsec * ARCSEC);
        m.background + m.peak * (-0.5 * (daz * daz + del * del)).exp()
    }

    /// Averages n fluxgate samples from t_req (at the electronics' sample rate) and records
    /// the reading's truth.
    pub fn fluxgate_average(&mut self, n: u16, t_req: f64) -> FluxgateReading {
        let rate = self.desc.fluxgate.sample_rate_hz;
        let (samples, saturated) = self.fluxgate_samples(n, t_req, rate);
        let nf = f64::from(n);
        let mean = samples.iter().sum::<f64>() / nf;
        let std = if n > 1 {
            (samples.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (nf - 1.0)).sqrt()
        } else {
            0.0
        };
        FluxgateReading {
            mean_nt: mean,
            std_nt: std,
            samples: n,
            status: if saturated {
                fluxgate::STATUS_SATURATED
            } else {
                0
            },
        }
    }

    /// Takes n fluxgate samples (nT) from t_req at `rate` samples per second, clamped to the
    /// linear range (then flagged saturated), and records the reading's truth.
    pub fn fluxgate_samples(&mut self, n: u16, t_req: f64, rate: f64) -> (Vec<f64>, bool) {
        let range = self.desc.fluxgate.range_nt;
        let noise = self.cfg.fluxgate.noise_nt;
        let mut saturated = self.fluxgate_saturate;
        let mut samples = Vec::with_capacity(n as usize);
        let mut true_sum = 0.0;
        for k in 0..n {
            let t = t_req + (f64::from(k) + 0.5) / rate;
            let s = self.fluxgate_true(t);
            true_sum += s;
            let mut v = s + self.rng.gauss(noise);
            if self.fluxgate_saturate {
                v = range.copysign(v);
            }
            if v.abs() > range {
                v = v.clamp(-range, range);
                saturated = true;
            }
            samples.push(v);
        }
        let nf = f64::from(n.max(1));
        let mean = samples.iter().sum::<f64>() / nf;
        let t_end = t_req + f64::from(n) / rate;
        let mid = 0.5 * (t_req + t_end);
        let pose = self.pose_at(mid);
        let f = self.field.field(mid);
        self.readings.push(ReadingTruth {
            t_start: t_req,
            t_end,
            samples: n,
            phi_rad: pose.phi,
            beta_rad: pose.beta,
            declination_rad: f.declination,
            inclination_rad: f.inclination,
            intensity_nt: f.intensity,
            true_mean_nt: true_sum / nf,
            reported_mean_nt: mean,
            saturated,
        });
        (samples, saturated)
    }

    /// The field vector at the DI pier at time t.
    pub fn field_vector(&self, t: f64) -> Vector3<f64> {
        self.field.vector(t)
    }
}

/// Wraps an angle into [0, 2π) (re-exported for the truth API).
pub fn wrap_angle(a: f64) -> f64 {
    a.rem_euclid(TAU)
}

#[cfg(test)]
mod tests {
    use super::*;
    use diflux_model::instrument::sensor_output;
    use diflux_protocol::encoder::EncoderProfile;
    use diflux_protocol::motor::{MotorCommand, MotorProfile};

    const T0: f64 = 1_797_033_600.0;

    fn world() -> World {
        World::new(SimConfig::default().noiseless(), T0)
    }

    fn move_to(w: &mut World, unit: u8, deg: f64, t: f64) -> f64 {
        let p = MotorProfile::default();
        let c = p.angle_to_counts(deg * DEG);
        assert!(matches!(
            w.modbus(unit, &p.write_target(c), t),
            Some(Response::WriteMultiple { .. })
        ));
        assert!(matches!(
            w.modbus(unit, &p.write_command(MotorCommand::MoveAbsolute), t),
            Some(Response::WriteSingle { .. })
        ));
        let axis = if unit == 1 { 0 } else { 1 };
        t + w.axes[axis].last_move_duration() + 0.001
    }

    #[test]
    fn fluxgate_agrees_with_the_model_without_noise() {
        // A wide linear range so an arbitrary pose does not saturate.
        let mut cfg = SimConfig::default().noiseless();
        cfg.profiles.fluxgate.range_nt = 100_000.0;
        let mut w = World::new(cfg, T0);
        let mut t = move_to(&mut w, 1, 100.0, T0);
        t = move_to(&mut w, 2, 30.0, t);
        let r = w.fluxgate_average(10, t);
        let mid = t + 0.5;
        let pose = w.pose_at(mid);
        let errs = w.errors_at(mid);
        // Scale applies to the field part only.
        let expect = w.cfg.fluxgate.scale
            * (sensor_output(&w.field.vector(mid), &pose, &errs) - errs.offset_nt)
            + errs.offset_nt;
        // The 10 samples span 1 s of a slowly varying field: the mean is the mid value to µnT.
        assert!(
            (r.mean_nt - expect).abs() < 1e-3,
            "{} vs {expect}",
            r.mean_nt
        );
        assert!((w.readings[0].true_mean_nt - r.mean_nt).abs() < 1e-9);
        // Pose is the commanded encoder angle plus the configured zero offsets.
        assert!((pose.phi - wrap_tau((100.0 + 123.4567) * DEG)).abs() < 1e-12);
        assert!((pose.beta - (30.0 * DEG + 20.0 * ARCSEC)).abs() < 1e-12);
    }

    #[test]
    fn encoders_read_the_circle_quantised() {
        let mut w = world();
        let t = move_to(&mut w, 1, 45.0, T0);
        let p = EncoderProfile::default();
        let Some(Response::Registers { values, .. }) = w.modbus(11, &p.read_position(), t) else {
            panic!()
        };
        let c = p.decode_position(&values).unwrap();
        assert_eq!(c, p.angle_to_counts(45.0 * DEG));
        w.set_encoder_stuck(AxisId::Azimuth, true, t);
        let t2 = move_to(&mut w, 1, 50.0, t);
        let Some(Response::Registers { values, .. }) = w.modbus(11, &p.read_position(), t2) else {
            panic!()
        };
        assert_eq!(
            p.decode_position(&values).unwrap(),
            c,
            "stuck encoder keeps its count"
        );
    }

    #[test]
    fn register_map_and_exceptions() {
        let mut w = world();
        let ex = |r: Option<Response>| match r {
            Some(Response::Exception { code, .. }) => Some(code),
            _ => None,
        };
        assert_eq!(
            ex(w.modbus(
                11,
                &Request::ReadInput {
                    address: 0x10,
                    count: 1
                },
                T0
            )),
            Some(ExceptionCode::IllegalDataAddress)
        );
        assert_eq!(
            ex(w.modbus(
                11,
                &Request::WriteSingle {
                    address: 0,
                    value: 1
                },
                T0
            )),
            Some(ExceptionCode::IllegalDataAddress)
        );
        assert_eq!(
            ex(w.modbus(
                1,
                &Request::WriteSingle {
                    address: 4,
                    value: 9
                },
                T0
            )),
            Some(ExceptionCode::IllegalDataValue)
        );
        assert_eq!(
            ex(w.modbus(
                1,
                &Request::WriteSingle {
                    address: 2,
                    value: 0
                },
                T0
            )),
            Some(ExceptionCode::IllegalDataValue)
        );
        assert_eq!(
            ex(w.modbus(
                1,
                &Request::WriteMultiple {
                    address: 0,
                    values: vec![0x0100, 0]
                },
                T0
            )),
            Some(ExceptionCode::IllegalDataValue)
        );
        assert!(
            w.modbus(
                99,
                &Request::ReadInput {
                    address: 0,
                    count: 1
                },
                T0
            )
            .is_none()
        );
        let Some(Response::Registers { values, .. }) = w.modbus(
            1,
            &Request::ReadInput {
                address: 0x100,
                count: 2,
            },
            T0,
        ) else {
            panic!()
        };
        assert_eq!(values, vec![0x0A01, 0x0102]);
        let Some(Response::Registers { values, .. }) = w.modbus(
            1,
            &Request::ReadInput {
                address: 0,
                count: 4,
            },
            T0,
        ) else {
            panic!()
        };
        assert_eq!(values, vec![0, 0, 0b1_0010, 0]);
        let Some(Response::Registers { values, .. }) = w.modbus(
            12,
            &Request::ReadInput {
                address: 3,
                count: 2,
            },
            T0,
        ) else {
            panic!()
        };
        assert_eq!(values, vec![0x0100, 0x0000]);
        w.motor_fault(AxisId::Azimuth, T0);
        let p = MotorProfile::default();
        assert_eq!(
            ex(w.modbus(1, &p.write_command(MotorCommand::MoveAbsolute), T0)),
            Some(ExceptionCode::ServerDeviceFailure)
        );
    }

    #[test]
    fn inclinometer_sees_tilt_and_offsets() {
        let mut w = world();
        let t = move_to(&mut w, 1, 0.0, T0);
        let r = w.tilt_reading(t);
        let pose = w.pose_at(t);
        let (al, ac) = inclinometer_dips(pose.phi, pose.tilt_a, pose.tilt_b);
        assert!((r.x_arcsec - (al / ARCSEC + 12.0)).abs() < 1e-9);
        assert!((r.y_arcsec - (ac / ARCSEC - 7.0)).abs() < 1e-9);
        w.inclinometer_out_of_range = true;
        assert_eq!(
            w.tilt_reading(t).status & inclinometer::STATUS_X_RANGE,
            inclinometer::STATUS_X_RANGE
        );
    }

    #[test]
    fn mark_signal_peaks_on_the_mark_in_both_faces() {
        let mut w = world();
        let zero: f64 = 123.4567;
        let target = (7.965 - zero).rem_euclid(360.0);
        let t = move_to(&mut w, 1, target, T0);
        let peak = w.mark_level_true(t);
        assert!(peak > 3500.0, "{peak}");
        let t2 = move_to(&mut w, 1, target + 0.1, t);
        assert!(w.mark_level_true(t2) < 100.0);
        // Second face: β = 180°, azimuth turned by 180°.
        let t3 = move_to(&mut w, 1, (target + 180.0).rem_euclid(360.0), t2);
        let t3 = move_to(&mut w, 2, 180.0, t3);
        assert!(w.mark_level_true(t3) > 3400.0);
    }

    #[test]
    fn fluxgate_saturates_beyond_linear_range() {
        let mut w = world();
        // Sensor along the field's horizontal component: ~27000 nT, far beyond ±2000.
        let d: f64 = -5.0 - 123.4567;
        let t = move_to(&mut w, 1, d.rem_euclid(360.0), T0);
        let r = w.fluxgate_average(5, t);
        assert!(r.saturated());
        assert_eq!(r.mean_nt, 2000.0);
        let mut w = world();
        w.fluxgate_saturate = true;
        assert!(w.fluxgate_average(5, T0).saturated());
    }

    #[test]
    fn ascii_dispatch() {
        let mut w = world();
        let AsciiAction::Reply { line, .. } = w.ascii(DeviceId::Inclinometer, b"$IDN?*7C\r\n", T0)
        else {
            panic!()
        };
        assert_eq!(line, "$IDN,DFX-TLT2,1.03,SIM0001*2C\r\n");
        let AsciiAction::Reply { line, .. } = w.ascii(DeviceId::Mark, b"$TLT?*73\r\n", T0) else {
            panic!()
        };
        assert_eq!(line, "$ERR,1*58\r\n");
        let AsciiAction::Reply { line, .. } = w.ascii(DeviceId::Mark, b"$MRK?*00\r\n", T0) else {
            panic!()
        };
        assert_eq!(line, "$ERR,5*5C\r\n");
        let AsciiAction::Reply { line, .. } =
            w.ascii(DeviceId::Fluxgate, ascii::frame("AVG,0").as_bytes(), T0)
        else {
            panic!()
        };
        assert_eq!(line, "$ERR,2*5B\r\n");
        assert_eq!(
            w.ascii(DeviceId::Fluxgate, b"$AVG,50*79\r\n", T0),
            AsciiAction::Average { n: 50, t_req: T0 }
        );
        let AsciiAction::Reply { line, .. } = w.ascii(DeviceId::Inclinometer, b"$TLT?*73\r\n", T0)
        else {
            panic!()
        };
        assert!(line.starts_with("$TLT,"));
    }
}

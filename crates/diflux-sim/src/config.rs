//! The simulator's configuration: the built-in simulated station by default, every field
//! overridable from TOML (unknown keys are rejected). It is read from the `[sim]` section of
//! the daemon's file or from a file of its own, and reports its problems as every section
//! of the configuration does.

use std::path::Path;

use diflux_protocol::DeviceProfiles;
use diflux_protocol::civil;
use diflux_protocol::station::{ModbusUnits, StationDescription};
use diflux_toml::{ConfigError, Document, Issue, Issues, Section, read_file};
use serde::{Deserialize, Serialize};

/// The key of the simulator's section in the daemon's configuration file.
pub const SECTION: &str = "sim";

/// The simulator's configuration, with everything it needs to run; `Default` is the
/// built-in simulated station.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Seed of every random draw (noise, stop scatter, field variation).
    pub seed: u64,
    /// The instrument clock.
    pub clock: ClockConfig,
    /// The geomagnetic field at the DI pier.
    pub field: FieldConfig,
    /// The station's variometer and its IAGA-2002 files.
    pub variometer: VariometerConfig,
    /// The scalar magnetometer.
    pub scalar: ScalarConfig,
    /// The theodolite: error terms, tilt, axes.
    pub instrument: InstrumentConfig,
    /// The fluxgate sensor and electronics.
    pub fluxgate: FluxgateConfig,
    /// The inclinometer.
    pub inclinometer: InclinometerConfig,
    /// The azimuth mark and laser detector.
    pub mark: MarkConfig,
    /// Where devices are served.
    pub endpoints: EndpointsConfig,
    /// Protocol profiles the simulated devices speak.
    pub profiles: DeviceProfiles,
    /// Faults injected at random while the simulator runs (none by default).
    pub faults: RandomFaultsConfig,
    /// The station's devices as its own configuration describes them; when given, the
    /// simulator serves these instead of `profiles`. Not read from the `[sim]` section: the
    /// station hands over its `[devices]` section (`diflux_station::simulated`).
    #[serde(skip)]
    pub station: Option<StationDevices>,
}

/// A station's devices handed to the simulator: what it serves, and the section they were
/// resolved from, which the drivers connect with once pointed at the simulator.
#[derive(Debug, Clone, PartialEq)]
pub struct StationDevices {
    /// Every device, resolved.
    pub description: StationDescription,
    /// The station's `[devices]` section as written, without its `devices` key.
    pub section: toml::Table,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 2026,
            clock: ClockConfig::default(),
            field: FieldConfig::default(),
            variometer: VariometerConfig::default(),
            scalar: ScalarConfig::default(),
            instrument: InstrumentConfig::default(),
            fluxgate: FluxgateConfig::default(),
            inclinometer: InclinometerConfig::default(),
            mark: MarkConfig::default(),
            endpoints: EndpointsConfig::default(),
            profiles: DeviceProfiles::default(),
            faults: RandomFaultsConfig::default(),
            station: None,
        }
    }
}

/// The instrument clock.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClockConfig {
    /// Instrument seconds per real second.
    pub speed: f64,
    /// Instrument time at start, `YYYY-MM-DDTHH:MM:SSZ`; absent = now.
    pub start: Option<String>,
}

impl Default for ClockConfig {
    fn default() -> Self {
        Self {
            speed: 1.0,
            start: None,
        }
    }
}

/// The field at the DI pier: a mean field, a diurnal variation and a smooth irregular part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FieldConfig {
    /// Mean declination (degrees, east positive).
    pub declination_deg: f64,
    /// Mean inclination (degrees, down positive).
    pub inclination_deg: f64,
    /// Mean total intensity (nT).
    pub intensity_nt: f64,
    /// Diurnal (24 h) amplitude of X, Y, Z (nT); the extremum is at `diurnal_peak_hour_utc`.
    pub diurnal_amplitude_nt: [f64; 3],
    /// UTC hour of the diurnal extremum.
    pub diurnal_peak_hour_utc: f64,
    /// RMS of the irregular variation of each component (nT), periods of minutes to hours.
    pub irregular_nt: f64,
}

impl Default for FieldConfig {
    fn default() -> Self {
        Self {
            declination_deg: -5.0,
            inclination_deg: 57.0,
            intensity_nt: 50_000.0,
            diurnal_amplitude_nt: [-20.0, 12.0, 8.0],
            diurnal_peak_hour_utc: 11.0,
            irregular_nt: 1.5,
        }
    }
}

/// Orientation of the variometer's components.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Orientation {
    /// h, e, z: along and across the variometer's reference meridian D0, and down.
    Hez,
    /// x, y, z: geographic north, east, down.
    Xyz,
}

/// The variometer: its baselines, their drift, its noise and its files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VariometerConfig {
    /// Component orientation.
    pub orientation: Orientation,
    /// IAGA code (three letters) in the file header and name.
    pub iaga_code: String,
    /// Station name in the file header.
    pub station_name: String,
    /// Geodetic latitude (degrees).
    pub latitude_deg: f64,
    /// Geodetic longitude (degrees east).
    pub longitude_deg: f64,
    /// Elevation (m).
    pub elevation_m: f64,
    /// HEZ baseline N0 (nT) at start.
    pub n0_nt: f64,
    /// HEZ baseline D0 (degrees) at start.
    pub d0_deg: f64,
    /// XYZ baseline X0 (nT) at start.
    pub x0_nt: f64,
    /// XYZ baseline Y0 (nT) at start.
    pub y0_nt: f64,
    /// Baseline Z0 (nT) at start, both orientations.
    pub z0_nt: f64,
    /// Drift of N0 or X0 (nT per day).
    pub drift1_nt_per_day: f64,
    /// Drift of D0 (arcsec per day) or Y0 (nT per day).
    pub drift2_per_day: f64,
    /// Drift of Z0 (nT per day).
    pub drift_z_nt_per_day: f64,
    /// White noise of each recorded component (nT).
    pub noise_nt: f64,
    /// Write the day's file from 00:00:00 up to the start time when starting.
    pub backfill: bool,
}

impl Default for VariometerConfig {
    fn default() -> Self {
        Self {
            orientation: Orientation::Hez,
            iaga_code: "SIM".into(),
            station_name: "Simulated Station".into(),
            latitude_deg: 48.265,
            longitude_deg: 16.318,
            elevation_m: 1045.0,
            n0_nt: 27_100.0,
            d0_deg: -4.9,
            x0_nt: 27_000.0,
            y0_nt: -2_300.0,
            z0_nt: 41_800.0,
            drift1_nt_per_day: 0.4,
            drift2_per_day: 0.5,
            drift_z_nt_per_day: -0.3,
            noise_nt: 0.02,
            backfill: true,
        }
    }
}

/// The scalar magnetometer on its own pier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScalarConfig {
    /// Pier difference ΔF = F(DI pier) − F(scalar pier) (nT).
    pub pier_difference_nt: f64,
    /// White noise (nT).
    pub noise_nt: f64,
    /// Signal quality reported (0..=99).
    pub quality: u8,
}

impl Default for ScalarConfig {
    fn default() -> Self {
        Self {
            pier_difference_nt: 1.8,
            noise_nt: 0.01,
            quality: 99,
        }
    }
}

/// The theodolite's mechanics (angles in arcsec unless named otherwise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InstrumentConfig {
    /// Collimation γ.
    pub gamma_arcsec: f64,
    /// Collimation ε.
    pub epsilon_arcsec: f64,
    /// Horizontal-axis wobble E.
    pub wobble_e_arcsec: f64,
    /// Horizontal-axis wobble F.
    pub wobble_f_arcsec: f64,
    /// Horizontal-axis encoder error K.
    pub encoder_k_arcsec: f64,
    /// Horizontal-axis tilt M.
    pub axis_tilt_m_arcsec: f64,
    /// Vertical-axis encoder error G.
    pub encoder_g_arcsec: f64,
    /// Vertical-axis tilt A.
    pub tilt_a_arcsec: f64,
    /// Vertical-axis tilt B.
    pub tilt_b_arcsec: f64,
    /// True azimuth (degrees) at azimuth encoder count 0.
    pub azimuth_zero_deg: f64,
    /// True β at elevation encoder count 0.
    pub elevation_zero_arcsec: f64,
    /// Half-width of the uniform stop scatter of the circle around the commanded angle, for
    /// long moves (arcmin).
    pub stop_scatter_arcmin: f64,
    /// Growth of the stop scatter with the length of the move (arcsec per degree moved), up to
    /// `stop_scatter_arcmin`: short corrections stop close.
    pub stop_scatter_per_degree_arcsec: f64,
    /// Stop scatter of the shortest move (arcsec).
    pub stop_scatter_floor_arcsec: f64,
    /// Settle time after a move (s).
    pub settle_s: f64,
    /// Initial azimuth (encoder degrees).
    pub initial_azimuth_deg: f64,
    /// Initial elevation (encoder degrees).
    pub initial_elevation_deg: f64,
}

impl Default for InstrumentConfig {
    fn default() -> Self {
        Self {
            gamma_arcsec: 95.0,
            epsilon_arcsec: -60.0,
            wobble_e_arcsec: 4.0,
            wobble_f_arcsec: -3.0,
            encoder_k_arcsec: 2.0,
            axis_tilt_m_arcsec: 6.0,
            encoder_g_arcsec: 1.5,
            tilt_a_arcsec: 25.0,
            tilt_b_arcsec: -40.0,
            azimuth_zero_deg: 123.4567,
            elevation_zero_arcsec: 20.0,
            stop_scatter_arcmin: 10.0,
            stop_scatter_per_degree_arcsec: 120.0,
            stop_scatter_floor_arcsec: 2.0,
            settle_s: 0.5,
            initial_azimuth_deg: 0.0,
            initial_elevation_deg: 0.0,
        }
    }
}

/// The fluxgate sensor and electronics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FluxgateConfig {
    /// Scale factor of the field part of the output (1 = exact).
    pub scale: f64,
    /// Zero offset S0 at start (nT).
    pub offset_nt: f64,
    /// Offset drift (nT per hour).
    pub offset_drift_nt_per_hour: f64,
    /// White noise of one sample (nT).
    pub noise_nt: f64,
}

impl Default for FluxgateConfig {
    fn default() -> Self {
        Self {
            scale: 1.002,
            offset_nt: 3.2,
            offset_drift_nt_per_hour: 0.05,
            noise_nt: 0.1,
        }
    }
}

/// The inclinometer on the alidade.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InclinometerConfig {
    /// Zero offset of x (arcsec).
    pub offset_x_arcsec: f64,
    /// Zero offset of y (arcsec).
    pub offset_y_arcsec: f64,
    /// White noise (arcsec).
    pub noise_arcsec: f64,
    /// Sensor temperature (°C).
    pub temperature_c: f64,
    /// Reply latency (instrument ms).
    pub latency_ms: f64,
}

impl Default for InclinometerConfig {
    fn default() -> Self {
        Self {
            offset_x_arcsec: 12.0,
            offset_y_arcsec: -7.0,
            noise_arcsec: 0.3,
            temperature_c: 21.5,
            latency_ms: 20.0,
        }
    }
}

/// The azimuth mark and the laser return signal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MarkConfig {
    /// True azimuth of the mark (degrees).
    pub azimuth_deg: f64,
    /// Elevation of the mark (degrees).
    pub elevation_deg: f64,
    /// Gaussian width (σ) of the return signal in azimuth (arcsec).
    pub width_arcsec: f64,
    /// Gaussian width (σ) in elevation (arcsec).
    pub width_elevation_arcsec: f64,
    /// Peak level above background (counts).
    pub peak: f64,
    /// Background level (counts).
    pub background: f64,
    /// Level noise (counts).
    pub noise: f64,
}

impl Default for MarkConfig {
    fn default() -> Self {
        Self {
            azimuth_deg: 7.965,
            elevation_deg: 0.0,
            width_arcsec: 60.0,
            width_elevation_arcsec: 1800.0,
            peak: 3500.0,
            background: 40.0,
            noise: 5.0,
        }
    }
}

/// Unit IDs and the TCP port.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EndpointsConfig {
    /// Modbus TCP port on 127.0.0.1 (0 = any free port).
    pub tcp_port: u16,
    /// Unit ID of the azimuth motor.
    pub motor_azimuth_unit: u8,
    /// Unit ID of the elevation motor.
    pub motor_elevation_unit: u8,
    /// Unit ID of the azimuth encoder.
    pub encoder_azimuth_unit: u8,
    /// Unit ID of the elevation encoder.
    pub encoder_elevation_unit: u8,
    /// Modbus reply latency (instrument ms).
    pub modbus_latency_ms: f64,
    /// The TCP port on 127.0.0.1 of the SCPI voltmeter, when the station reads its fluxgate
    /// through one (0, or a `tcp_port` of 0, = any free port).
    pub scpi_port: u16,
}

impl Default for EndpointsConfig {
    fn default() -> Self {
        use diflux_protocol::profiles::*;
        Self {
            tcp_port: 1502,
            motor_azimuth_unit: UNIT_MOTOR_AZIMUTH,
            motor_elevation_unit: UNIT_MOTOR_ELEVATION,
            encoder_azimuth_unit: UNIT_ENCODER_AZIMUTH,
            encoder_elevation_unit: UNIT_ENCODER_ELEVATION,
            modbus_latency_ms: 2.0,
            scpi_port: 5025,
        }
    }
}

impl SimConfig {
    /// Reads the simulator's own configuration file (its keys at the top level, as in
    /// `config/sim.toml`) and checks it.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = read_file(path)?;
        Self::from_toml(&text).map_err(|e| e.in_file(path))
    }

    /// Parses the simulator's own configuration from TOML text (its keys at the top level)
    /// and checks it.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        Self::from_section(&Document::parse(text)?.root())
    }

    /// Parses the simulator's configuration from a section of a configuration file (the
    /// daemon's `[sim]`, or a whole file of the simulator's own) and checks it; every problem
    /// of its values is returned at once, each located in the file.
    pub fn from_section(section: &Section<'_, '_>) -> Result<Self, ConfigError> {
        section.parse_and_check(Self::check)
    }

    /// Returns every device the simulator serves: the station's when it handed them over,
    /// else those of `profiles` at the unit ids of `endpoints`.
    pub fn description(&self) -> StationDescription {
        match &self.station {
            Some(s) => s.description.clone(),
            None => {
                let e = &self.endpoints;
                let units = ModbusUnits {
                    motor_azimuth: e.motor_azimuth_unit,
                    motor_elevation: e.motor_elevation_unit,
                    encoder_azimuth: e.encoder_azimuth_unit,
                    encoder_elevation: e.encoder_elevation_unit,
                    inclinometer: None,
                };
                StationDescription::from_profiles(&self.profiles, units)
            }
        }
    }

    /// Returns the same station without any random part: no noise, no stop scatter, no
    /// irregular field variation (systematic errors, diurnal variation and drifts stay).
    pub fn noiseless(mut self) -> Self {
        self.field.irregular_nt = 0.0;
        self.variometer.noise_nt = 0.0;
        self.scalar.noise_nt = 0.0;
        self.instrument.stop_scatter_arcmin = 0.0;
        self.fluxgate.noise_nt = 0.0;
        self.inclinometer.noise_arcsec = 0.0;
        self.mark.noise = 0.0;
        self
    }

    /// Returns the instrument time at start (Unix seconds): `now` if the configuration gives
    /// none.
    pub fn start_unix_s(&self, now: f64) -> Result<f64, ConfigError> {
        match &self.clock.start {
            None => Ok(now),
            Some(s) => parse_utc(s)
                .map(|ms| ms as f64 / 1000.0)
                .ok_or_else(|| Issue::new("clock.start", bad_start(s)).into()),
        }
    }

    /// Checks every value the simulator cannot run with; every problem is returned, each
    /// naming its key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let mut issues = Issues::under("");
        self.check(&mut issues);
        issues.into_result()
    }

    /// Records every value the simulator cannot run with in `issues`.
    fn check(&self, issues: &mut Issues) {
        let speed = self.clock.speed;
        if !(speed.is_finite() && speed > 0.0 && speed <= 10_000.0) {
            issues.push("clock.speed", format!("{speed} must be in (0, 10000]"));
        }
        if let Some(start) = &self.clock.start
            && parse_utc(start).is_none()
        {
            issues.push("clock.start", bad_start(start));
        }
        let f = &self.field;
        if !(f.intensity_nt > 1000.0 && f.intensity_nt < 100_000.0) {
            issues.push(
                "field.intensity_nt",
                format!("{} nT must be in (1000, 100000) nT", f.intensity_nt),
            );
        }
        if f.inclination_deg.abs() >= 90.0 {
            issues.push(
                "field.inclination_deg",
                format!("{} ° must be within (-90, 90) °", f.inclination_deg),
            );
        }
        self.variometer.check(issues);
        self.faults.check(issues);
        if self.scalar.quality > 99 {
            issues.push(
                "scalar.quality",
                format!("{} must be 0..=99", self.scalar.quality),
            );
        }
        if !(self.fluxgate.scale > 0.5 && self.fluxgate.scale < 1.5) {
            issues.push(
                "fluxgate.scale",
                format!("{} must be in (0.5, 1.5)", self.fluxgate.scale),
            );
        }
        self.instrument.check(issues);
        self.check_profiles(issues);
        self.endpoints.check(issues);
    }

    /// Records the problems of the protocol profiles the simulated devices speak.
    fn check_profiles(&self, issues: &mut Issues) {
        let p = &self.profiles;
        if p.scalar.interval_s < 0.1 {
            issues.push(
                "profiles.scalar.interval_s",
                format!("{} s must be at least 0.1 s", p.scalar.interval_s),
            );
        }
        if p.fluxgate.sample_rate_hz.is_nan() || p.fluxgate.sample_rate_hz <= 0.0 {
            issues.push(
                "profiles.fluxgate.sample_rate_hz",
                format!("{} Hz must be positive", p.fluxgate.sample_rate_hz),
            );
        }
        for (key, counts) in [
            ("profiles.motor.counts_per_rev", p.motor.counts_per_rev),
            ("profiles.encoder.counts_per_rev", p.encoder.counts_per_rev),
        ] {
            if !(360..=i32::MAX as u32).contains(&counts) {
                issues.push(key, format!("{counts} must be in 360..=2^31-1"));
            }
        }
    }
}

/// Faults the simulator injects at random, for soak runs: link faults on a random device and
/// ports that vanish for a while, each arriving at random in instrument time at a mean rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RandomFaultsConfig {
    /// Mean link faults per instrument hour: no reply, a late reply, garbage, a bad checksum
    /// or a Modbus exception, on a random device for one to `max_replies` replies.
    pub link_faults_per_hour: f64,
    /// The most replies one link fault lasts.
    pub max_replies: u32,
    /// Mean port losses per instrument hour: a random port vanishes, then returns.
    pub port_losses_per_hour: f64,
    /// The longest a lost port stays away (real seconds).
    pub max_port_loss_s: f64,
}

impl Default for RandomFaultsConfig {
    fn default() -> Self {
        Self {
            link_faults_per_hour: 0.0,
            max_replies: 3,
            port_losses_per_hour: 0.0,
            max_port_loss_s: 2.0,
        }
    }
}

impl RandomFaultsConfig {
    /// Tells whether any fault is injected.
    pub fn is_active(&self) -> bool {
        self.link_faults_per_hour > 0.0 || self.port_losses_per_hour > 0.0
    }

    fn check(&self, issues: &mut Issues) {
        for (key, rate) in [
            ("link_faults_per_hour", self.link_faults_per_hour),
            ("port_losses_per_hour", self.port_losses_per_hour),
        ] {
            if !(rate.is_finite() && (0.0..=100_000.0).contains(&rate)) {
                issues.push(
                    format!("faults.{key}"),
                    format!("{rate} must be in 0..=100000"),
                );
            }
        }
        if !(1..=100).contains(&self.max_replies) {
            issues.push(
                "faults.max_replies",
                format!("{} must be in 1..=100", self.max_replies),
            );
        }
        let gone = self.max_port_loss_s;
        if !(gone.is_finite() && gone > 0.1 && gone <= 60.0) {
            issues.push(
                "faults.max_port_loss_s",
                format!("{gone} s must be in (0.1, 60] s"),
            );
        }
    }
}

/// Says why a `clock.start` value is not a start time.
fn bad_start(start: &str) -> String {
    format!("'{start}' is not YYYY-MM-DDTHH:MM:SSZ")
}

impl VariometerConfig {
    fn check(&self, issues: &mut Issues) {
        let code = &self.iaga_code;
        if code.len() != 3 || !code.bytes().all(|b| b.is_ascii_alphanumeric()) {
            issues.push(
                "variometer.iaga_code",
                format!("{code:?} must be three letters or digits"),
            );
        }
        if self.station_name.len() > 45 || !self.station_name.is_ascii() {
            issues.push(
                "variometer.station_name",
                format!(
                    "{:?} must be ASCII, at most 45 characters",
                    self.station_name
                ),
            );
        }
    }
}

impl InstrumentConfig {
    fn check(&self, issues: &mut Issues) {
        for (key, value) in [
            ("stop_scatter_arcmin", self.stop_scatter_arcmin),
            (
                "stop_scatter_per_degree_arcsec",
                self.stop_scatter_per_degree_arcsec,
            ),
            ("stop_scatter_floor_arcsec", self.stop_scatter_floor_arcsec),
            ("settle_s", self.settle_s),
        ] {
            if value < 0.0 {
                issues.push(
                    format!("instrument.{key}"),
                    format!("{value} must not be negative"),
                );
            }
        }
    }
}

impl EndpointsConfig {
    fn check(&self, issues: &mut Issues) {
        let units = [
            ("motor_azimuth_unit", self.motor_azimuth_unit),
            ("motor_elevation_unit", self.motor_elevation_unit),
            ("encoder_azimuth_unit", self.encoder_azimuth_unit),
            ("encoder_elevation_unit", self.encoder_elevation_unit),
        ];
        for (i, &(key, unit)) in units.iter().enumerate() {
            let key = format!("endpoints.{key}");
            if unit == 0 || unit > 247 {
                issues.push(key, format!("unit ID {unit} must be in 1..=247"));
            } else if let Some((other, _)) = units[..i].iter().find(|&&(_, u)| u == unit) {
                issues.push(
                    key,
                    format!("unit ID {unit} is also endpoints.{other}; unit IDs must differ"),
                );
            }
        }
    }
}

/// Parses `YYYY-MM-DDTHH:MM:SSZ` into Unix milliseconds.
pub fn parse_utc(s: &str) -> Option<i64> {
    let b = s.as_bytes();
    if b.len() != 20
        || b[4] != b'-'
        || b[7] != b'-'
        || b[10] != b'T'
        || b[13] != b':'
        || b[16] != b':'
        || b[19] != b'Z'
    {
        return None;
    }
    let n = |r: std::ops::Range<usize>| -> Option<u32> {
        let t = &s[r];
        t.bytes()
            .all(|c| c.is_ascii_digit())
            .then(|| t.parse().ok())
            .flatten()
    };
    civil::unix_ms_of_fields(
        n(0..4)?,
        n(5..7)?,
        n(8..10)?,
        n(11..13)?,
        n(14..16)?,
        n(17..19)?,
        0,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_round_trips_through_toml() {
        let c = SimConfig::default();
        c.validate().unwrap();
        let parsed = SimConfig::from_toml("seed = 7\n[clock]\nspeed = 50.0\nstart = \"2026-12-12T00:00:00Z\"\n[variometer]\norientation = \"xyz\"\n[profiles.motor]\ntarget_position = 16\n").unwrap();
        assert_eq!(parsed.seed, 7);
        assert_eq!(parsed.clock.speed, 50.0);
        assert_eq!(parsed.variometer.orientation, Orientation::Xyz);
        assert_eq!(parsed.profiles.motor.target_position, 16);
        assert_eq!(parsed.field, FieldConfig::default());
        assert_eq!(parsed.start_unix_s(0.0).unwrap(), 1_797_033_600.0);
    }

    #[test]
    fn typos_and_bad_values_are_named() {
        let e = SimConfig::from_toml("[field]\ndeclination = 3.0\n").unwrap_err();
        assert_eq!(e.paths(), ["field.declination"]);
        assert!(
            e.to_string()
                .contains("unknown field `declination`, expected one of `declination_deg`"),
            "{e}"
        );
        assert_eq!(e.issues[0].location.map(|l| l.line), Some(2));
        let e = SimConfig::from_toml("[clock]\nspeed = 0.0\n").unwrap_err();
        assert_eq!(
            e.to_string(),
            "clock.speed: 0 must be in (0, 10000] (line 2, column 9)"
        );
        let e = SimConfig::from_toml("[clock]\nstart = \"2026-13-01T00:00:00Z\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("clock.start"), "{e}");
        let e = SimConfig::from_toml("[variometer]\niaga_code = \"TOOLONG\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("iaga_code"), "{e}");
        let e = SimConfig::from_toml("[endpoints]\nmotor_azimuth_unit = 11\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("differ"), "{e}");
        assert!(SimConfig::from_toml("[variometer]\norientation = \"hdz\"\n").is_err());
    }

    #[test]
    fn every_bad_value_is_reported_at_once_under_its_section() {
        let text = "[station]\nname = \"x\"\n\n[sim.clock]\nspeed = -1.0\n\n\
                    [sim.scalar]\nquality = 120\n\n[sim.instrument]\nsettle_s = -0.5\n";
        let document = Document::parse(text).unwrap();
        let e = SimConfig::from_section(&document.section("sim").unwrap()).unwrap_err();
        let found: Vec<(&str, Option<usize>)> = e
            .issues
            .iter()
            .map(|i| (i.path.as_str(), i.location.map(|l| l.line)))
            .collect();
        assert_eq!(
            found,
            [
                ("sim.clock.speed", Some(5)),
                ("sim.scalar.quality", Some(8)),
                ("sim.instrument.settle_s", Some(11)),
            ]
        );
        assert_eq!(SimConfig::default().noiseless().validate(), Ok(()));
    }

    #[test]
    fn random_faults_are_off_by_default_and_checked() {
        assert!(!SimConfig::default().faults.is_active());
        let mut c = SimConfig::default();
        c.faults.link_faults_per_hour = -1.0;
        c.faults.port_losses_per_hour = f64::NAN;
        c.faults.max_replies = 0;
        c.faults.max_port_loss_s = 0.0;
        let e = c.validate().unwrap_err();
        assert_eq!(
            e.paths(),
            [
                "faults.link_faults_per_hour",
                "faults.port_losses_per_hour",
                "faults.max_replies",
                "faults.max_port_loss_s"
            ]
        );
    }

    #[test]
    fn the_sample_file_is_the_default() {
        let c = SimConfig::from_toml(include_str!("../config/sim.toml")).unwrap();
        assert_eq!(c, SimConfig::default());
    }

    #[test]
    fn utc_parsing() {
        assert_eq!(parse_utc("1970-01-01T00:00:01Z"), Some(1000));
        assert_eq!(parse_utc("1970-01-01 00:00:01Z"), None);
        assert_eq!(parse_utc("1970-02-30T00:00:01Z"), None);
    }
}

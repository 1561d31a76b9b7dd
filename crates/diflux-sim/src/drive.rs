//! A motor drive as its description presents it on the bus: its registers laid out as the
//! description maps them, and the writes of its command sequences understood as a drive
//! would. A drive whose `enable` sequence writes shutdown, switch on and enable operation
//! (0x0006, 0x0007, 0x000F) to one register follows the CiA 402 state machine on that
//! controlword (modes of operation, profile position with the new set-point handshake,
//! target reached, halt, quick stop with its option code, fault and fault reset); any other
//! drive is a command-register drive: the last write of `move_to` before its first wait
//! starts the move (or, without any write, the target itself), the writes of `stop` and
//! `reset` stop and reset.

use std::collections::BTreeMap;

use diflux_protocol::ExceptionCode;
use diflux_protocol::drive::{DriveDescription, Step, cia402_registers, controlword, statusword};
use diflux_protocol::modbus::Table;
use diflux_protocol::motor::{MotorCommand, MotorProfile, fault_code};
use diflux_protocol::regmap::Quantity;

use crate::axis::{AxisSim, DEFAULT_ACCEL_DEG_S2, DEFAULT_SPEED_DEG_S};
use crate::rng::Rng;

/// CiA 402 error codes (object 0x603F) the simulated drive reports.
pub mod error_code {
    /// Following error: the motor lost its position (a stall).
    pub const FOLLOWING_ERROR: u16 = 0x8611;
    /// Continuous over-current (a drive fault).
    pub const OVER_CURRENT: u16 = 0x2310;
}

/// Model and firmware registers' contents of the simulated drives.
const MODEL: u16 = 0x0A01;
const FIRMWARE: u16 = 0x0102;

/// The states of the CiA 402 power state machine the simulated drive goes through.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PowerState {
    SwitchOnDisabled,
    ReadyToSwitchOn,
    SwitchedOn,
    OperationEnabled,
    QuickStopActive,
}

impl PowerState {
    /// The statusword bits of the state (bits 0, 1, 2, 4, 5, 6 of the standard; bit 4,
    /// voltage enabled, is set while the power stage has its supply).
    fn statusword(self) -> u16 {
        const VOLTAGE_ENABLED: u16 = 1 << 4;
        match self {
            Self::SwitchOnDisabled => statusword::SWITCH_ON_DISABLED,
            Self::ReadyToSwitchOn => statusword::READY_TO_SWITCH_ON | VOLTAGE_ENABLED,
            Self::SwitchedOn => statusword::SWITCHED_ON | VOLTAGE_ENABLED,
            Self::OperationEnabled => statusword::OPERATION_ENABLED | VOLTAGE_ENABLED,
            Self::QuickStopActive => statusword::QUICK_STOP_ACTIVE | VOLTAGE_ENABLED,
        }
    }

    /// The state a controlword command leads to from this one (the fault reset aside),
    /// after the standard's transitions: disable voltage (bit 1 low) 7, 9, 10, 12; quick
    /// stop (bit 1 high, bit 2 low) 7, 10, 11; shutdown 2, 6, 8; switch on 3 and disable
    /// operation 5; enable operation 4 (with 3 from "ready to switch on"), and 16 out of
    /// "quick stop active" when the option code keeps the drive there. A command that has no
    /// transition from the state leaves it.
    fn after(self, command: u16, stays_in_quick_stop: bool) -> Self {
        use PowerState::*;
        let c = command & 0x000F;
        match (self, c) {
            (_, c) if c & 0b0010 == 0 => SwitchOnDisabled,
            (OperationEnabled, c) if c & 0b0110 == 0b0010 => QuickStopActive,
            (ReadyToSwitchOn | SwitchedOn, c) if c & 0b0110 == 0b0010 => SwitchOnDisabled,
            (SwitchOnDisabled | SwitchedOn | OperationEnabled, c) if c & 0b0111 == 0b0110 => {
                ReadyToSwitchOn
            }
            (ReadyToSwitchOn | OperationEnabled, 0b0111) => SwitchedOn,
            (ReadyToSwitchOn | SwitchedOn, 0b1111) => OperationEnabled,
            (QuickStopActive, 0b1111) if stays_in_quick_stop => OperationEnabled,
            (s, _) => s,
        }
    }
}

/// The quick stop option codes (object 0x605A) the simulated drive carries out: stop on
/// the slow-down ramp (1) or the quick-stop ramp (2, the standard's default) and go to
/// "switch on disabled", or stop on either and stay in "quick stop active" (5, 6). Both
/// ramps are the profile acceleration: the drive has no separate deceleration objects.
const QUICK_STOP_OPTIONS: [u16; 4] = [1, 2, 5, 6];

/// The modes of operation the simulated drive takes: none (0) and profile position (1).
const MODES: [u16; 2] = [0, 1];

/// The CiA 402 part of a drive: its controlword, modes of operation and state.
#[derive(Debug, Clone)]
struct Cia402 {
    controlword_register: u16,
    modes_register: Option<u16>,
    /// The quick stop option code's register: 0x605A placed as the controlword is placed
    /// (0x6040 in the base profile), unless the description uses that register otherwise.
    quick_stop_register: Option<u16>,
    state: PowerState,
    controlword: u16,
    mode: u16,
    quick_stop_option: u16,
    /// Set-point acknowledge (statusword bit 12), from a new set-point until bit 4 drops.
    acknowledged: bool,
}

impl Cia402 {
    fn stays_in_quick_stop(&self) -> bool {
        matches!(self.quick_stop_option, 5 | 6)
    }

    /// The state at time `t`: a quick stop whose option code leaves "quick stop active"
    /// does so once the axis is still (transition 12).
    fn state_at(&self, axis: &AxisSim, t: f64) -> PowerState {
        if self.state == PowerState::QuickStopActive
            && !self.stays_in_quick_stop()
            && !axis.moving(t)
        {
            PowerState::SwitchOnDisabled
        } else {
            self.state
        }
    }

    /// Whether statusword bit 10 (target reached) is set at time `t` besides the axis
    /// standing at its target: halted and still, or still after a quick stop that stays in
    /// "quick stop active".
    fn stopped_as_told(&self, axis: &AxisSim, t: f64) -> bool {
        let halted = self.controlword & (controlword::HALT & 0x0100) != 0;
        !axis.moving(t)
            && match self.state_at(axis, t) {
                PowerState::OperationEnabled => halted,
                PowerState::QuickStopActive => true,
                _ => false,
            }
    }
}

/// What a write to a command register means to a command-register drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Meaning {
    Command(MotorCommand),
    /// A value a sequence writes that only configures (a mode, an enable step).
    Setting,
}

#[derive(Debug, Clone)]
enum Behaviour {
    Cia402(Cia402),
    Commands {
        /// Every (register, value) the sequences write, with what it means.
        writes: Vec<(u16, u16, Meaning)>,
        /// The move starts when the target is written (no command write in `move_to`).
        moves_on_target: bool,
    },
}

/// One simulated drive: the register map and behaviour of its description.
#[derive(Debug, Clone)]
pub struct DriveSim {
    desc: DriveDescription,
    behaviour: Behaviour,
    /// The holding registers a master writes, by address, as last written.
    written: BTreeMap<u16, u16>,
}

fn registers_of(q: &Quantity) -> impl Iterator<Item = u16> {
    (0..q.registers()).map(move |k| q.address.wrapping_add(k))
}

impl DriveSim {
    /// A drive of `desc` at rest at `counts`; `home` is the homing command of a built-in
    /// controller (its description has no homing sequence).
    pub fn new(desc: DriveDescription, counts: i32, home: Option<(u16, u16)>) -> Self {
        let behaviour = match cia402_controlword(&desc) {
            Some(controlword_register) => Behaviour::Cia402(Cia402 {
                controlword_register,
                modes_register: modes_register(&desc, controlword_register),
                quick_stop_register: quick_stop_register(&desc, controlword_register),
                state: PowerState::SwitchOnDisabled,
                controlword: 0,
                mode: 0,
                quick_stop_option: 2,
                acknowledged: false,
            }),
            None => command_behaviour(&desc, home),
        };
        let mut written = BTreeMap::new();
        let mut init = |q: &Quantity, value: f64| {
            let regs = q
                .encode(value)
                .unwrap_or_else(|_| vec![0; q.registers().into()]);
            for (a, v) in registers_of(q).zip(regs) {
                written.insert(a, v);
            }
        };
        init(&desc.target, f64::from(counts));
        if let Some(q) = &desc.speed {
            init(q, DEFAULT_SPEED_DEG_S);
        }
        if let Some(q) = &desc.acceleration {
            init(q, DEFAULT_ACCEL_DEG_S2);
        }
        for step in desc
            .enable
            .iter()
            .chain(&desc.move_to)
            .chain(&desc.stop)
            .chain(&desc.reset)
        {
            if let Step::Write { register, .. } = step {
                written.entry(*register).or_insert(0);
            }
        }
        if let Some((register, _)) = home {
            written.entry(register).or_insert(0);
        }
        if let Behaviour::Cia402(Cia402 {
            quick_stop_register: Some(r),
            quick_stop_option,
            ..
        }) = &behaviour
        {
            written.insert(*r, *quick_stop_option);
        }
        Self {
            desc,
            behaviour,
            written,
        }
    }

    /// A drive of the built-in controller's profile, with its homing command.
    pub fn of_profile(p: &MotorProfile, counts: i32) -> Self {
        Self::new(p.description(), counts, Some((p.command, p.cmd_home)))
    }

    /// The description the drive presents.
    pub fn description(&self) -> &DriveDescription {
        &self.desc
    }

    /// Whether this drive follows the CiA 402 state machine.
    pub fn is_cia402(&self) -> bool {
        matches!(self.behaviour, Behaviour::Cia402(_))
    }

    /// The status word at time `t` (after the axis advanced to `t`).
    pub fn status_word(&self, axis: &AxisSim, t: f64) -> u16 {
        let flags = &self.desc.flags;
        let s = axis.status(t);
        match &self.behaviour {
            Behaviour::Cia402(c) => {
                let mut w = if s.fault {
                    statusword::FAULT
                } else {
                    c.state_at(axis, t).statusword()
                };
                if c.acknowledged && !s.fault {
                    w |= statusword::SET_POINT_ACKNOWLEDGE;
                }
                let reached = s.in_position || (!s.fault && c.stopped_as_told(axis, t));
                w = flags.in_position.put(w, reached);
                w = flags.fault.put(w, s.fault);
                if let Some(b) = flags.stall {
                    w = b.put(w, s.stall);
                }
                w
            }
            Behaviour::Commands { .. } => {
                let mut w = flags.in_position.put(0, s.in_position);
                w = flags.fault.put(w, s.fault);
                for (bit, on) in [
                    (flags.moving, s.moving),
                    (flags.stall, s.stall),
                    (flags.homed, s.homed),
                ] {
                    if let Some(b) = bit {
                        w = b.put(w, on);
                    }
                }
                w
            }
        }
    }

    /// The fault code register's value.
    fn fault_code(&self, axis: &AxisSim) -> u16 {
        match (&self.behaviour, axis.fault_code) {
            (Behaviour::Cia402(_), fault_code::STALL) => error_code::FOLLOWING_ERROR,
            (Behaviour::Cia402(_), fault_code::NONE) => 0,
            (Behaviour::Cia402(_), _) => error_code::OVER_CURRENT,
            (Behaviour::Commands { .. }, code) => code,
        }
    }

    /// Every readable register at time `t`: (table, address, value).
    pub fn registers(&self, axis: &AxisSim, t: f64) -> Vec<(Table, u16, u16)> {
        let d = &self.desc;
        let mut regs: Vec<(Table, u16, u16)> = self
            .written
            .iter()
            .map(|(a, v)| (Table::Holding, *a, *v))
            .collect();
        let counts = axis.at(t).0.round();
        let position = d
            .actual_position
            .encode(counts)
            .unwrap_or_else(|_| vec![0; d.actual_position.registers().into()]);
        let ap = d.actual_position;
        regs.extend(
            registers_of(&ap)
                .zip(position)
                .map(|(a, v)| (ap.table, a, v)),
        );
        regs.push((d.status.table, d.status.address, self.status_word(axis, t)));
        if let Some(r) = d.fault_code {
            regs.push((r.table, r.address, self.fault_code(axis)));
        }
        if let Some(r) = d.model {
            regs.push((r.table, r.address, MODEL));
        }
        if let Some(r) = d.firmware {
            regs.push((r.table, r.address, FIRMWARE));
        }
        regs
    }

    /// Carries out a write of holding registers at time `t`: every register is checked
    /// before any changes, as a slave answers a write with all or nothing.
    pub fn write(
        &mut self,
        axis: &mut AxisSim,
        pairs: &[(u16, u16)],
        t: f64,
        rng: &mut Rng,
    ) -> Result<(), ExceptionCode> {
        axis.advance(t);
        let w = self.accept(axis, pairs)?;
        if let Some(v) = w.speed_deg_s {
            axis.speed_deg_s = v;
        }
        if let Some(v) = w.accel_deg_s2 {
            axis.accel_deg_s2 = v;
        }
        self.written = w.registers;
        match &mut self.behaviour {
            Behaviour::Commands {
                moves_on_target, ..
            } => {
                if *moves_on_target && w.target_written {
                    axis.target = w.set_point;
                    axis.command(t, MotorCommand::MoveAbsolute, rng)?;
                }
                for m in w.meanings {
                    if let Meaning::Command(cmd) = m {
                        if cmd == MotorCommand::MoveAbsolute {
                            axis.target = w.set_point;
                        }
                        axis.command(t, cmd, rng)?;
                    }
                }
            }
            Behaviour::Cia402(c) => {
                for (a, v) in w.commands {
                    if Some(a) == c.modes_register {
                        c.mode = v;
                    } else if Some(a) == c.quick_stop_register {
                        c.quick_stop_option = v;
                    } else if a == c.controlword_register {
                        c.controlword_written(v, w.set_point, axis, t, rng);
                    }
                }
            }
        }
        Ok(())
    }

    /// Checks a write: registers a master may write, speeds the drive can run, a target
    /// within the circle, and for a command-register drive known commands and no move while
    /// in fault. Returns what the write changes.
    fn accept(&self, axis: &AxisSim, pairs: &[(u16, u16)]) -> Result<AcceptedWrite, ExceptionCode> {
        let d = &self.desc;
        let covers = |q: &Quantity, a: u16| registers_of(q).any(|r| r == a);
        let quantity = |a: u16| {
            covers(&d.target, a)
                || d.speed.as_ref().is_some_and(|q| covers(q, a))
                || d.acceleration.as_ref().is_some_and(|q| covers(q, a))
        };
        let mut commands = Vec::new();
        for &(a, v) in pairs {
            if quantity(a) {
                continue;
            }
            if !self.written.contains_key(&a) {
                // Not a register a master writes: unmapped, or read-only.
                return Err(ExceptionCode::IllegalDataAddress);
            }
            commands.push((a, v));
        }
        let mut registers = self.written.clone();
        registers.extend(pairs.iter().copied());
        let value = |q: &Quantity| -> Result<f64, ExceptionCode> {
            let regs: Vec<u16> = registers_of(q).map(|a| registers[&a]).collect();
            q.decode(&regs).map_err(|_| ExceptionCode::IllegalDataValue)
        };
        let touches = |q: &Quantity| pairs.iter().any(|(a, _)| covers(q, *a));
        let mut motion = [None, None];
        for (slot, q) in [&d.speed, &d.acceleration].into_iter().enumerate() {
            if let Some(q) = q.as_ref().filter(|q| touches(q)) {
                let v = value(q)?;
                if !(v.is_finite() && v > 0.0) {
                    return Err(ExceptionCode::IllegalDataValue);
                }
                motion[slot] = Some(v);
            }
        }
        let target_written = registers_of(&d.target).all(|r| pairs.iter().any(|(a, _)| *a == r));
        let target = value(&d.target)?;
        let in_travel =
            target.fract() == 0.0 && (0.0..f64::from(d.counts_per_rev)).contains(&target);
        if target_written && !in_travel {
            return Err(ExceptionCode::IllegalDataValue);
        }
        let meanings = match &self.behaviour {
            Behaviour::Commands {
                writes,
                moves_on_target,
            } => {
                let meanings = commands
                    .iter()
                    .map(|&(a, v)| {
                        writes
                            .iter()
                            .find(|(r, w, _)| *r == a && *w == v)
                            .map(|x| x.2)
                            .ok_or(ExceptionCode::IllegalDataValue)
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                let moves = meanings.iter().any(|m| {
                    matches!(
                        m,
                        Meaning::Command(MotorCommand::MoveAbsolute | MotorCommand::Home)
                    )
                }) || (*moves_on_target && target_written);
                if moves && axis.fault_code != fault_code::NONE {
                    return Err(ExceptionCode::ServerDeviceFailure);
                }
                meanings
            }
            Behaviour::Cia402(c) => {
                // A mode the drive does not have, or a quick stop it does not carry out, is
                // refused as an object's value out of range is: the state and the
                // statusword stay as they were.
                for &(a, v) in &commands {
                    let refused = (Some(a) == c.modes_register && !MODES.contains(&v))
                        || (Some(a) == c.quick_stop_register && !QUICK_STOP_OPTIONS.contains(&v));
                    if refused {
                        return Err(ExceptionCode::IllegalDataValue);
                    }
                }
                Vec::new()
            }
        };
        Ok(AcceptedWrite {
            registers,
            commands,
            meanings,
            speed_deg_s: motion[0],
            accel_deg_s2: motion[1],
            target_written,
            set_point: target as i32,
        })
    }
}

/// What an accepted write changes.
struct AcceptedWrite {
    /// The written registers afterwards.
    registers: BTreeMap<u16, u16>,
    /// The writes to command registers (not the target, speed or acceleration), in order.
    commands: Vec<(u16, u16)>,
    /// For a command-register drive, what each of `commands` means.
    meanings: Vec<Meaning>,
    speed_deg_s: Option<f64>,
    accel_deg_s2: Option<f64>,
    /// Every register of the target was written.
    target_written: bool,
    /// The target registers' value afterwards (counts).
    set_point: i32,
}

impl Cia402 {
    /// The drive's response to a new controlword: state transitions, fault reset on the
    /// rising edge of bit 7, the quick stop's deceleration, and in operation enabled halt
    /// (bit 8) and the new set-point (rising edge of bit 4, profile position mode only).
    fn controlword_written(
        &mut self,
        v: u16,
        set_point: i32,
        axis: &mut AxisSim,
        t: f64,
        rng: &mut Rng,
    ) {
        let previous = std::mem::replace(&mut self.controlword, v);
        let rising = |bit: u16| v & bit != 0 && previous & bit == 0;
        if v & (1 << 4) == 0 {
            self.acknowledged = false;
        }
        if axis.fault_code != fault_code::NONE {
            if rising(controlword::FAULT_RESET) {
                let _ = axis.command(t, MotorCommand::Reset, rng);
                self.state = PowerState::SwitchOnDisabled;
            }
            return;
        }
        let before = self.state_at(axis, t);
        self.state = before.after(v, self.stays_in_quick_stop());
        let halt = v & (controlword::HALT & 0x0100) != 0;
        match (before, self.state) {
            // Transition 11: the axis decelerates to a stop, the drive still powered.
            (PowerState::OperationEnabled, PowerState::QuickStopActive) => {
                axis.brake(t, axis.accel_deg_s2);
            }
            // Halt: the axis decelerates on the profile's ramp and stands, still enabled.
            (PowerState::OperationEnabled, PowerState::OperationEnabled) if halt => {
                axis.brake(t, axis.accel_deg_s2);
            }
            (PowerState::OperationEnabled | PowerState::QuickStopActive, s)
                if s != PowerState::OperationEnabled && s != PowerState::QuickStopActive =>
            {
                // The power stage is off: the simulated axis stops where it is.
                let _ = axis.command(t, MotorCommand::Stop, rng);
            }
            _ => {}
        }
        let enabled = self.state == PowerState::OperationEnabled;
        if enabled && self.mode == 1 && !halt && rising(1 << 4) {
            // Bit 6: the set-point is relative to the present one.
            let target = if v & (1 << 6) != 0 {
                (i64::from(axis.target) + i64::from(set_point))
                    .rem_euclid(i64::from(axis.params.counts_per_rev)) as i32
            } else {
                set_point
            };
            axis.target = target;
            if axis.command(t, MotorCommand::MoveAbsolute, rng).is_ok() {
                self.acknowledged = true;
            }
        }
    }
}

/// The controlword of a CiA 402 drive: the register its `enable` sequence writes shutdown,
/// switch on and enable operation to, one after the other (other writes, such as a quick stop
/// option code, may come before or between).
fn cia402_controlword(d: &DriveDescription) -> Option<u16> {
    let writes: Vec<(u16, u16)> = d
        .enable
        .iter()
        .filter_map(|s| match s {
            Step::Write { register, value } => Some((*register, *value)),
            _ => None,
        })
        .collect();
    let sequence = [
        controlword::SHUTDOWN,
        controlword::SWITCH_ON,
        controlword::ENABLE_OPERATION,
    ];
    writes.iter().map(|(r, _)| *r).find(|&register| {
        let values: Vec<u16> = writes
            .iter()
            .filter(|(r, _)| *r == register)
            .map(|(_, v)| *v)
            .collect();
        values.windows(3).any(|w| w == sequence)
    })
}

/// The modes-of-operation register of a CiA 402 drive: the register other than the
/// controlword that `move_to` writes.
fn modes_register(d: &DriveDescription, controlword: u16) -> Option<u16> {
    d.move_to.iter().find_map(|s| match s {
        Step::Write { register, .. } if *register != controlword => Some(*register),
        _ => None,
    })
}

/// The quick stop option code's register of a CiA 402 drive: object 0x605A at the offset
/// from the controlword that the standard's indices have (0x605A with the base profile),
/// unless the description maps a quantity or a status there. A sequence may write it (an
/// `enable` that sets the option code the station expects).
fn quick_stop_register(d: &DriveDescription, controlword: u16) -> Option<u16> {
    use cia402_registers as r;
    let at = controlword.checked_add(r::QUICK_STOP_OPTION_CODE - r::CONTROLWORD)?;
    let mut quantities = [
        Some(d.target),
        Some(d.actual_position),
        d.speed,
        d.acceleration,
    ]
    .into_iter()
    .flatten();
    let taken = quantities.any(|q| q.table == Table::Holding && registers_of(&q).any(|a| a == at))
        || [Some(d.status), d.fault_code, d.model, d.firmware]
            .into_iter()
            .flatten()
            .any(|r| r.table == Table::Holding && r.address == at);
    (!taken).then_some(at)
}

/// The command-register reading of a description's sequences.
fn command_behaviour(d: &DriveDescription, home: Option<(u16, u16)>) -> Behaviour {
    let writes_of = |steps: &[Step]| -> Vec<(u16, u16)> {
        steps
            .iter()
            .filter_map(|s| match s {
                Step::Write { register, value } => Some((*register, *value)),
                _ => None,
            })
            .collect()
    };
    let before_wait: Vec<Step> = d
        .move_to
        .iter()
        .take_while(|s| !matches!(s, Step::Wait { .. }))
        .cloned()
        .collect();
    let trigger = writes_of(&before_wait).last().copied();
    let mut writes = Vec::new();
    let mut push = |(r, v): (u16, u16), m: Meaning| {
        if !writes.iter().any(|(a, b, _)| *a == r && *b == v) {
            writes.push((r, v, m));
        }
    };
    if let Some(t) = trigger {
        push(t, Meaning::Command(MotorCommand::MoveAbsolute));
    }
    for w in writes_of(&d.stop) {
        push(w, Meaning::Command(MotorCommand::Stop));
    }
    for w in writes_of(&d.reset) {
        push(w, Meaning::Command(MotorCommand::Reset));
    }
    if let Some(h) = home {
        push(h, Meaning::Command(MotorCommand::Home));
    }
    for w in writes_of(&d.enable)
        .into_iter()
        .chain(writes_of(&d.move_to))
    {
        push(w, Meaning::Setting);
    }
    Behaviour::Commands {
        writes,
        moves_on_target: trigger.is_none(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::axis::AxisParams;
    use diflux_protocol::drive::cia402_registers as r;
    use diflux_protocol::drive::statusword;
    use diflux_protocol::modbus::RegRef;
    use diflux_protocol::regmap::ValueType;

    fn axis() -> AxisSim {
        let params = AxisParams {
            counts_per_rev: 4_608_000,
            settle_s: 0.5,
            scatter_rad: 0.0,
            scatter_per_rad: 0.0,
            scatter_floor_rad: 0.0,
        };
        AxisSim::new(params, 0.0, 0.0)
    }

    fn status(d: &DriveSim, a: &AxisSim, t: f64) -> u16 {
        d.registers(a, t)
            .into_iter()
            .find(|(tb, ad, _)| *tb == Table::Holding && *ad == r::STATUSWORD)
            .expect("statusword mapped")
            .2
    }

    fn write(
        d: &mut DriveSim,
        a: &mut AxisSim,
        reg: u16,
        values: &[u16],
        t: f64,
    ) -> Result<(), ExceptionCode> {
        let pairs: Vec<(u16, u16)> = (0u16..).zip(values).map(|(k, v)| (reg + k, *v)).collect();
        d.write(a, &pairs, t, &mut Rng::new(1))
    }

    #[test]
    fn cia402_state_machine_and_profile_position() {
        let mut a = axis();
        let mut d = DriveSim::new(DriveDescription::cia402(), 0, None);
        assert!(d.is_cia402());
        assert_eq!(status(&d, &a, 0.0) & 0x006F, 0x0040, "switch on disabled");
        let cw = r::CONTROLWORD;
        for (value, state) in [(0x0006, 0x0021), (0x0007, 0x0023), (0x000F, 0x0027)] {
            write(&mut d, &mut a, cw, &[value], 0.0).unwrap();
            assert_eq!(status(&d, &a, 0.0) & 0x006F, state, "after {value:#06x}");
        }
        // 90°: 1 152 000 counts, high word first.
        write(&mut d, &mut a, r::TARGET_POSITION, &[0x0011, 0x9400], 0.0).unwrap();
        // Not in profile position mode: the new set-point is not taken.
        write(&mut d, &mut a, cw, &[0x001F], 0.0).unwrap();
        assert_eq!(status(&d, &a, 0.0) & (1 << 12), 0);
        write(&mut d, &mut a, cw, &[0x000F], 0.0).unwrap();
        write(&mut d, &mut a, r::MODES_OF_OPERATION, &[1], 0.0).unwrap();
        write(&mut d, &mut a, cw, &[0x001F], 0.0).unwrap();
        let w = status(&d, &a, 0.1);
        assert!(w & (1 << 12) != 0, "set-point acknowledged: {w:#06x}");
        assert_eq!(w & (1 << 10), 0, "moving: target not reached");
        write(&mut d, &mut a, cw, &[0x000F], 0.1).unwrap();
        assert_eq!(
            status(&d, &a, 0.1) & (1 << 12),
            0,
            "acknowledge drops with bit 4"
        );
        a.advance(30.0);
        let w = status(&d, &a, 30.0);
        assert!(w & (1 << 10) != 0, "target reached: {w:#06x}");
        assert_eq!(a.at(30.0).0, 1_152_000.0);
        // A drive fault: statusword 0x0008, the error code, no set-point taken until reset.
        a.drive_fault(31.0);
        assert_eq!(status(&d, &a, 31.0), 0x0008);
        let code = d
            .registers(&a, 31.0)
            .into_iter()
            .find(|(_, ad, _)| *ad == r::ERROR_CODE)
            .unwrap()
            .2;
        assert_eq!(code, error_code::OVER_CURRENT);
        write(&mut d, &mut a, cw, &[0x0000], 31.0).unwrap();
        write(&mut d, &mut a, cw, &[0x0080], 31.0).unwrap();
        assert_eq!(
            status(&d, &a, 31.0) & 0x006F,
            0x0040,
            "reset to switch on disabled"
        );
        // Read-only registers refuse writes; a target beyond the circle is refused.
        assert_eq!(
            write(&mut d, &mut a, r::STATUSWORD, &[1], 32.0),
            Err(ExceptionCode::IllegalDataAddress)
        );
        assert_eq!(
            write(&mut d, &mut a, r::TARGET_POSITION, &[0x0100, 0], 32.0),
            Err(ExceptionCode::IllegalDataValue)
        );
    }

    /// A CiA 402 drive enabled in profile position mode, and its axis, moving from 0 at
    /// t = 0 to 180° (2 304 000 counts) at 10 °/s, 5 °/s²: at 5 s it cruises 40° on.
    fn cia402_moving(option: Option<u16>) -> (DriveSim, AxisSim) {
        let mut a = axis();
        let mut d = DriveSim::new(DriveDescription::cia402(), 0, None);
        let cw = r::CONTROLWORD;
        if let Some(o) = option {
            write(&mut d, &mut a, r::QUICK_STOP_OPTION_CODE, &[o], 0.0).unwrap();
        }
        for v in [0x0006, 0x0007, 0x000F] {
            write(&mut d, &mut a, cw, &[v], 0.0).unwrap();
        }
        write(&mut d, &mut a, r::MODES_OF_OPERATION, &[1], 0.0).unwrap();
        write(&mut d, &mut a, r::TARGET_POSITION, &[0x0023, 0x2800], 0.0).unwrap();
        write(&mut d, &mut a, cw, &[0x001F], 0.0).unwrap();
        write(&mut d, &mut a, cw, &[0x000F], 0.0).unwrap();
        assert_eq!(status(&d, &a, 1.0), 0x0037, "operation enabled, moving");
        (d, a)
    }

    fn degrees(a: &AxisSim, t: f64) -> f64 {
        a.at(t).0 / 4_608_000.0 * 360.0
    }

    fn register(d: &DriveSim, a: &AxisSim, address: u16) -> u16 {
        d.registers(a, 0.0)
            .into_iter()
            .find(|(tb, ad, _)| *tb == Table::Holding && *ad == address)
            .unwrap_or_else(|| panic!("{address:#06x} mapped"))
            .2
    }

    #[test]
    fn a_quick_stop_decelerates_then_the_drive_is_switch_on_disabled() {
        use statusword as sw;
        let (mut d, mut a) = cia402_moving(None);
        // The standard's default option code, 2: the quick-stop ramp, then switch on
        // disabled.
        assert_eq!(register(&d, &a, r::QUICK_STOP_OPTION_CODE), 2);
        write(
            &mut d,
            &mut a,
            r::CONTROLWORD,
            &[controlword::QUICK_STOP],
            5.0,
        )
        .unwrap();
        let w = status(&d, &a, 5.5);
        assert_eq!(w & sw::MASK, sw::QUICK_STOP_ACTIVE, "{w:#06x}");
        assert_eq!(
            w, 0x0017,
            "quick stop active, voltage enabled, decelerating"
        );
        // Decelerating at the profile acceleration, 5 °/s²: 10° in 2 s, from 40° to 50°.
        assert!(
            (degrees(&a, 6.0) - 47.5).abs() < 1e-6,
            "{}",
            degrees(&a, 6.0)
        );
        assert!(a.moving(6.9));
        a.advance(7.5);
        let w = status(&d, &a, 7.5);
        assert_eq!(w & sw::DISABLED_MASK, sw::SWITCH_ON_DISABLED, "{w:#06x}");
        assert_eq!(w, 0x0040, "stopped short of the target: bit 10 clear");
        assert!((degrees(&a, 7.5) - 50.0).abs() < 1e-6);
        // No set-point is taken in switch on disabled; the drive is enabled again as from
        // power-on and then moves.
        write(&mut d, &mut a, r::CONTROLWORD, &[0x001F], 8.0).unwrap();
        assert_eq!(status(&d, &a, 8.1), 0x0040);
        assert!(!a.moving(8.1));
        for (v, state) in [
            (0x0006, sw::READY_TO_SWITCH_ON),
            (0x0007, sw::SWITCHED_ON),
            (0x000F, sw::OPERATION_ENABLED),
        ] {
            write(&mut d, &mut a, r::CONTROLWORD, &[v], 8.1).unwrap();
            assert_eq!(status(&d, &a, 8.1) & sw::MASK, state, "after {v:#06x}");
        }
        write(&mut d, &mut a, r::CONTROLWORD, &[0x001F], 8.2).unwrap();
        assert!(status(&d, &a, 8.3) & sw::SET_POINT_ACKNOWLEDGE != 0);
        a.advance(60.0);
        assert_eq!(status(&d, &a, 60.0), 0x1437, "target reached, acknowledged");
        assert_eq!(a.at(60.0).0, 2_304_000.0);
    }

    #[test]
    fn a_quick_stop_that_stays_reaches_standstill_and_enable_operation_resumes() {
        use statusword as sw;
        let (mut d, mut a) = cia402_moving(Some(6));
        assert_eq!(register(&d, &a, r::QUICK_STOP_OPTION_CODE), 6);
        write(
            &mut d,
            &mut a,
            r::CONTROLWORD,
            &[controlword::QUICK_STOP],
            5.0,
        )
        .unwrap();
        assert_eq!(status(&d, &a, 6.0), 0x0017, "decelerating");
        a.advance(8.0);
        // Still in quick stop active, and bit 10 set now the axis stands.
        assert_eq!(status(&d, &a, 8.0), 0x0417);
        assert_eq!(status(&d, &a, 8.0) & sw::MASK, sw::QUICK_STOP_ACTIVE);
        // Shutdown and switch on have no transition out of quick stop active.
        write(&mut d, &mut a, r::CONTROLWORD, &[0x0006], 8.0).unwrap();
        write(&mut d, &mut a, r::CONTROLWORD, &[0x0007], 8.0).unwrap();
        assert_eq!(status(&d, &a, 8.0) & sw::MASK, sw::QUICK_STOP_ACTIVE);
        // Transition 16: enable operation with a new set-point resumes the move at once.
        write(&mut d, &mut a, r::CONTROLWORD, &[0x001F], 8.0).unwrap();
        let w = status(&d, &a, 8.5);
        assert_eq!(w & sw::MASK, sw::OPERATION_ENABLED, "{w:#06x}");
        assert!(
            w & sw::SET_POINT_ACKNOWLEDGE != 0 && a.moving(8.5),
            "{w:#06x}"
        );
        // Disable voltage out of quick stop active: switch on disabled at once.
        write(&mut d, &mut a, r::CONTROLWORD, &[0x000F], 9.0).unwrap();
        write(
            &mut d,
            &mut a,
            r::CONTROLWORD,
            &[controlword::QUICK_STOP],
            10.0,
        )
        .unwrap();
        assert_eq!(status(&d, &a, 10.1) & sw::MASK, sw::QUICK_STOP_ACTIVE);
        write(&mut d, &mut a, r::CONTROLWORD, &[0x0000], 10.2).unwrap();
        assert_eq!(status(&d, &a, 10.2), 0x0040);
        assert!(!a.moving(10.2), "the power stage is off");
    }

    #[test]
    fn a_quick_stop_before_operation_enabled_disables_and_halt_reports_standstill() {
        use statusword as sw;
        let mut a = axis();
        let mut d = DriveSim::new(DriveDescription::cia402(), 0, None);
        let cw = r::CONTROLWORD;
        for ready in [&[0x0006][..], &[0x0006, 0x0007]] {
            for v in ready {
                write(&mut d, &mut a, cw, &[*v], 0.0).unwrap();
            }
            write(&mut d, &mut a, cw, &[controlword::QUICK_STOP], 0.0).unwrap();
            assert_eq!(
                status(&d, &a, 0.0) & sw::DISABLED_MASK,
                sw::SWITCH_ON_DISABLED
            );
        }
        // Halt during a move: still in operation enabled, decelerating on the profile's
        // ramp (10° in 2 s), bit 10 once the axis stands.
        let (mut d, mut a) = cia402_moving(None);
        write(&mut d, &mut a, cw, &[controlword::HALT], 5.0).unwrap();
        let w = status(&d, &a, 6.0);
        assert_eq!(w, 0x0037, "operation enabled, decelerating: {w:#06x}");
        a.advance(7.5);
        let w = status(&d, &a, 7.5);
        assert_eq!(w, 0x0437, "halted and still: {w:#06x}");
        assert!(
            (degrees(&a, 7.5) - 50.0).abs() < 1e-6,
            "short of the target"
        );
        // The next set-point clears halt and moves on.
        write(&mut d, &mut a, cw, &[0x001F], 8.0).unwrap();
        assert_eq!(status(&d, &a, 8.5) & sw::TARGET_REACHED, 0);
        assert!(a.moving(8.5));
    }

    #[test]
    fn modes_and_quick_stop_options_the_drive_lacks_are_refused() {
        use statusword as sw;
        let mut a = axis();
        let mut d = DriveSim::new(DriveDescription::cia402(), 0, None);
        for v in [0x0006, 0x0007, 0x000F] {
            write(&mut d, &mut a, r::CONTROLWORD, &[v], 0.0).unwrap();
        }
        write(&mut d, &mut a, r::MODES_OF_OPERATION, &[1], 0.0).unwrap();
        // Profile velocity (3), homing (6), cyclic synchronous position (8), -1.
        for mode in [3u16, 6, 8, 0xFFFF] {
            assert_eq!(
                write(&mut d, &mut a, r::MODES_OF_OPERATION, &[mode], 0.0),
                Err(ExceptionCode::IllegalDataValue),
                "mode {mode}"
            );
        }
        assert_eq!(register(&d, &a, r::MODES_OF_OPERATION), 1, "the mode stays");
        assert_eq!(status(&d, &a, 0.0) & sw::MASK, sw::OPERATION_ENABLED);
        // The drive's quick stop option codes are 1, 2, 5 and 6.
        for code in [0u16, 3, 4, 7, 8, 0xFFFF] {
            assert_eq!(
                write(&mut d, &mut a, r::QUICK_STOP_OPTION_CODE, &[code], 0.0),
                Err(ExceptionCode::IllegalDataValue),
                "option code {code}"
            );
        }
        assert_eq!(register(&d, &a, r::QUICK_STOP_OPTION_CODE), 2);
        write(&mut d, &mut a, r::QUICK_STOP_OPTION_CODE, &[5], 0.0).unwrap();
        assert_eq!(register(&d, &a, r::QUICK_STOP_OPTION_CODE), 5);
        // No mode: a new set-point is not taken.
        write(&mut d, &mut a, r::MODES_OF_OPERATION, &[0], 0.0).unwrap();
        write(&mut d, &mut a, r::TARGET_POSITION, &[0x0011, 0x9400], 0.0).unwrap();
        write(&mut d, &mut a, r::CONTROLWORD, &[0x001F], 0.0).unwrap();
        assert_eq!(status(&d, &a, 0.1) & sw::SET_POINT_ACKNOWLEDGE, 0);
        assert!(!a.moving(0.1));
    }

    #[test]
    fn an_enable_that_writes_the_option_code_first_is_still_cia402() {
        let mut desc = DriveDescription::cia402();
        desc.enable.insert(
            0,
            Step::Write {
                register: r::QUICK_STOP_OPTION_CODE,
                value: 6,
            },
        );
        let mut a = axis();
        let mut d = DriveSim::new(desc.clone(), 0, None);
        assert!(d.is_cia402());
        for step in &desc.enable {
            if let Step::Write { register, value } = step {
                write(&mut d, &mut a, *register, &[*value], 0.0).unwrap();
            }
        }
        assert_eq!(register(&d, &a, r::QUICK_STOP_OPTION_CODE), 6);
        assert_eq!(
            status(&d, &a, 0.0),
            0x0437,
            "operation enabled, at its target"
        );
    }

    #[test]
    fn a_drive_that_moves_when_the_target_is_written() {
        let base = MotorProfile::default().description();
        let desc = DriveDescription {
            move_to: vec![Step::Speed, Step::Target],
            ..base
        };
        let mut a = axis();
        let mut d = DriveSim::new(desc.clone(), 0, None);
        assert!(!d.is_cia402());
        let target = DriveDescription::write_request(&desc.target, 1_152_000.0).unwrap();
        let diflux_protocol::modbus::Request::WriteMultiple { address, values } = target else {
            panic!()
        };
        write(&mut d, &mut a, address, &values, 0.0).unwrap();
        assert!(a.moving(0.1));
        // The stop command stops it; an unknown command value is refused.
        write(&mut d, &mut a, 4, &[2], 1.0).unwrap();
        assert!(!a.moving(1.1));
        assert_eq!(
            write(&mut d, &mut a, 4, &[9], 1.1),
            Err(ExceptionCode::IllegalDataValue)
        );
        // A speed the register cannot mean is refused.
        let speed = desc.speed.unwrap();
        assert_eq!(speed.at(), RegRef::holding(2));
        assert_eq!(speed.value_type, ValueType::U16);
        assert_eq!(
            write(&mut d, &mut a, 2, &[0], 1.1),
            Err(ExceptionCode::IllegalDataValue)
        );
    }
}

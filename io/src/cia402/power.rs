//! The CiA 402 power state machine, both sides: statusword → state with the masks of
//! docs/protocols.md, Power state machine (the two transient states included), the controlword
//! commands, the master-side [`PowerController`] that picks the next controlword for a goal
//! (enable: 0x06 → 0x07 → 0x0F; quick stop 0x02; fault reset by a rising edge of bit 7), and
//! the device-side [`DevicePower`] the simulated drive runs.

/// Controlword commands (docs/protocols.md, Power state machine).
pub mod controlword {
    /// Shutdown: → ready to switch on.
    pub const SHUTDOWN: u16 = 0x06;
    /// Switch on: → switched on (also "disable operation" from operation enabled).
    pub const SWITCH_ON: u16 = 0x07;
    /// Enable operation: → operation enabled.
    pub const ENABLE_OPERATION: u16 = 0x0F;
    /// Disable voltage: → switch on disabled.
    pub const DISABLE_VOLTAGE: u16 = 0x00;
    /// Quick stop: operation enabled → quick stop active.
    pub const QUICK_STOP: u16 = 0x02;
    /// Fault reset bit: its rising edge leaves fault.
    pub const FAULT_RESET: u16 = 0x80;
}

/// Power states.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PowerState {
    NotReadyToSwitchOn,
    SwitchOnDisabled,
    ReadyToSwitchOn,
    SwitchedOn,
    OperationEnabled,
    QuickStopActive,
    FaultReactionActive,
    Fault,
}

impl PowerState {
    /// Decode a statusword (mask → value): not ready 0x4F→0x00, switch-on disabled 0x4F→0x40,
    /// ready 0x6F→0x21, switched on 0x6F→0x23, operation enabled 0x6F→0x27, quick stop active
    /// 0x6F→0x07, fault reaction active 0x4F→0x0F, fault 0x4F→0x08. `None` when no pattern
    /// matches (a drive bug or a corrupted frame).
    pub fn from_statusword(sw: u16) -> Option<Self> {
        Some(match (sw & 0x4F, sw & 0x6F) {
            (0x08, _) => Self::Fault,
            (0x0F, _) => Self::FaultReactionActive,
            (0x00, _) => Self::NotReadyToSwitchOn,
            (0x40, _) => Self::SwitchOnDisabled,
            (_, 0x21) => Self::ReadyToSwitchOn,
            (_, 0x23) => Self::SwitchedOn,
            (_, 0x27) => Self::OperationEnabled,
            (_, 0x07) => Self::QuickStopActive,
            _ => return None,
        })
    }

    /// The state's defining statusword bits (bits 0..=3, 5, 6).
    pub fn statusword_bits(self) -> u16 {
        match self {
            Self::NotReadyToSwitchOn => 0x00,
            Self::SwitchOnDisabled => 0x40,
            Self::ReadyToSwitchOn => 0x21,
            Self::SwitchedOn => 0x23,
            Self::OperationEnabled => 0x27,
            Self::QuickStopActive => 0x07,
            Self::FaultReactionActive => 0x0F,
            Self::Fault => 0x08,
        }
    }

    /// Fault or fault reaction active.
    pub fn is_fault(self) -> bool {
        matches!(self, Self::Fault | Self::FaultReactionActive)
    }
}

/// What the master wants a drive to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PowerGoal {
    /// Reach and hold operation enabled.
    Enable,
    /// Quick stop (and hold it); a drive not enabled is kept from enabling.
    QuickStop,
    /// Power stage off, ready to switch on.
    Shutdown,
    /// Disable voltage: switch on disabled, from any state but fault (the end of a run).
    Disable,
}

/// Periods the fault-reset bit is held high before trying a new edge.
pub const FAULT_RESET_HOLD: u8 = 4;
/// Fault-reset edges tried before giving up.
pub const FAULT_RESET_ATTEMPTS: u8 = 3;

/// Master side: the next controlword from the last decoded state and the goal. Fault reset
/// happens only when requested ([`PowerController::request_fault_reset`]), as one rising edge
/// of bit 7 held for [`FAULT_RESET_HOLD`] periods, retried up to [`FAULT_RESET_ATTEMPTS`] times.
#[derive(Debug, Clone, Default)]
pub struct PowerController {
    prev_cw: u16,
    reset_requested: bool,
    reset_hold: u8,
    reset_attempts: u8,
}

impl PowerController {
    /// A controller whose previous controlword was 0.
    pub fn new() -> Self {
        Self::default()
    }

    /// Ask for a fault reset the next time the drive is seen in fault.
    pub fn request_fault_reset(&mut self) {
        self.reset_requested = true;
        self.reset_attempts = 0;
        self.reset_hold = 0;
    }

    /// A fault reset is asked for and not yet done or given up.
    pub fn fault_reset_pending(&self) -> bool {
        self.reset_requested
    }

    /// The last controlword returned.
    pub fn last_controlword(&self) -> u16 {
        self.prev_cw
    }

    /// The controlword to send now. `state` is `None` until a statusword has been seen.
    pub fn next(&mut self, state: Option<PowerState>, goal: PowerGoal) -> u16 {
        use controlword::*;
        let cw = match state {
            Some(PowerState::Fault) => self.fault_step(),
            Some(PowerState::FaultReactionActive) | Some(PowerState::NotReadyToSwitchOn) => DISABLE_VOLTAGE,
            other => {
                if other.is_some() {
                    // Out of fault: a pending reset is done.
                    self.reset_requested = false;
                }
                match (goal, other) {
                    (PowerGoal::Enable, Some(PowerState::SwitchOnDisabled)) | (PowerGoal::Enable, None) => SHUTDOWN,
                    (PowerGoal::Enable, Some(PowerState::ReadyToSwitchOn)) => SWITCH_ON,
                    (PowerGoal::Enable, Some(PowerState::SwitchedOn)) => ENABLE_OPERATION,
                    (PowerGoal::Enable, Some(PowerState::OperationEnabled)) => ENABLE_OPERATION,
                    // Leave quick stop through switch-on disabled: works whatever the drive's
                    // quick stop option code (0x605A) is.
                    (PowerGoal::Enable, Some(PowerState::QuickStopActive)) => DISABLE_VOLTAGE,
                    (PowerGoal::QuickStop, _) => QUICK_STOP,
                    (PowerGoal::Disable, _) => DISABLE_VOLTAGE,
                    (PowerGoal::Shutdown, Some(PowerState::QuickStopActive)) => DISABLE_VOLTAGE,
                    (PowerGoal::Shutdown, _) => SHUTDOWN,
                    (_, Some(_)) => DISABLE_VOLTAGE,
                }
            }
        };
        self.prev_cw = cw;
        cw
    }

    fn fault_step(&mut self) -> u16 {
        if !self.reset_requested {
            return controlword::DISABLE_VOLTAGE;
        }
        if self.prev_cw & controlword::FAULT_RESET == 0 {
            self.reset_hold = 1;
            return controlword::FAULT_RESET;
        }
        if self.reset_hold < FAULT_RESET_HOLD {
            self.reset_hold += 1;
            return controlword::FAULT_RESET;
        }
        // Held long enough and still in fault: drop the bit to allow another edge.
        self.reset_hold = 0;
        self.reset_attempts += 1;
        if self.reset_attempts >= FAULT_RESET_ATTEMPTS {
            self.reset_requested = false;
        }
        controlword::DISABLE_VOLTAGE
    }
}

/// A controlword decoded into a device command (CiA 402 command table).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    Shutdown,
    /// Switch on, also "disable operation".
    SwitchOn,
    /// Switch on + enable operation.
    EnableOperation,
    DisableVoltage,
    QuickStop,
    /// Bit 7 (fault reset) set: no other command while it is.
    FaultResetBit,
}

/// Decode a controlword.
pub fn decode_command(cw: u16) -> Command {
    if cw & 0x80 != 0 {
        Command::FaultResetBit
    } else if cw & 0x02 == 0 {
        Command::DisableVoltage
    } else if cw & 0x04 == 0 {
        Command::QuickStop
    } else if cw & 0x01 == 0 {
        Command::Shutdown
    } else if cw & 0x08 == 0 {
        Command::SwitchOn
    } else {
        Command::EnableOperation
    }
}

/// Device side: the drive's state machine. Quick stop behaves as option codes 5..8 ("stay in
/// quick stop active"): enable operation returns to operation enabled, disable voltage goes to
/// switch-on disabled.
#[derive(Debug, Clone)]
pub struct DevicePower {
    state: PowerState,
    last_cw: u16,
}

impl Default for DevicePower {
    fn default() -> Self {
        Self::new()
    }
}

impl DevicePower {
    /// Not ready to switch on (before initialisation).
    pub fn new() -> Self {
        Self { state: PowerState::NotReadyToSwitchOn, last_cw: 0 }
    }

    /// Initialisation done (transition 1).
    pub fn power_up(&mut self) {
        if self.state == PowerState::NotReadyToSwitchOn {
            self.state = PowerState::SwitchOnDisabled;
        }
    }

    /// The current state.
    pub fn state(&self) -> PowerState {
        self.state
    }

    /// A fault occurred (transition 13).
    pub fn fault(&mut self) {
        if self.state != PowerState::Fault {
            self.state = PowerState::FaultReactionActive;
        }
    }

    /// The fault reaction finished (transition 14).
    pub fn fault_reaction_done(&mut self) {
        if self.state == PowerState::FaultReactionActive {
            self.state = PowerState::Fault;
        }
    }

    /// The quick stop command from inside the drive (abort connection option 3): operation
    /// enabled → quick stop active; ready to switch on / switched on → switch-on disabled;
    /// other states unchanged. The last controlword (fault-reset edge) is kept.
    pub fn quick_stop(&mut self) {
        use PowerState::*;
        self.state = match self.state {
            OperationEnabled => QuickStopActive,
            ReadyToSwitchOn | SwitchedOn => SwitchOnDisabled,
            s => s,
        };
    }

    /// The disable voltage command from inside the drive (abort connection option 2): any
    /// state with voltage → switch-on disabled; other states unchanged.
    pub fn disable_voltage(&mut self) {
        use PowerState::*;
        if matches!(self.state, ReadyToSwitchOn | SwitchedOn | OperationEnabled | QuickStopActive) {
            self.state = SwitchOnDisabled;
        }
    }

    /// Apply a controlword; returns true when a fault reset edge was seen in fault (the
    /// caller clears its fault condition; the state is then switch-on disabled).
    pub fn apply(&mut self, cw: u16) -> bool {
        use PowerState::*;
        let edge = cw & 0x80 != 0 && self.last_cw & 0x80 == 0;
        self.last_cw = cw;
        let cmd = decode_command(cw);
        let next = match (self.state, cmd) {
            (Fault, _) if edge => SwitchOnDisabled,
            (Fault | FaultReactionActive | NotReadyToSwitchOn, _) | (_, Command::FaultResetBit) => self.state,
            (SwitchOnDisabled, Command::Shutdown) => ReadyToSwitchOn,
            (ReadyToSwitchOn, Command::SwitchOn) => SwitchedOn,
            (ReadyToSwitchOn, Command::EnableOperation) => OperationEnabled,
            (SwitchedOn, Command::EnableOperation) => OperationEnabled,
            (SwitchedOn | OperationEnabled, Command::Shutdown) => ReadyToSwitchOn,
            (OperationEnabled, Command::SwitchOn) => SwitchedOn,
            (OperationEnabled, Command::QuickStop) => QuickStopActive,
            (QuickStopActive, Command::EnableOperation) => OperationEnabled,
            (ReadyToSwitchOn | SwitchedOn | OperationEnabled | QuickStopActive, Command::DisableVoltage) => SwitchOnDisabled,
            (ReadyToSwitchOn | SwitchedOn, Command::QuickStop) => SwitchOnDisabled,
            (s, _) => s,
        };
        let reset = self.state == Fault && next == SwitchOnDisabled;
        self.state = next;
        reset
    }
}

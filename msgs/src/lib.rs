//! The fixed-size messages of a run, written in place into iceoryx2 shared memory. Plain
//! `#[repr(C)]` data with stable type names: no heap, no `nalgebra` types (converted at the
//! edge, here), so processes built separately still agree on the layout.

use cohort_plant::hosted::{Command, CommandKind, PlantKind, Sensing};
use iceoryx2::prelude::ZeroCopySend;

/// The scheduler's release of tick `tick`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("cohort::Tick")]
#[repr(C)]
pub struct TickMsg {
    pub tick: u64,
    /// Release time on CLOCK_MONOTONIC, ns.
    pub release_ns: u64,
    /// Bit `i`: agent `i`'s actuators are held in their safe state this tick (it is out, or
    /// its controller paused).
    pub safe_mask: u64,
    /// Bit `i`: agent `i`'s command of tick `tick − 1` is in and is to be applied (the
    /// scheduler's verdict, so that every process agrees whatever order samples arrive in).
    pub apply_mask: u64,
    /// Bit `i`: agent `i` is out of the collective (faulted, or late past its hold budget):
    /// the membership every controller acts on.
    pub out_mask: u64,
    /// Bit `i`: agent `i` is faulted, for good (a subset of `out_mask`).
    pub faulted_mask: u64,
    /// 1: the run is over; every process finishes and exits.
    pub stop: u32,
    pub _pad: u32,
}

/// What an agent senses at one tick: its robot's readings only, never the ground truth
/// (the plant keeps that for the record).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("cohort::Sensor")]
#[repr(C)]
pub struct SensorMsg {
    pub tick: u64,
    /// When the plant published it, ns.
    pub stamp_ns: u64,
    pub agent: u32,
    /// [`SENSE_WMM`], [`SENSE_ARM`] or [`SENSE_UNICYCLE`].
    pub kind: u32,
    pub sensed: [f64; 16],
    /// The tick's `apply_mask`: whose publications of tick `tick − 1` the agent must use.
    pub fresh_mask: u64,
    /// The tick's `out_mask`: the agents the runtime holds out (faulted, dead, or past their
    /// hold budget). A controller drops exactly these neighbours and takes them back when
    /// their bit clears.
    pub out_mask: u64,
    /// The tick's `faulted_mask`: those of them out for good.
    pub faulted_mask: u64,
    /// 1: the run is over.
    pub stop: u32,
    /// Device faults behind this reading (the IO process's `station::FAULT_*` flags; 0 from
    /// the plant). Non-zero: the reading is not to be trusted and the drives are stopping.
    pub faults: u32,
}

pub const SENSE_WMM: u32 = 0;
pub const SENSE_ARM: u32 = 1;
pub const SENSE_UNICYCLE: u32 = 2;

/// What an agent tells its neighbours, in message form.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("cohort::Publication")]
#[repr(C)]
pub struct PublicationMsg {
    pub tick: u64,
    pub pose: [f64; 3],
    pub velocity: [f64; 2],
    pub ee: [f64; 2],
    pub ee_velocity: [f64; 2],
    pub healthy: u32,
    pub _pad: u32,
}

/// One agent's answer to one tick: its checked command (or a refusal), its publication and
/// its timing.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("cohort::Command")]
#[repr(C)]
pub struct CommandMsg {
    pub tick: u64,
    /// When the sensing it answers was published, and when this was, ns.
    pub sensor_stamp_ns: u64,
    pub stamp_ns: u64,
    /// Time spent in the controller step, ns.
    pub compute_ns: u64,
    pub agent: u32,
    /// [`CommandKind`] as 0/1/2; ignored when `refused` is 1.
    pub kind: u32,
    pub values: [f64; 4],
    /// 1: the guard refused the command; the actuators go to their safe state.
    pub refused: u32,
    /// Bit `i`: value `i` was saturated at its limit by the guard (the command still applies).
    pub saturated: u32,
    /// Not 0: the controller halted (it cannot go on, e.g. alone), with this reason code. 0
    /// otherwise.
    pub halt: u32,
    /// 1: the halt is for good (the scheduler faults the agent); 0: a pause (its actuators are
    /// safe this tick, and it stays in).
    pub halt_latches: u32,
    /// Neighbours this agent has given up on (bit per agent).
    pub lost_mask: u64,
    pub publication: PublicationMsg,
}

/// The plant's own state at one tick, for the record (payload pose and twist; contact force).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("cohort::PlantState")]
#[repr(C)]
pub struct PlantMsg {
    pub tick: u64,
    pub time: f64,
    pub payload: [f64; 6],
    pub contact: [f64; 2],
    /// Commands the plant refused this tick (wrong kind, non-finite).
    pub refused: u32,
    pub has_payload: u32,
}

pub fn kind_code(k: CommandKind) -> u32 {
    match k {
        CommandKind::WmmTorques => 0,
        CommandKind::ArmTorques => 1,
        CommandKind::UnicycleVelocity => 2,
    }
}

pub fn kind_from_code(c: u32) -> Option<CommandKind> {
    match c {
        0 => Some(CommandKind::WmmTorques),
        1 => Some(CommandKind::ArmTorques),
        2 => Some(CommandKind::UnicycleVelocity),
        _ => None,
    }
}

/// The message code of a robot kind's sensing.
pub fn sensing_code(kind: PlantKind) -> u32 {
    match kind {
        PlantKind::Collective => SENSE_WMM,
        PlantKind::Arm => SENSE_ARM,
        PlantKind::Unicycles => SENSE_UNICYCLE,
    }
}

fn sensing_kind(code: u32) -> Option<PlantKind> {
    match code {
        SENSE_WMM => Some(PlantKind::Collective),
        SENSE_ARM => Some(PlantKind::Arm),
        SENSE_UNICYCLE => Some(PlantKind::Unicycles),
        _ => None,
    }
}

/// Packs a sensing into message values (bit-exact copies, in the robot kind's layout).
pub fn pack_sensing(s: &Sensing) -> (u32, [f64; 16]) {
    let (values, len) = s.values();
    let mut v = [0.0; 16];
    v[..len].copy_from_slice(&values[..len]);
    (sensing_code(s.kind()), v)
}

/// The inverse of [`pack_sensing`]; `None` for an unknown kind (a malformed message).
pub fn unpack_sensing(kind: u32, v: &[f64; 16]) -> Option<Sensing> {
    Sensing::from_values(sensing_kind(kind)?, v)
}

impl CommandMsg {
    /// The command it carries, if any (refused or malformed: none).
    pub fn command(&self) -> Option<Command> {
        if self.refused != 0 {
            return None;
        }
        kind_from_code(self.kind).map(|kind| Command { kind, values: self.values })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cohort_plant::sensors::{ArmObservation, WmmObservation};
    use nalgebra::{SVector, Vector2, Vector3, Vector4};

    #[test]
    fn sensing_round_trips_bit_for_bit() {
        let o = WmmObservation {
            q: SVector::<f64, 7>::from([0.1, -0.2, 0.3, 1e-300, -0.0, 7.0, f64::MIN_POSITIVE]),
            zd: Vector4::new(1.0, 2.0, 3.0, 4.0),
            pin_force_world: Vector2::new(5.5, -6.25),
            pin_force_link2: Vector2::new(0.125, 9.0),
        };
        for s in [
            Sensing::Wmm(o),
            Sensing::Unicycle(Vector3::new(1.0, 2.0, -3.0)),
            Sensing::Arm(ArmObservation { q: Vector2::new(1.0, 2.0), qd: Vector2::new(3.0, 4.0), contact_force: Vector2::new(-5.0, 0.0) }),
        ] {
            let (k, v) = pack_sensing(&s);
            assert_eq!(unpack_sensing(k, &v), Some(s));
        }
        assert_eq!(unpack_sensing(9, &[0.0; 16]), None);
    }
}

//! Each robot kind's one codec between its devices and the runtime, used by the IO process
//! (device readings → the sensing the plant would publish; a command → joint torques) and by
//! the simulated devices (the model's state → what the encoders and the wrist sensor read).
//!
//! - Fixed-base 2R arm: two drives (joint 1, joint 2), a wrist Net F/T turned with link 2.
//! - WMM: four drives in the model's `ż` order — wheel R, wheel L, joint 1, joint 2 — and a
//!   wrist Net F/T at the gripper measuring the pin force. The base pose comes from wheel
//!   odometry ([`Odometry`]), or from an external pose measurement when one is given.

use crate::station::{SensorMount, StationSample, MAX_JOINTS};
use cohort_plant::hosted::{Command, CommandKind, Sensing};
use cohort_plant::sensors::{ArmObservation, WmmObservation};
use cohort_plant::wmm::{Coords, Odometry};
use cohort_plant::WmmParams;
use nalgebra::{Rotation2, Vector2, Vector3, Vector4};

/// A robot kind's mapping between device readings and the model's sensing.
#[derive(Debug, Clone, PartialEq)]
pub enum RobotCodec {
    Arm { mount: SensorMount },
    Wmm { mount: SensorMount, odometry: Odometry },
}

/// What a robot's devices measure of a model state: joint angles and rates (device order),
/// the absolute angle of link 2 (the wrist sensor turns with it) and the wrist force in the
/// world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DeviceView {
    pub joints: usize,
    pub q: [f64; MAX_JOINTS],
    pub qd: [f64; MAX_JOINTS],
    pub link2_angle: f64,
    pub force_world: [f64; 2],
}

impl DeviceView {
    /// What the devices of the robot sensing `s` read (exact readings of the model's state).
    pub fn of(s: &Sensing) -> Option<DeviceView> {
        let mut v = DeviceView::default();
        match s {
            Sensing::Arm(o) => {
                v.joints = 2;
                v.q[..2].copy_from_slice(o.q.as_slice());
                v.qd[..2].copy_from_slice(o.qd.as_slice());
                v.link2_angle = o.q.x + o.q.y;
                v.force_world = [o.contact_force.x, o.contact_force.y];
            }
            Sensing::Wmm(o) => {
                v.joints = 4;
                v.q.copy_from_slice(&o.q.as_slice()[3..7]);
                v.qd.copy_from_slice(o.zd.as_slice());
                v.link2_angle = o.q[2] + o.q[5] + o.q[6];
                v.force_world = [o.pin_force_world.x, o.pin_force_world.y];
            }
            Sensing::Unicycle(_) => return None,
        }
        Some(v)
    }
}

impl RobotCodec {
    pub fn arm(mount: SensorMount) -> Self {
        RobotCodec::Arm { mount }
    }

    /// A WMM whose CM starts at `pose = (x_c, y_c, φ)` (the odometry's origin).
    pub fn wmm(params: &WmmParams, pose: Vector3<f64>, mount: SensorMount) -> Self {
        RobotCodec::Wmm { mount, odometry: Odometry::new(params, pose) }
    }

    /// How many drives the robot has.
    pub fn joints(&self) -> usize {
        match self {
            RobotCodec::Arm { .. } => 2,
            RobotCodec::Wmm { .. } => 4,
        }
    }

    /// The command kind its controller sends.
    pub fn command_kind(&self) -> CommandKind {
        match self {
            RobotCodec::Arm { .. } => CommandKind::ArmTorques,
            RobotCodec::Wmm { .. } => CommandKind::WmmTorques,
        }
    }

    /// The drives' joint torques for `c` (device order); `None` for a command of another kind.
    pub fn joint_torques(&self, c: &Command) -> Option<[f64; MAX_JOINTS]> {
        (c.kind == self.command_kind()).then(|| {
            let mut t = [0.0; MAX_JOINTS];
            t[..self.joints()].copy_from_slice(c.as_slice());
            t
        })
    }

    /// The command the drives' joint torques `t` amount to.
    pub fn command(&self, t: &[f64; MAX_JOINTS]) -> Command {
        match self {
            RobotCodec::Arm { .. } => Command::arm([t[0], t[1]]),
            RobotCodec::Wmm { .. } => Command::wmm(*t),
        }
    }

    /// The model's sensing from a period's readings; a WMM's odometry moves on with its wheels
    /// and, given an `external` base pose measured this period, is re-anchored on it (see
    /// [`RobotCodec::external_pose`]: how far odometry was from it is returned).
    pub fn sensing_with(&mut self, s: &StationSample, external: Option<Vector3<f64>>) -> (Sensing, Option<(f64, f64)>) {
        self.observe(s);
        let off = external.and_then(|p| self.external_pose(p));
        (self.sensing_at(s), off)
    }

    /// A period's readings that are not published (start-up, periods the IO process runs on
    /// its own): a WMM's odometry still follows its wheels, so no motion is lost.
    pub fn observe(&mut self, s: &StationSample) {
        if let RobotCodec::Wmm { odometry, .. } = self {
            odometry.update(s.q[0], s.q[1]);
        }
    }

    /// [`RobotCodec::sensing_with`] without an external pose.
    pub fn sensing(&mut self, s: &StationSample) -> Sensing {
        self.sensing_with(s, None).0
    }

    /// The sensing of `s` with the odometry as it is.
    fn sensing_at(&self, s: &StationSample) -> Sensing {
        let raw = Vector2::new(s.force_sensor[0], s.force_sensor[1]);
        match self {
            RobotCodec::Arm { mount } => Sensing::Arm(ArmObservation {
                q: Vector2::new(s.q[0], s.q[1]),
                qd: Vector2::new(s.qd[0], s.qd[1]),
                contact_force: mount.to_world(s.q[0] + s.q[1], raw),
            }),
            RobotCodec::Wmm { mount, odometry } => {
                let pose = odometry.pose();
                let link2 = Rotation2::new(mount.angle) * raw;
                let world = Rotation2::new(pose.z + s.q[2] + s.q[3]) * link2;
                Sensing::Wmm(WmmObservation {
                    q: Coords::from([pose.x, pose.y, pose.z, s.q[0], s.q[1], s.q[2], s.q[3]]),
                    zd: Vector4::from(s.qd),
                    pin_force_world: world,
                    pin_force_link2: link2,
                })
            }
        }
    }

    /// An external measurement of the base pose `(x_c, y_c, φ)`: odometry goes on from it.
    /// The heading may come on any branch (motion capture gives (−π, π]): it is taken as the
    /// same direction nearest odometry's, so the published φ stays continuous. Returns how far
    /// odometry was from it (m, and rad in (−π, π]); `None` for a robot without a base.
    pub fn external_pose(&mut self, pose: Vector3<f64>) -> Option<(f64, f64)> {
        match self {
            RobotCodec::Arm { .. } => None,
            RobotCodec::Wmm { odometry, .. } => {
                let was = odometry.pose();
                let turns = ((was.z - pose.z) / std::f64::consts::TAU).round();
                let phi = pose.z + turns * std::f64::consts::TAU;
                odometry.reset(Vector3::new(pose.x, pose.y, phi));
                Some((Vector2::new(was.x - pose.x, was.y - pose.y).norm(), cohort_plant::geometry::wrap_angle(was.z - phi)))
            }
        }
    }

    /// The base pose odometry gives now (a WMM).
    pub fn pose(&self) -> Option<Vector3<f64>> {
        match self {
            RobotCodec::Arm { .. } => None,
            RobotCodec::Wmm { odometry, .. } => Some(odometry.pose()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Devices that read a state exactly and a codec that reads the devices give the state
    /// back: the path through the devices is the identity up to their resolution.
    #[test]
    fn a_wmm_reads_back_through_its_devices() {
        let p = WmmParams::default();
        let q = Coords::from([0.3, -0.1, 0.4, 2.0, -1.0, 0.7, -1.1]);
        let truth = Sensing::Wmm(WmmObservation {
            q,
            zd: Vector4::new(1.0, 2.0, 3.0, 4.0),
            pin_force_world: Vector2::new(3.0, -4.0),
            pin_force_link2: Rotation2::new(-(0.4 + 0.7 - 1.1)) * Vector2::new(3.0, -4.0),
        });
        let v = DeviceView::of(&truth).unwrap();
        let mount = SensorMount { angle: 0.25 };
        let raw = mount.to_sensor(v.link2_angle, Vector2::from(v.force_world));
        let mut codec = RobotCodec::wmm(&p, Vector3::new(q[0], q[1], q[2]), mount);
        let sample = StationSample { q: v.q, qd: v.qd, force_sensor: [raw.x, raw.y], ..StationSample::default() };
        let Sensing::Wmm(got) = codec.sensing(&sample) else { panic!("a WMM senses as one") };
        let Sensing::Wmm(want) = truth else { unreachable!() };
        assert!((got.q - want.q).norm() < 1e-14 && got.zd == want.zd, "{:?}", got.q);
        assert!((got.pin_force_world - want.pin_force_world).norm() < 1e-13);
        assert!((got.pin_force_link2 - want.pin_force_link2).norm() < 1e-13);
        // Wheels turn by 1 rad each: the base moves r forward, along φ.
        let mut on = sample;
        on.q[0] += 1.0;
        on.q[1] += 1.0;
        let Sensing::Wmm(moved) = codec.sensing(&on) else { unreachable!() };
        assert!((moved.q[0] - (q[0] + p.r * 0.4f64.cos())).abs() < 1e-14 && (moved.q[1] - (q[1] + p.r * 0.4f64.sin())).abs() < 1e-14);
    }

    #[test]
    fn commands_map_to_joint_torques_of_their_own_kind_only() {
        let wmm = RobotCodec::wmm(&WmmParams::default(), Vector3::zeros(), SensorMount::default());
        assert_eq!(wmm.joint_torques(&Command::wmm([1.0, 2.0, 3.0, 4.0])), Some([1.0, 2.0, 3.0, 4.0]));
        assert_eq!(wmm.joint_torques(&Command::arm([1.0, 2.0])), None);
        assert_eq!(wmm.command(&[1.0, 2.0, 3.0, 4.0]), Command::wmm([1.0, 2.0, 3.0, 4.0]));
        let arm = RobotCodec::arm(SensorMount::default());
        assert_eq!(arm.joint_torques(&Command::arm([5.0, -6.0])), Some([5.0, -6.0, 0.0, 0.0]));
        assert_eq!(arm.command(&[5.0, -6.0, 9.0, 9.0]), Command::arm([5.0, -6.0]));
    }

    /// A pose measured this period replaces the odometry's, the force turning with it.
    #[test]
    fn an_external_pose_re_anchors_the_reading_of_its_period() {
        let mut c = RobotCodec::wmm(&WmmParams::default(), Vector3::zeros(), SensorMount::default());
        let s = StationSample { force_sensor: [1.0, 0.0], ..StationSample::default() };
        let turned = Vector3::new(0.5, 0.0, std::f64::consts::FRAC_PI_2);
        let (Sensing::Wmm(o), Some((dist, dphi))) = c.sensing_with(&s, Some(turned)) else { panic!("a WMM reading and its offset") };
        assert!((dist - 0.5).abs() < 1e-15 && (dphi + std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert_eq!((o.q[0], o.q[2]), (0.5, std::f64::consts::FRAC_PI_2));
        assert!((o.pin_force_world - Vector2::new(0.0, 1.0)).norm() < 1e-15, "{:?}", o.pin_force_world);
    }

    /// A robot that has turned 1.9 turns (φ ≈ 11.9 rad) measured by motion capture at the
    /// same heading wrapped to (−π, π]: φ stays on odometry's branch, the offset is small.
    #[test]
    fn an_external_heading_on_another_branch_keeps_phi_continuous() {
        let tau = std::f64::consts::TAU;
        let mut c = RobotCodec::wmm(&WmmParams::default(), Vector3::new(0.0, 0.0, 1.9 * tau), SensorMount::default());
        let wrapped = cohort_plant::geometry::wrap_angle(1.9 * tau + 0.01);
        let (_, dphi) = c.external_pose(Vector3::new(0.0, 0.0, wrapped)).unwrap();
        assert!((dphi + 0.01).abs() < 1e-12, "{dphi}");
        assert!((c.pose().unwrap().z - (1.9 * tau + 0.01)).abs() < 1e-12, "{:?}", c.pose());
    }

    #[test]
    fn an_external_pose_reports_the_drift_and_takes_over() {
        let mut c = RobotCodec::wmm(&WmmParams::default(), Vector3::new(1.0, 0.0, 0.0), SensorMount::default());
        let (dist, dphi) = c.external_pose(Vector3::new(1.0, 0.03, 0.0)).unwrap();
        assert!((dist - 0.03).abs() < 1e-15 && dphi == 0.0);
        assert_eq!(c.pose(), Some(Vector3::new(1.0, 0.03, 0.0)));
        assert_eq!(RobotCodec::arm(SensorMount::default()).external_pose(Vector3::zeros()), None);
    }
}

//! Wheel odometry: the base pose from the wheel encoders alone, as a WMM's own computer
//! knows it. Each pair of wheel increments is integrated exactly under the nonholonomic
//! constraint (the axle rolls without slipping), assuming the two wheel rates keep their
//! ratio over the increment: the axle then moves along a circular arc, so the result does not
//! depend on how often the encoders are read as long as that holds.

use super::Coords;
use crate::geometry::unit;
use crate::params::WmmParams;
use nalgebra::{Vector2, Vector3};

/// The base pose `(x_c, y_c, φ)` of the CM, integrated from wheel angle increments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Odometry {
    /// Wheel radius, half track, axle-to-CM distance (m).
    r: f64,
    b: f64,
    d: f64,
    axle: Vector2<f64>,
    phi: f64,
    /// The wheel angles `(θ_R, θ_L)` of the last update; `None` before the first.
    wheels: Option<[f64; 2]>,
}

impl Odometry {
    /// Odometry of a robot with `params` whose CM is at `pose = (x_c, y_c, φ)` now; the next
    /// wheel reading is taken as the reference.
    pub fn new(params: &WmmParams, pose: Vector3<f64>) -> Self {
        let mut o = Odometry { r: params.r, b: params.b, d: params.d, axle: Vector2::zeros(), phi: 0.0, wheels: None };
        o.reset(pose);
        o
    }

    /// The robot is at `pose` now (e.g. an external measurement): integration goes on from
    /// there, from the wheel angles of the last update.
    pub fn reset(&mut self, pose: Vector3<f64>) {
        self.phi = pose.z;
        self.axle = Vector2::new(pose.x, pose.y) - unit(pose.z) * self.d;
    }

    /// Integrates the wheels' motion since the last update to wheel angles `(θ_R, θ_L)`, rad;
    /// the new pose. The first update only takes the wheels as the reference.
    pub fn update(&mut self, theta_r: f64, theta_l: f64) -> Vector3<f64> {
        if let Some([r0, l0]) = self.wheels {
            let (dr, dl) = (theta_r - r0, theta_l - l0);
            // Arc length of the axle and turn of the base (the model's S(q) integrated).
            let ds = self.r * (dr + dl) / 2.0;
            let dphi = self.r * (dr - dl) / (2.0 * self.b);
            let half = dphi / 2.0;
            // The chord of an arc of length ds turning by dphi: ds·sinc(dphi/2), along the
            // mean heading; a series near zero keeps it exact to rounding.
            let sinc = if half.abs() < 1e-4 { 1.0 - half * half / 6.0 } else { half.sin() / half };
            self.axle += unit(self.phi + half) * (ds * sinc);
            self.phi += dphi;
        }
        self.wheels = Some([theta_r, theta_l]);
        self.pose()
    }

    /// The CM pose `(x_c, y_c, φ)` now.
    pub fn pose(&self) -> Vector3<f64> {
        let c = self.axle + unit(self.phi) * self.d;
        Vector3::new(c.x, c.y, self.phi)
    }

    /// How far the odometry is from `truth` (full coordinates): position distance (m) and
    /// heading difference (rad).
    pub fn drift(&self, truth: &Coords) -> (f64, f64) {
        let p = self.pose();
        (Vector2::new(p.x - truth[0], p.y - truth[1]).norm(), p.z - truth[2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wmm::{motion, WmmState};
    use nalgebra::Vector4;

    fn params() -> WmmParams {
        WmmParams::default()
    }

    /// Wheels at constant rates: the CM follows a circle in closed form, and odometry lands on
    /// it exactly whether read every millisecond or once.
    #[test]
    fn constant_wheel_rates_give_the_closed_form_circle_at_any_read_rate() {
        let p = params();
        let (wr, wl) = (3.0, 1.0); // rad/s
        let (v, w) = (p.r * (wr + wl) / 2.0, p.r * (wr - wl) / (2.0 * p.b));
        let start = Vector3::new(0.4, -0.2, 0.3);
        let t = 2.5;
        // Axle on a circle of radius v/ω about its centre; the CM d ahead of it.
        let a0 = Vector2::new(start.x, start.y) - unit(start.z) * p.d;
        let centre = a0 + crate::geometry::perp(unit(start.z)) * (v / w);
        let phi = start.z + w * t;
        let axle = centre - crate::geometry::perp(unit(phi)) * (v / w);
        let cm = axle + unit(phi) * p.d;
        for reads in [1usize, 7, 2500] {
            let mut o = Odometry::new(&p, start);
            o.update(0.0, 0.0);
            for k in 1..=reads {
                let s = t * k as f64 / reads as f64;
                o.update(wr * s, wl * s);
            }
            let got = o.pose();
            assert!((got.x - cm.x).abs() < 1e-12 && (got.y - cm.y).abs() < 1e-12 && (got.z - phi).abs() < 1e-12, "{reads}: {got:?}");
        }
    }

    #[test]
    fn straight_lines_and_turns_on_the_spot_are_exact() {
        let p = params();
        let mut o = Odometry::new(&p, Vector3::new(1.0, 2.0, std::f64::consts::FRAC_PI_2));
        o.update(5.0, 5.0);
        o.update(7.0, 7.0); // 2 rad on both wheels: straight ahead (+y) by 2r
        let got = o.pose();
        assert!((got.x - 1.0).abs() < 1e-14 && (got.y - (2.0 + 2.0 * p.r)).abs() < 1e-14);
        // Turning on the spot: the axle stays, the CM swings round it.
        let before = o.pose();
        o.update(8.0, 6.0);
        let after = o.pose();
        let dphi = p.r * (1.0 - -1.0) / (2.0 * p.b);
        assert!((after.z - before.z - dphi).abs() < 1e-14);
        let axle = |q: Vector3<f64>| Vector2::new(q.x, q.y) - unit(q.z) * p.d;
        assert!((axle(after) - axle(before)).norm() < 1e-14, "the axle does not move");
    }

    /// Against the model itself: the wheel angles of a robot driven by the plant's own
    /// kinematics (S(q), integrated finely) give back its pose to integration accuracy, also
    /// when the wheel rates change all the time.
    #[test]
    fn wheel_angles_of_the_models_motion_give_back_its_pose() {
        let p = params();
        let mut s = WmmState::at_rest(0.2, 0.1, -0.4, 0.3, 0.5);
        let mut o = Odometry::new(&p, Vector3::new(s.q[0], s.q[1], s.q[2]));
        o.update(s.q[3], s.q[4]);
        let h = 1e-4;
        let mut worst: f64 = 0.0;
        for k in 0..50_000 {
            let t = k as f64 * h;
            s.zd = Vector4::new(2.0 + (3.0 * t).sin(), 1.5 * (1.3 * t).cos(), 0.0, 0.0);
            // Midpoint step of q̇ = S(q) ż: base velocity from the CM's Jacobian, φ̇ and wheels.
            let rate = |q: &Coords| {
                let m = motion(&p, q, &s.zd);
                let v = m.base_cm.velocity(&s.zd);
                let mut d = Coords::zeros();
                d[0] = v.x;
                d[1] = v.y;
                d[2] = (m.g_base * s.zd)[0];
                d[3] = s.zd[0];
                d[4] = s.zd[1];
                d
            };
            let mid = s.q + rate(&s.q) * (h / 2.0);
            s.q += rate(&mid) * h;
            if k % 10 == 9 {
                o.update(s.q[3], s.q[4]);
                let (dist, dphi) = o.drift(&s.q);
                worst = worst.max(dist).max(dphi.abs());
            }
        }
        assert!(worst < 1e-6, "odometry drifts {worst} from the model's own motion");
    }

    #[test]
    fn a_reset_takes_the_new_pose_and_goes_on_from_the_last_wheels() {
        let p = params();
        let mut o = Odometry::new(&p, Vector3::zeros());
        o.update(1.0, 1.0);
        o.reset(Vector3::new(3.0, 4.0, 0.0));
        o.update(2.0, 2.0);
        let got = o.pose();
        assert!((got - Vector3::new(3.0 + p.r, 4.0, 0.0)).norm() < 1e-14, "{got:?}");
    }
}

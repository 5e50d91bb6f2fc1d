//! The fixed-base 2R arm (kinematics, dynamics, integrator) and the wall it pushes on.
//!
//! The dynamic terms are checked against an independent model: a kinetic energy built from
//! finite-differenced link-CM positions, never from the library's `M`.

use cohort_plant::arm2r::{coriolis, ee_jacobian, forward_kinematics, jdot_qdot, kinetic_energy, mass_matrix, Arm2r};
use cohort_plant::wall::{Wall, WallSpec};
use cohort_plant::{ArmParams, LinkParams};
use nalgebra::{Matrix2, Vector2};
use std::f64::consts::PI;

const DT: f64 = 1e-3;

/// Small deterministic generator (PCG's LCG constants), uniform in `[lo, hi)`.
struct Lcg(u64);

impl Lcg {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }

    fn state(&mut self) -> (Vector2<f64>, Vector2<f64>) {
        let q = Vector2::new(self.uniform(-PI, PI), self.uniform(-PI, PI));
        let qd = Vector2::new(self.uniform(-5.0, 5.0), self.uniform(-5.0, 5.0));
        (q, qd)
    }
}

/// Five-point derivative of `f` at 0, accurate to O(h⁴).
fn d5<T>(f: impl Fn(f64) -> T, h: f64) -> T
where
    T: std::ops::Sub<Output = T> + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    (f(-2.0 * h) - f(2.0 * h) + (f(h) - f(-h)) * 8.0) * (1.0 / (12.0 * h))
}

const H: f64 = 1e-3;

/// The test's own kinetic energy: CM velocities from differenced positions, plus the rotations.
fn t_independent(links: &LinkParams, q: Vector2<f64>, qd: Vector2<f64>) -> f64 {
    let base = Vector2::new(0.2, -0.7);
    // Step so that q moves by at most H along q̇: the truncation error then does not grow with |q̇|.
    let h = H / qd.norm().max(1.0);
    let v1 = d5(|s| forward_kinematics(links, base, q + qd * s).cm_1, h);
    let v2 = d5(|s| forward_kinematics(links, base, q + qd * s).cm_2, h);
    let w1 = qd[0];
    let w2 = qd[0] + qd[1];
    0.5 * (links.m_1 * v1.norm_squared() + links.i_1 * w1 * w1 + links.m_2 * v2.norm_squared() + links.i_2 * w2 * w2)
}

/// `M` recovered from the independent `T` by polarisation (`T` is quadratic in `q̇`).
fn m_independent(links: &LinkParams, q: Vector2<f64>) -> Matrix2<f64> {
    let t = |a: f64, b: f64| t_independent(links, q, Vector2::new(a, b));
    let m11 = 2.0 * t(1.0, 0.0);
    let m22 = 2.0 * t(0.0, 1.0);
    let m12 = t(1.0, 1.0) - t(1.0, 0.0) - t(0.0, 1.0);
    Matrix2::new(m11, m12, m12, m22)
}

/// `C_k = Σ_ij Γ_kij q̇_i q̇_j`, with `∂M/∂q` by differences of the independent `M`.
fn c_christoffel(links: &LinkParams, q: Vector2<f64>, qd: Vector2<f64>) -> Vector2<f64> {
    let dm = [0, 1].map(|k| d5(|s| m_independent(links, q + Vector2::ith(k, s)), H));
    let mut c = Vector2::zeros();
    for k in 0..2 {
        for i in 0..2 {
            for j in 0..2 {
                let gamma = 0.5 * (dm[i][(k, j)] + dm[j][(k, i)] - dm[k][(i, j)]);
                c[k] += gamma * qd[i] * qd[j];
            }
        }
    }
    c
}

#[test]
fn forward_kinematics_at_a_right_angle() {
    let l = LinkParams::default();
    let base = Vector2::new(0.3, -0.2);
    let p = forward_kinematics(&l, base, Vector2::new(0.0, PI / 2.0));
    let close = |a: Vector2<f64>, b: Vector2<f64>| (a - b).norm() < 1e-15;
    assert!(close(p.elbow, base + Vector2::new(l.l_1, 0.0)));
    assert!(close(p.cm_1, base + Vector2::new(l.l_c1, 0.0)));
    assert!(close(p.cm_2, base + Vector2::new(l.l_1, l.l_c2)));
    assert!(close(p.ee, base + Vector2::new(l.l_1, l.l_2)));
}

#[test]
fn mass_matrix_is_symmetric_positive_definite_and_matches_the_energy() {
    let l = LinkParams::default();
    let mut rng = Lcg(7);
    let (mut worst_m, mut worst_t): (f64, f64) = (0.0, 0.0);
    for _ in 0..200 {
        let (q, qd) = rng.state();
        let m = mass_matrix(&l, q);
        assert_eq!(m, m.transpose());
        assert!(m[(0, 0)] > 0.0 && m.determinant() > 0.0, "not positive definite at {q:?}");
        assert!(m.cholesky().is_some());
        worst_m = worst_m.max((m - m_independent(&l, q)).abs().max());
        let t = kinetic_energy(&l, q, qd);
        // Relative to 1 + T: the differenced CM velocities carry an absolute round-off floor.
        worst_t = worst_t.max((t - t_independent(&l, q, qd)).abs() / (1.0 + t));
    }
    eprintln!("arm: |M − M_fd| ≤ {worst_m:e}, |T − T_fd|/(1 + T) ≤ {worst_t:e}");
    assert!(worst_m < 1e-10 && worst_t < 1e-10);
}

#[test]
fn coriolis_equals_the_christoffel_form_of_the_independent_energy() {
    let l = LinkParams::default();
    let mut rng = Lcg(11);
    let mut worst: f64 = 0.0;
    for _ in 0..100 {
        let (q, qd) = rng.state();
        let c = coriolis(&l, q, qd);
        let c_fd = c_christoffel(&l, q, qd);
        let err = (c - c_fd).norm() / (1.0 + c.norm());
        assert!(err < 1e-7, "q {q:?} q̇ {qd:?}: C {c:?} vs {c_fd:?}");
        worst = worst.max(err);
    }
    eprintln!("arm: |C − C_christoffel| / (1 + |C|) ≤ {worst:e}");
}

#[test]
fn jacobian_and_jdot_match_differences_of_the_kinematics() {
    let l = LinkParams::default();
    let base = Vector2::new(-1.0, 2.0);
    let mut rng = Lcg(3);
    for _ in 0..100 {
        let (q, qd) = rng.state();
        let j = ee_jacobian(&l, q);
        for k in 0..2 {
            let col = d5(|s| forward_kinematics(&l, base, q + Vector2::ith(k, s)).ee, H);
            assert!((j.column(k) - col).norm() < 1e-9, "column {k} at {q:?}");
        }
        let jdot = d5(|s| ee_jacobian(&l, q + qd * s), H) * qd;
        assert!((jdot_qdot(&l, q, qd) - jdot).norm() < 1e-8 * (1.0 + jdot.norm()));
    }
}

fn arm(friction: [f64; 2], q: Vector2<f64>, qd: Vector2<f64>) -> Arm2r {
    Arm2r::new(ArmParams { links: LinkParams::default(), friction }, Vector2::new(0.1, 0.2), q, qd).unwrap()
}

#[test]
fn free_motion_conserves_kinetic_energy() {
    let mut a = arm([0.0; 2], Vector2::new(0.4, -1.1), Vector2::new(4.0, -7.0));
    let t0 = a.kinetic_energy();
    let mut drift: f64 = 0.0;
    for _ in 0..10_000 {
        let s = a.step(Vector2::zeros(), DT);
        drift = drift.max((s.kinetic_energy - t0).abs() / t0);
        assert_eq!((s.contact_force, s.penetration, s.actuator_work), (Vector2::zeros(), 0.0, 0.0));
    }
    eprintln!("arm: free motion T0 = {t0:.4} J, max relative drift over 10 s = {drift:e}");
    assert!(drift < 1e-6);
}

#[test]
fn kinetic_energy_gained_equals_actuator_work() {
    let mut a = arm([0.0; 2], Vector2::new(-0.3, 0.9), Vector2::new(0.5, 0.2));
    let t0 = a.kinetic_energy();
    let tau = Vector2::new(1.5, -0.8);
    let mut s = a.step(tau, DT);
    for _ in 1..3_000 {
        s = a.step(tau, DT);
        assert_eq!(s.torque, tau);
    }
    let gained = s.kinetic_energy - t0;
    let err = (gained - s.actuator_work).abs() / gained.abs();
    eprintln!("arm: ΔT = {gained:.6} J over 3 s, |ΔT − W|/|ΔT| = {err:e}");
    assert!(gained > 1.0, "the torques should have spun the arm up");
    assert!(err < 1e-6);
}

#[test]
fn friction_drains_energy_monotonically() {
    let mut a = arm([0.3, 0.2], Vector2::new(1.0, 0.5), Vector2::new(-3.0, 6.0));
    let t0 = a.kinetic_energy();
    let mut last = t0;
    let mut s = a.step(Vector2::zeros(), DT);
    for _ in 0..5_000 {
        assert!(s.kinetic_energy < last, "kinetic energy rose under friction");
        last = s.kinetic_energy;
        s = a.step(Vector2::zeros(), DT);
    }
    let err = (t0 - s.kinetic_energy + s.friction_work).abs() / t0;
    eprintln!("arm: friction took T from {t0:.4} to {:.4} J; balance error {err:e}", s.kinetic_energy);
    assert!(s.kinetic_energy < 0.5 * t0 && s.friction_work < 0.0);
    assert!(err < 1e-6);
}

#[test]
fn default_substeps_are_converged_at_one_millisecond() {
    let (q, qd) = (Vector2::new(0.4, -1.1), Vector2::new(4.0, -7.0));
    let mut coarse = arm([0.1, 0.1], q, qd);
    let mut fine = arm([0.1, 0.1], q, qd).with_substeps(64).unwrap();
    let tau = Vector2::new(0.7, -0.3);
    for _ in 0..1_000 {
        coarse.step(tau, DT);
        fine.step(tau, DT);
    }
    let err = (coarse.q() - fine.q()).norm() + (coarse.qd() - fine.qd()).norm();
    eprintln!("arm: 4 vs 64 substeps after 1 s: {err:e}");
    assert!(err < 1e-9);
}

#[test]
fn non_finite_torque_is_applied_as_zero() {
    let (q, qd) = (Vector2::new(0.2, 0.3), Vector2::new(1.0, -1.0));
    let mut a = arm([0.0; 2], q, qd);
    let mut twin = arm([0.0; 2], q, qd);
    for tau in [Vector2::new(f64::NAN, 1.0), Vector2::new(2.0, f64::INFINITY)] {
        let s = a.step(tau, DT);
        twin.step(Vector2::zeros(), DT);
        assert!(s.torque_rejected && s.torque == Vector2::zeros());
        assert_eq!((a.q(), a.qd()), (twin.q(), twin.qd()));
    }
    assert!(a.q().iter().chain(a.qd().iter()).all(|x| x.is_finite()));
    assert!(!a.step(Vector2::new(1.0, 1.0), DT).torque_rejected);
}

#[test]
fn arm_construction_is_validated_by_name() {
    let p = ArmParams { links: LinkParams::default(), friction: [0.0, -1.0] };
    let z = Vector2::zeros();
    assert_eq!(Arm2r::new(p, z, z, z).unwrap_err().field, "friction[1]");
    let p = ArmParams::default();
    assert_eq!(Arm2r::new(p, z, Vector2::new(f64::NAN, 0.0), z).unwrap_err().field, "q[0]");
    assert_eq!(Arm2r::new(p, z, z, Vector2::new(0.0, f64::INFINITY)).unwrap_err().field, "qd[1]");
    assert_eq!(Arm2r::new(p, z, z, z).unwrap().with_substeps(0).unwrap_err().field, "substeps");
}

#[test]
fn wall_force_law() {
    let w = Wall::at(0.5).unwrap();
    assert_eq!((w.k_e(), w.b_e()), (5000.0, 50.0));
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    assert!(close(w.normal_force(0.502, 0.0), -5000.0 * 0.002), "static: −k_e δ");
    assert!(close(w.normal_force(0.502, 0.1), -15.0), "moving in adds damping");
    assert!(close(w.normal_force(0.502, -0.1), -5.0), "moving out slowly still pushes");
    assert_eq!(w.normal_force(0.502, -1.0), 0.0, "moving out fast: zero, not a pull");
    assert_eq!(w.normal_force(0.49, 5.0), 0.0, "no contact");
    assert_eq!(w.normal_force(0.5, 5.0), 0.0, "touching is not penetrating");
    let f = w.force(Vector2::new(0.51, 3.0), Vector2::new(0.0, 9.0));
    assert!(close(f.x, -50.0) && f.y == 0.0, "normal only, whatever the tangential motion");
    assert_eq!((w.penetration(0.503), w.penetration(0.4)), (0.503 - 0.5, 0.0));
}

#[test]
fn wall_is_validated_by_name() {
    assert_eq!(Wall::new(f64::NAN, 1.0, 1.0).unwrap_err().field, "x_w");
    assert_eq!(Wall::new(0.0, -1.0, 1.0).unwrap_err().field, "k_e");
    assert_eq!(Wall::new(0.0, 1.0, f64::INFINITY).unwrap_err().field, "b_e");
    assert!(Wall::new(0.0, 0.0, 0.0).is_ok());
    let spec: WallSpec = toml::from_str("x_w = 0.6").unwrap();
    assert_eq!(spec.resolve().unwrap(), Wall::new(0.6, 5000.0, 50.0).unwrap());
    let spec: WallSpec = toml::from_str("x_w = 0.6\nk_e = -2.0").unwrap();
    assert_eq!(spec.resolve().unwrap_err().field, "k_e");
    assert!(toml::from_str::<WallSpec>("x_w = 0.6\nk = 1.0").is_err(), "unknown key");
    assert!(toml::from_str::<WallSpec>("k_e = 1.0").is_err(), "x_w is required");
}

/// Constant torque into the wall must settle where `τ + Jᵀ F = 0`.
///
/// On a frictionless wall a constant torque has a stable equilibrium only where the contact
/// "hangs" rather than pushes like a strut: with `l_1 > l_2` no configuration with the whole arm
/// outside the wall qualifies (the pushed arm buckles along the wall, as a pushed stick does).
/// The plant applies the wall at the EE only, so the balance is checked at a configuration with
/// link 1 pointing away from the wall (`θ_1 = θ_2 = 105°`), where the tangential mode is stiff.
#[test]
fn arm_pressed_on_the_wall_settles_to_the_static_balance() {
    let links = LinkParams::default();
    let base = Vector2::new(0.1, 0.2);
    let q_star = Vector2::new(105f64.to_radians(), 105f64.to_radians());
    let push = 10.0;
    let wall = Wall::at(forward_kinematics(&links, base, q_star).ee.x - push / Wall::DEFAULT_K_E).unwrap();
    let j = ee_jacobian(&links, q_star);
    let tau = j.transpose() * Vector2::new(push, 0.0);

    let params = ArmParams { links, friction: [1.0, 1.0] };
    let q0 = q_star + Vector2::new(0.04, -0.06);
    let mut a = Arm2r::new(params, base, q0, Vector2::zeros()).unwrap().with_wall(Some(wall));
    assert_eq!(a.contact_force(), Vector2::zeros(), "starts clear of the wall");
    let mut touched = false;
    let mut s = a.step(tau, DT);
    for _ in 0..20_000 {
        assert!(s.contact_force.x <= 0.0 && s.contact_force.y == 0.0, "the wall pulled: {:?}", s.contact_force);
        touched |= s.penetration > 0.0;
        s = a.step(tau, DT);
    }
    assert!(touched);
    let predicted = -(ee_jacobian(&links, a.q()).transpose().try_inverse().unwrap() * tau);
    let err = (s.contact_force - predicted).norm() / predicted.norm();
    eprintln!(
        "arm/wall: settled F = {:?}, −J⁻ᵀτ = {:?}, rel err {err:e}, |q − q*| = {:e}, δ = {:e} m",
        s.contact_force,
        predicted,
        (a.q() - q_star).norm(),
        s.penetration
    );
    assert!(err < 1e-3);
    assert!((s.contact_force.x + push).abs() < 1e-2 * push && (a.q() - q_star).norm() < 1e-3);
    let balance = s.kinetic_energy - s.actuator_work - s.contact_work - s.friction_work;
    eprintln!(
        "arm/wall: W_act {:.6} J, W_contact {:.6} J, W_friction {:.6} J, T − ΣW = {balance:e} J",
        s.actuator_work, s.contact_work, s.friction_work
    );
    // Looser than free motion: the contact force is discontinuous at the first touch, where RK4
    // drops to low order for one substep.
    assert!(balance.abs() < 1e-5 * s.actuator_work.abs());
}

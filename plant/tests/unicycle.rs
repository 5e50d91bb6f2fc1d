//! The kinematic unicycle against its closed-form circle, its saturation and its input guard.

use cohort_plant::unicycle::{Unicycle, UnicycleLimits, UnicycleLimitsSpec, UnicyclePose};

const DT: f64 = 1e-3;

/// Independent closed form: for `ω ≠ 0` the axle centre runs on the circle of radius `v/ω`
/// centred at `p0 + (v/ω)(−sin φ0, cos φ0)`; for `ω = 0` on a straight line.
fn closed_form(p0: UnicyclePose, v: f64, omega: f64, t: f64) -> UnicyclePose {
    let phi = p0.phi + omega * t;
    if omega == 0.0 {
        return UnicyclePose::new(p0.x + v * t * p0.phi.cos(), p0.y + v * t * p0.phi.sin(), phi);
    }
    let r = v / omega;
    let (cx, cy) = (p0.x - r * p0.phi.sin(), p0.y + r * p0.phi.cos());
    UnicyclePose::new(cx + r * phi.sin(), cy - r * phi.cos(), phi)
}

fn run(p0: UnicyclePose, v: f64, omega: f64, steps: usize) -> (Unicycle, f64) {
    let mut u = Unicycle::new(p0, UnicycleLimits::NONE).unwrap();
    for _ in 0..steps {
        let a = u.step(v, omega, DT);
        assert!(!a.rejected && !a.v_clipped && !a.omega_clipped);
        assert_eq!((a.v, a.omega), (v, omega));
    }
    (u, steps as f64 * DT)
}

fn pose_error(a: UnicyclePose, b: UnicyclePose) -> f64 {
    (a.x - b.x).abs().max((a.y - b.y).abs()).max((a.phi - b.phi).abs())
}

#[test]
fn constant_inputs_follow_the_closed_form_circle() {
    let p0 = UnicyclePose::new(0.3, -1.2, std::f64::consts::FRAC_PI_3);
    // Straight, tiny turn (series branch, R = 7e5 m), ordinary turns either way, a pure spin,
    // turns just below and above the series threshold ω·dt = 1e-2, and reversing.
    let cases = [
        (1.0, 0.0),
        (0.7, 1e-6),
        (0.7, -1e-6),
        (0.5, 0.3),
        (-0.4, -2.0),
        (0.0, 1.0),
        (0.3, 9.999),
        (0.3, 10.001),
        (1.2, 15.0),
        (-0.8, 0.05),
    ];
    let mut worst: f64 = 0.0;
    for &(v, omega) in &cases {
        let (u, t) = run(p0, v, omega, 10_000);
        let err = pose_error(u.pose(), closed_form(p0, v, omega, t));
        assert!(err < 1e-9, "v = {v}, ω = {omega}: error {err:e}");
        eprintln!("  v = {v}, ω = {omega}: {err:e}");
        worst = worst.max(err);
    }
    eprintln!("unicycle: worst pose error over 10 s at 1 ms = {worst:e}");
}

#[test]
fn vanishing_turn_rates_give_the_straight_line() {
    let p0 = UnicyclePose::new(-2.0, 4.0, -2.5);
    for &omega in &[1e-300, -1e-300, -0.0, 5e-324] {
        let (u, t) = run(p0, 1.3, omega, 5_000);
        let line = closed_form(p0, 1.3, 0.0, t);
        let err = pose_error(u.pose(), line);
        assert!(err < 1e-9 && u.pose().x.is_finite(), "ω = {omega:e}: error {err:e}");
    }
}

#[test]
fn saturation_clips_and_reports() {
    let limits = UnicycleLimits::new(Some(0.5), Some(1.0)).unwrap();
    let p0 = UnicyclePose::new(1.0, 2.0, 0.4);
    let mut u = Unicycle::new(p0, limits).unwrap();
    let a = u.step(2.0, -3.0, DT);
    assert_eq!((a.v, a.omega), (0.5, -1.0));
    assert!(a.v_clipped && a.omega_clipped && !a.rejected);
    let err = pose_error(u.pose(), closed_form(p0, 0.5, -1.0, DT));
    assert!(err < 1e-12, "clipped step moved with the clipped inputs: {err:e}");

    let a = u.step(-0.7, 0.2, DT);
    assert_eq!((a.v, a.omega), (-0.5, 0.2));
    assert!(a.v_clipped && !a.omega_clipped);

    let a = u.step(0.5, -1.0, DT);
    assert!(!a.v_clipped && !a.omega_clipped, "exactly at the limit is not clipping");

    let a = u.saturate(0.1, 1.5);
    assert_eq!((a.v, a.omega, a.v_clipped, a.omega_clipped), (0.1, 1.0, false, true));

    // Unlimited by default and by an explicit +∞.
    let free = UnicycleLimits::new(None, Some(f64::INFINITY)).unwrap();
    let a = Unicycle::new(p0, free).unwrap().step(1e6, -1e6, DT);
    assert!(!a.v_clipped && !a.omega_clipped && a.v == 1e6 && a.omega == -1e6);
}

#[test]
fn limits_are_validated_by_name() {
    for (v, w, field) in [
        (Some(0.0), None, "v_max"),
        (Some(-1.0), None, "v_max"),
        (Some(f64::NAN), None, "v_max"),
        (Some(f64::NEG_INFINITY), None, "v_max"),
        (None, Some(0.0), "omega_max"),
        (Some(1.0), Some(-2.0), "omega_max"),
    ] {
        let e = UnicycleLimits::new(v, w).unwrap_err();
        assert_eq!(e.field, field, "{v:?} {w:?}");
    }
    let spec: UnicycleLimitsSpec = toml::from_str("v_max = 0.8").unwrap();
    let l = spec.resolve().unwrap();
    assert_eq!((l.v_max(), l.omega_max()), (0.8, f64::INFINITY));
    assert!(toml::from_str::<UnicycleLimitsSpec>("v_max = 0.8\nomega = 1.0").is_err());
    let spec: UnicycleLimitsSpec = toml::from_str("omega_max = -1.0").unwrap();
    assert_eq!(spec.resolve().unwrap_err().field, "omega_max");

    let bad = UnicyclePose::new(0.0, f64::NAN, 0.0);
    assert_eq!(Unicycle::new(bad, UnicycleLimits::NONE).unwrap_err().field, "y");
}

#[test]
fn non_finite_inputs_do_not_poison_the_state() {
    let limits = UnicycleLimits::new(Some(1.0), Some(2.0)).unwrap();
    let p0 = UnicyclePose::new(0.0, 0.0, 1.0);
    let mut u = Unicycle::new(p0, limits).unwrap();
    for (v, w) in [(f64::NAN, 0.5), (0.5, f64::NAN), (f64::INFINITY, 0.0), (0.1, f64::NEG_INFINITY)] {
        let a = u.step(v, w, DT);
        assert!(a.rejected, "({v}, {w}) must be rejected");
        assert_eq!((a.v, a.omega), (0.0, 0.0));
        assert!(!a.v_clipped && !a.omega_clipped, "a rejected command is not a clipped one");
        assert_eq!(u.pose(), p0, "a rejected command must not move the robot");
    }
    // A bad period moves nothing either.
    for dt in [f64::NAN, f64::INFINITY, -1e-3, 0.0] {
        u.step(0.5, 0.5, dt);
        assert_eq!(u.pose(), p0);
    }
    // And the robot still works afterwards.
    let a = u.step(0.5, 0.5, DT);
    assert!(!a.rejected);
    let err = pose_error(u.pose(), closed_form(p0, 0.5, 0.5, DT));
    assert!(err < 1e-12);
    assert!(u.set_pose(UnicyclePose::new(f64::NAN, 0.0, 0.0)).is_err());
    assert!(u.pose().x.is_finite());
}

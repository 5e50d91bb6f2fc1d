//! The unicycle laws checked against their definitions (docs/control.md, Unicycle tracking with
//! collision avoidance; Formation and leader–follower): the avoidance gradient and Hessian
//! against finite differences, the sign of the tracking law against the Lyapunov derivative, the
//! angle handling, Assumptions 1–3, the reference signals, the configs.

use cohort_agents::reference::{Path, PointPath, Signal};
use cohort_agents::unicycle::formation::slot;
use cohort_agents::unicycle::law::{deadlock_weight, singular_shift};
use cohort_agents::unicycle::{
    Avoidance, FormationConfig, FormationController, LawSpec, StaticObstacle, TrackingConfig, TrackingController, TrackingLaw,
};
use nalgebra::{Vector2, Vector3};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// SplitMix64: a fixed, dependency-free stream, so every run samples the same states.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// `(α, β) = (1.4, 0.7)`: an elongated region, so a swapped axis shows.
fn region() -> Avoidance {
    Avoidance::new(4.0, 2.0, 1.4, 0.7).unwrap()
}

/// Points around `o` at shaped distances inside `r`, across the band, and beyond `R`, with
/// extra samples hugging both radii.
fn sample_points(rng: &mut Rng, a: &Avoidance, o: Vector2<f64>, n: usize) -> Vec<Vector2<f64>> {
    let (r, big_r) = (a.avoidance_radius(), a.detection_radius());
    let radii = [0.3 * r, 0.99 * r, 1.001 * r, 1.01 * r, 0.999 * big_r, 1.001 * big_r, 1.5 * big_r];
    (0..n)
        .map(|k| {
            let d = if k < radii.len() * 8 { radii[k % radii.len()] } else { rng.range(0.2 * r, 1.3 * big_r) };
            // A point at shaped distance d: undo the (α, β) scaling of a unit direction.
            let phi = rng.range(0.0, TAU);
            let unit_shaped = Vector2::new(phi.cos(), phi.sin()) * d;
            let probe = o + Vector2::new(unit_shaped.x, unit_shaped.y);
            let q = a.distance_sq(probe, o).sqrt();
            o + (probe - o) * (d / q)
        })
        .collect()
}

/// A step for central differences that keeps the stencil on one side of the barrier `r`.
fn step_for(a: &Avoidance, p: Vector2<f64>, o: Vector2<f64>) -> f64 {
    let gap = (a.distance_sq(p, o).sqrt() - a.avoidance_radius()).abs();
    1e-5 * gap.min(1.0)
}

#[test]
fn gradient_matches_central_differences() {
    let a = region();
    let o = Vector2::new(5.0, 10.0);
    let mut rng = Rng(7);
    let mut in_band = 0;
    for p in sample_points(&mut rng, &a, o, 2000) {
        let h = step_for(&a, p, o);
        let fd = Vector2::new(
            (a.value(p + Vector2::x() * h, o) - a.value(p - Vector2::x() * h, o)) / (2.0 * h),
            (a.value(p + Vector2::y() * h, o) - a.value(p - Vector2::y() * h, o)) / (2.0 * h),
        );
        let g = a.gradient(p, o);
        assert!((g - fd).norm() <= 1e-6 * (1.0 + g.norm()), "at {p:?}: gradient {g:?}, differences {fd:?}");
        if a.detects(p, o) {
            in_band += 1;
            // The push −∇V_a points away from the obstacle in the shaped metric.
            assert!(-g.dot(&(p - o)) > 0.0);
        } else {
            assert_eq!(g, Vector2::zeros());
            assert_eq!(a.value(p, o), 0.0);
        }
    }
    assert!(in_band > 500, "too few samples in the band: {in_band}");
}

#[test]
fn hessian_matches_gradient_differences() {
    let a = region();
    let o = Vector2::new(-1.0, 2.0);
    let mut rng = Rng(11);
    for p in sample_points(&mut rng, &a, o, 1000) {
        let h = step_for(&a, p, o);
        let hx = (a.gradient(p + Vector2::x() * h, o) - a.gradient(p - Vector2::x() * h, o)) / (2.0 * h);
        let hy = (a.gradient(p + Vector2::y() * h, o) - a.gradient(p - Vector2::y() * h, o)) / (2.0 * h);
        let hess = a.hessian(p, o);
        let scale = 1.0 + hess.norm();
        assert!(
            (hess.column(0) - hx).norm() <= 1e-5 * scale && (hess.column(1) - hy).norm() <= 1e-5 * scale,
            "at {p:?}: {hess:?} vs {hx:?} {hy:?}"
        );
        assert!((hess[(0, 1)] - hess[(1, 0)]).abs() <= 1e-12 * scale);
    }
}

#[test]
fn value_is_the_shaped_distance_function_of_5_5_and_5_6() {
    let a = region();
    let o = Vector2::new(5.0, 10.0);
    let (big_r, r, alpha, beta) = (4.0f64, 2.0f64, 1.4f64, 0.7f64);
    let mut rng = Rng(5);
    for p in sample_points(&mut rng, &a, o, 500) {
        let d2 = ((p.x - o.x) / alpha).powi(2) + ((p.y - o.y) / beta).powi(2);
        let expected = ((d2 - big_r * big_r) / (d2 - r * r)).min(0.0).powi(2);
        let expected = if d2 < r * r { 0.0 } else { expected };
        assert!((a.value(p, o) - expected).abs() <= 1e-12 * (1.0 + expected), "at {p:?}");
        assert_eq!(a.detects(p, o), d2 > r * r && d2 < big_r * big_r);
    }
}

#[test]
fn barrier_grows_without_bound_towards_the_avoidance_radius() {
    let a = Avoidance::new(4.0, 2.0, 1.0, 1.0).unwrap();
    let o = Vector2::zeros();
    let values: Vec<f64> = [3.99, 3.5, 3.0, 2.5, 2.1, 2.01, 2.001].iter().map(|d| a.value(Vector2::new(*d, 0.0), o)).collect();
    assert!(values.windows(2).all(|w| w[1] > w[0]), "{values:?}");
    assert!(values[values.len() - 1] > 1e5);
    assert!(Avoidance::new(2.0, 2.0, 1.0, 1.0).is_err());
}

fn bare_law(k: f64, k_theta: f64) -> TrackingLaw {
    TrackingLaw::new(LawSpec::with_gains(k, k_theta), vec![], None).unwrap()
}

#[test]
fn tracking_speed_never_increases_the_lyapunov_function() {
    // V = ½|e|², static reference, no obstacles: V̇ = e·(v cos θ, v sin θ) must be ≤ 0.
    let mut rng = Rng(3);
    let mut law = bare_law(2.0, 3.0);
    let mut strictly = 0;
    for k in 0..20_000 {
        let reference = Vector2::new(rng.range(-10.0, 10.0), rng.range(-10.0, 10.0));
        let pose = Vector3::new(rng.range(-10.0, 10.0), rng.range(-10.0, 10.0), rng.range(-20.0, 20.0));
        law.reset();
        let c = law.command(k as f64, pose, reference, Vector2::zeros(), &[]);
        let e = pose.xy() - reference;
        let heading = Vector2::new(pose.z.cos(), pose.z.sin());
        let v_dot = e.dot(&(heading * c.v));
        assert!(v_dot <= 1e-12 * e.norm_squared(), "V̇ = {v_dot} > 0 at pose {pose:?}, reference {reference:?}");
        // The misprinted sign of (5.16), v = −K cos e_θ D, would drive away wherever it matters.
        if e.dot(&heading).abs() > 0.1 * e.norm() {
            strictly += 1;
            assert!(v_dot < 0.0 && e.dot(&(heading * -c.v)) > 0.0);
        }
    }
    assert!(strictly > 15_000);
}

#[test]
fn heading_error_is_wrapped() {
    let reference = Vector2::new(0.0, 0.0);
    // E points along +x, so θ_d = atan2(−0, −1) = π: the branch cut of atan2.
    let below_cut = Vector3::new(1.0, 1e-9, PI - 0.02);
    let above_cut = Vector3::new(1.0, -1e-9, -PI + 0.02);
    for pose in [below_cut, above_cut] {
        let mut base = bare_law(2.0, 3.0);
        let c0 = base.command(0.0, pose, reference, Vector2::zeros(), &[]);
        let e_theta = base.trace().e_theta;
        assert!(e_theta.abs() < 0.021 && e_theta.abs() > 0.019, "e_θ = {e_theta}");
        assert!(c0.v > 0.0 && (c0.omega + 3.0 * e_theta).abs() < 1e-12);
        // The plant keeps θ unwrapped: any number of turns must command the same.
        for turns in [-7.0, -1.0, 1.0, 50.0] {
            let mut law = bare_law(2.0, 3.0);
            let c = law.command(0.0, pose + Vector3::new(0.0, 0.0, turns * TAU), reference, Vector2::zeros(), &[]);
            assert!((c.v - c0.v).abs() < 1e-9 && (c.omega - c0.omega).abs() < 1e-9, "{turns} turns: {c:?} vs {c0:?}");
        }
    }
}

#[test]
fn assumption_1_perturbs_only_near_half_pi() {
    let spec = LawSpec::with_gains(2.0, 3.0);
    let (band, eps) = (spec.singular_band, spec.singular_eps);
    let reference: Vector2<f64> = Vector2::new(3.0, -1.0);
    let position: Vector2<f64> = Vector2::new(0.5, 2.0);
    let e = position - reference;
    let theta_d = (-e.y).atan2(-e.x);
    let mut hits = 0;
    for k in 0..=4000 {
        let e_theta = -PI + TAU * k as f64 / 4000.0 + 1e-7;
        let near = ((e_theta.abs() - FRAC_PI_2).abs()) < band;
        let mut law = TrackingLaw::new(spec, vec![], None).unwrap();
        law.command(0.0, Vector3::new(position.x, position.y, theta_d + e_theta), reference, Vector2::zeros(), &[]);
        let tr = *law.trace();
        assert_eq!(tr.perturbed, near, "e_θ = {e_theta}");
        assert_eq!(singular_shift(e_theta, band, eps) != 0.0, near);
        if near {
            hits += 1;
            assert!(((tr.theta_d - theta_d).abs() - eps).abs() < 1e-9);
            // Moved away from ±π/2, on the side it was: cos e_θ keeps its sign, and grows.
            assert!(tr.e_theta.cos() * e_theta.cos() >= 0.0 && tr.e_theta.cos().abs() > (eps - band).sin());
        } else {
            assert!((tr.theta_d - theta_d).abs() < 1e-12);
        }
    }
    assert!(hits > 100);
}

#[test]
fn theta_d_rate_estimate_matches_the_derivative_of_theta_d() {
    // Straight-line motion of the robot and a neighbour, a circling reference, a static obstacle:
    // the velocity differences are then exact and (5.15) must equal dθ_d/dt.
    let mut spec = LawSpec::with_gains(2.0, 3.0);
    spec.deadlock_turn = 0.0;
    spec.singular_band = 0.0;
    spec.theta_d_dot_max = 1e9;
    let obstacle = StaticObstacle { centre: Vector2::new(0.8, 1.8), region: Avoidance::new(2.0, 0.6, 1.2, 0.9).unwrap() };
    let neighbour_region = Avoidance::new(2.0, 0.5, 1.0, 1.0).unwrap();
    let mut law = TrackingLaw::new(spec, vec![obstacle], Some(neighbour_region)).unwrap();
    let path: PointPath =
        Path([Signal::constant(2.0).with_wave(1.5, 0.8, 0.3 + FRAC_PI_2), Signal::constant(1.0).with_wave(1.5, 0.8, 0.3)]);
    let h = 1e-5;
    let (mut thetas, mut rates, mut near_obstacle, mut near_neighbour) = (vec![], vec![], 0, 0);
    for k in 0..200_000 {
        let t = k as f64 * h;
        let p = Vector2::new(-1.0, 0.5) + Vector2::new(0.6, 0.35) * t;
        let n = Vector2::new(2.5, 1.0) + Vector2::new(-0.4, 0.2) * t;
        let s = path.at(t);
        law.command(t, Vector3::new(p.x, p.y, 0.3), s.position, s.velocity, &[n]);
        thetas.push(law.trace().theta_d);
        rates.push(law.trace().theta_d_dot);
        near_obstacle += obstacle.region.detects(p, obstacle.centre) as usize;
        near_neighbour += neighbour_region.detects(p, n) as usize;
    }
    assert!(near_obstacle > 30_000 && near_neighbour > 30_000, "both regions must be crossed: {near_obstacle}, {near_neighbour}");
    for k in (1..thetas.len() - 1).step_by(97) {
        let fd = (thetas[k + 1] - thetas[k - 1]).sin() / (2.0 * h);
        assert!((rates[k] - fd).abs() < 1e-4 * (1.0 + fd.abs()), "tick {k}: estimate {}, derivative {fd}", rates[k]);
    }
}

#[test]
fn head_on_tie_break_only_when_pull_and_push_oppose() {
    let e = Vector2::new(-1.0, 0.0);
    assert!((deadlock_weight(e, Vector2::new(0.5, 0.0), 0.3) - 1.0).abs() < 1e-12);
    assert!(deadlock_weight(e, Vector2::new(0.5, 0.5), 0.3) == 0.0);
    let a = 0.15f64;
    assert!((deadlock_weight(e, Vector2::new(a.cos(), a.sin()), 0.3) - 0.5).abs() < 1e-9);
    assert_eq!(deadlock_weight(e, Vector2::zeros(), 0.3), 0.0);
    // With the obstacle straight ahead and the reference behind it, the robot swerves left.
    let obstacle = StaticObstacle { centre: Vector2::new(0.0, 0.0), region: Avoidance::new(2.0, 1.0, 1.0, 1.0).unwrap() };
    let mut law = TrackingLaw::new(LawSpec::with_gains(2.0, 3.0), vec![obstacle], None).unwrap();
    law.command(0.0, Vector3::new(-1.5, 0.0, 0.0), Vector2::new(3.0, 0.0), Vector2::zeros(), &[]);
    assert!(law.trace().deadlock_weight > 0.99 && -law.trace().big_e.y > 0.0);
}

#[test]
fn assumption_2_freezes_the_reference_inside_detection_only() {
    let obstacle = StaticObstacle { centre: Vector2::new(0.0, 0.0), region: Avoidance::new(2.0, 1.0, 1.0, 1.0).unwrap() };
    let mut spec = LawSpec::with_gains(2.0, 3.0);
    spec.freeze_in_detection = true;
    let mut law = TrackingLaw::new(spec, vec![obstacle], None).unwrap();
    let pose = Vector3::new(1.5, 0.0, 0.0);
    law.command(0.0, pose, Vector2::new(5.0, 0.0), Vector2::new(1.0, 0.0), &[]);
    law.command(0.1, pose, Vector2::new(5.1, 0.0), Vector2::new(1.0, 0.0), &[]);
    assert!(law.trace().frozen && law.trace().reference == Vector2::new(5.0, 0.0));
    law.command(0.2, Vector3::new(2.5, 0.0, 0.0), Vector2::new(5.2, 0.0), Vector2::new(1.0, 0.0), &[]);
    assert!(!law.trace().frozen && law.trace().reference == Vector2::new(5.2, 0.0));
    // Off by default.
    let mut law = TrackingLaw::new(LawSpec::with_gains(2.0, 3.0), vec![obstacle], None).unwrap();
    law.command(0.0, pose, Vector2::new(5.0, 0.0), Vector2::zeros(), &[]);
    law.command(0.1, pose, Vector2::new(5.1, 0.0), Vector2::zeros(), &[]);
    assert!(law.trace().detecting && !law.trace().frozen && law.trace().reference == Vector2::new(5.1, 0.0));
}

#[test]
fn reference_derivatives_match_differences() {
    let signals = [
        Signal::constant(6.0).with_wave(6.0, PI / 30.0, FRAC_PI_2),
        Signal::line(-0.5, 0.3).with_wave(0.25, 0.2 * PI, 0.0).with_wave(-1.5, 3.0, 1.1),
        Signal::line(2.0, -0.7),
    ];
    let h = 1e-4;
    for s in &signals {
        for k in 0..50 {
            let t = -3.0 + 1.37 * k as f64;
            let (x, xd, xdd) = s.eval(t);
            let (xp, xdp, _) = s.eval(t + h);
            let (xm, xdm, _) = s.eval(t - h);
            assert!(((xp - xm) / (2.0 * h) - xd).abs() < 1e-7 * (1.0 + xd.abs()));
            assert!(((xdp - xdm) / (2.0 * h) - xdd).abs() < 1e-7 * (1.0 + xdd.abs()));
            assert!(((xp - 2.0 * x + xm) / (h * h) - xdd).abs() < 1e-4);
        }
    }
}

const S2_CONFIG: &str = r#"
reference = { x = { offset = 6.0, waves = [{ amp = 6.0, freq = 0.10471975511965977, phase = 1.5707963267948966 }] }, y = { offset = 6.0, waves = [{ amp = 6.0, freq = 0.10471975511965977 }] } }
law = { k = 20.0, k_theta = 10.0 }
obstacles = [{ centre = [5.0, 10.0], detection_radius = 4.0, avoidance_radius = 2.0 }]
"#;

#[test]
fn configs_reject_unknown_keys_and_name_bad_fields() {
    let config: TrackingConfig = toml::from_str(S2_CONFIG).unwrap();
    let c = TrackingController::new(&config).unwrap();
    assert!((c.path().position(0.0) - Vector2::new(12.0, 6.0)).norm() < 1e-12);
    assert_eq!(c.law().obstacles().len(), 1);
    assert!(toml::from_str::<TrackingConfig>(&format!("{S2_CONFIG}\nspeed = 1.0")).is_err());
    assert!(toml::from_str::<TrackingConfig>(&S2_CONFIG.replace("k_theta", "k_theta_typo")).is_err());
    let field = |text: &str| TrackingController::new(&toml::from_str::<TrackingConfig>(text).unwrap()).unwrap_err().field;
    assert_eq!(field(&S2_CONFIG.replace("k = 20.0", "k = -1.0")), "law.k");
    assert_eq!(field(&S2_CONFIG.replace("avoidance_radius = 2.0", "avoidance_radius = 5.0")), "obstacles[0].detection_radius");
    assert_eq!(
        field(&format!("{S2_CONFIG}\nneighbours = {{ detection_radius = 2.0, avoidance_radius = 1.0, alpha = 0.0 }}")),
        "neighbours.alpha"
    );
    assert_eq!(field(&S2_CONFIG.replace("offset = 6.0, waves", "offset = nan, waves")), "reference.x.offset");

    let leader: FormationConfig = toml::from_str("anchor = \"leader\"\noffset = [0.0, 2.0]\nlaw = { k = 20.0, k_theta = 10.0 }").unwrap();
    assert!(FormationController::new(&leader).is_ok());
    let tangent = "anchor = { path = { reference = { x = { rate = 0.5 } }, tangent_heading = true } }\noffset = [-1.0, 0.5]\nlaw = { k = 20.0, k_theta = 10.0 }";
    let config: FormationConfig = toml::from_str(tangent).unwrap();
    assert!(FormationController::new(&config).is_ok());
    let both = tangent.replace("x = { rate = 0.5 }", "x = { rate = 0.5 }, psi = { offset = 1.0 }");
    let err = FormationController::new(&toml::from_str::<FormationConfig>(&both).unwrap()).unwrap_err();
    assert_eq!(err.field, "anchor.path.reference.psi");
    assert!(toml::from_str::<FormationConfig>(&tangent.replace("tangent_heading", "tangent")).is_err());
}

#[test]
fn formation_slot_turns_with_the_heading() {
    // The anchor runs along y = x; the slot 1 m behind and 0.5 m left turns with it.
    let text = "anchor = { path = { reference = { x = { rate = 0.5 }, y = { rate = 0.5 } }, tangent_heading = true } }\noffset = [-1.0, 0.5]\nlaw = { k = 20.0, k_theta = 10.0 }";
    let mut f = FormationController::new(&toml::from_str::<FormationConfig>(text).unwrap()).unwrap();
    f.step(4.0, Vector3::new(0.0, 0.0, 0.0), &[], None);
    let expected = slot(Vector2::new(2.0, 2.0), PI / 4.0, Vector2::new(-1.0, 0.5));
    assert!((f.trace().reference - expected).norm() < 1e-12 && (f.heading() - PI / 4.0).abs() < 1e-12);
    assert!((expected - Vector2::new(2.0 - 1.5 / 2f64.sqrt(), 2.0 - 0.5 / 2f64.sqrt())).norm() < 1e-12);
    // A leader never heard: stand still.
    let leader = "anchor = \"leader\"\noffset = [0.0, 2.0]\nlaw = { k = 20.0, k_theta = 10.0 }";
    let mut f = FormationController::new(&toml::from_str::<FormationConfig>(leader).unwrap()).unwrap();
    assert_eq!(f.step(0.0, Vector3::new(1.0, 1.0, 0.0), &[], None).values(), [0.0, 0.0]);
}

#[test]
fn formation_feeds_the_slot_and_its_velocity() {
    // A leader gliding and turning at constant rates: differences of its poses are exact, so
    // the follower must command exactly what the law commands on the analytic slot.
    let region = Avoidance::new(1.0, 0.5, 1.0, 1.0).unwrap();
    let text = "anchor = \"leader\"\noffset = [-1.0, 2.0]\nlaw = { k = 5.0, k_theta = 4.0 }\nneighbours = { detection_radius = 1.0, avoidance_radius = 0.5 }";
    let mut follower = FormationController::new(&toml::from_str::<FormationConfig>(text).unwrap()).unwrap();
    let mut law = TrackingLaw::new(LawSpec::with_gains(5.0, 4.0), vec![], Some(region)).unwrap();
    let offset = Vector2::new(-1.0, 2.0);
    let (a, b, c) = (Vector2::new(1.0, -2.0), Vector2::new(0.4, 0.3), 0.5);
    for k in 0..400 {
        let t = k as f64 * 1e-2;
        let leader = a + b * t;
        let heading = 0.2 + c * t;
        let slot_now = slot(leader, heading, offset);
        let arm = slot_now - leader;
        let slot_velocity = b + Vector2::new(-arm.y, arm.x) * c;
        let pose = Vector3::new(-0.5 + 0.3 * t, 0.2 * t, 0.1 + 0.2 * t);
        let cf = follower.step(t, pose, &[leader], Some(Vector3::new(leader.x, leader.y, heading)));
        let cl = law.command(t, pose, slot_now, if k == 0 { Vector2::zeros() } else { slot_velocity }, &[leader]);
        assert!((follower.trace().reference - slot_now).norm() < 1e-12);
        assert!((cf.v - cl.v).abs() < 1e-9 && (cf.omega - cl.omega).abs() < 1e-9, "t = {t}: {cf:?} vs {cl:?}");
    }
}

#[test]
fn non_finite_inputs_command_standstill() {
    let mut law = bare_law(2.0, 3.0);
    let c = law.command(0.0, Vector3::new(f64::NAN, 0.0, 0.0), Vector2::zeros(), Vector2::zeros(), &[]);
    assert_eq!(c.values(), [0.0, 0.0]);
    let region = Avoidance::new(2.0, 1.0, 1.0, 1.0).unwrap();
    let mut law = TrackingLaw::new(LawSpec::with_gains(2.0, 3.0), vec![], Some(region)).unwrap();
    let c = law.command(
        0.0,
        Vector3::new(0.0, 0.0, 0.0),
        Vector2::new(3.0, 0.0),
        Vector2::zeros(),
        &[Vector2::new(f64::NAN, 1.0), Vector2::new(1.5, 0.0)],
    );
    assert!(c.v.is_finite() && c.omega.is_finite());
}

/// Counts this thread's allocations, to check that a tick allocates nothing.
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn ticks_do_not_allocate() {
    let config: TrackingConfig =
        toml::from_str(&format!("{S2_CONFIG}\nneighbours = {{ detection_radius = 2.0, avoidance_radius = 1.0 }}")).unwrap();
    let mut tracking = TrackingController::new(&config).unwrap();
    let leader = "anchor = \"leader\"\noffset = [0.0, 2.0]\nlaw = { k = 20.0, k_theta = 10.0 }\nneighbours = { detection_radius = 1.0, avoidance_radius = 0.5 }";
    let mut follower = FormationController::new(&toml::from_str::<FormationConfig>(leader).unwrap()).unwrap();
    let neighbours = [Vector2::new(5.5, 7.0), Vector2::new(3.0, 9.0)];
    let before = ALLOCATIONS.with(|c| c.get());
    for k in 0..1000 {
        let t = k as f64 * 1e-3;
        let pose = Vector3::new(4.0 + t, 8.0, 0.2);
        tracking.step(t, pose, &neighbours);
        follower.step(t, pose, &neighbours, Some(Vector3::new(t, 0.0, 0.0)));
    }
    assert_eq!(ALLOCATIONS.with(|c| c.get()) - before, 0);
}

//! Force control (docs/control.md, Hybrid impedance force control; S9 in docs/scenarios.md, The
//! shipped cases): the low-pass filter, the configuration, the sign of the hybrid impedance law,
//! and the closed loop against the in-process 2R arm and wall.

use cohort_agents::force::{HybridImpedance, HybridImpedanceConfig, LowPass, Phase, StepError, TangentialReference};
use cohort_plant::arm2r::{coriolis, ee_jacobian, forward_kinematics, jdot_qdot, mass_matrix, Arm2r};
use cohort_plant::params::{ArmParams, LinkParams};
use cohort_plant::sensors::{NoiseConfig, Sensors};
use cohort_plant::wall::Wall;
use nalgebra::Vector2;

const T: f64 = 1e-3;
const F_D: f64 = 10.0;
/// S9 geometry: shoulder at the origin, wall at x = 0.6 m, EE starting 3 cm from it at y = 0.35.
const X_W: f64 = 0.6;
const START: [f64; 2] = [0.57, 0.35];

/// Elbow-positive inverse kinematics of the Table 1 arm (test set-up only).
fn ik(links: &LinkParams, p: Vector2<f64>) -> Vector2<f64> {
    let c2 = (p.norm_squared() - links.l_1.powi(2) - links.l_2.powi(2)) / (2.0 * links.l_1 * links.l_2);
    let q2 = c2.acos();
    let q1 = p.y.atan2(p.x) - (links.l_2 * q2.sin()).atan2(links.l_1 + links.l_2 * q2.cos());
    Vector2::new(q1, q2)
}

fn s9_config() -> HybridImpedanceConfig {
    HybridImpedanceConfig::s9([0.0, 0.0], TangentialReference::hold(START[1]))
}

// ---------------------------------------------------------------- filter

#[test]
fn filter_step_response_is_the_sampled_exponential() {
    let (fc, period) = (20.0, T);
    let mut f = LowPass::new(fc, period).unwrap();
    let w = std::f64::consts::TAU * fc;
    for k in 0..200 {
        let y = f.update(1.0);
        // Output k is the continuous filter's state at the end of the period holding sample k.
        let exact = 1.0 - (-w * (k + 1) as f64 * period).exp();
        assert!((y - exact).abs() < 1e-12, "tick {k}: {y} vs {exact}");
    }
    // One time constant after the step the output is 1 − 1/e: a wrong pole would miss this.
    let mut g = LowPass::new(fc, period).unwrap();
    let tau_ticks = (1.0 / (w * period)).round() as usize;
    let y = (0..tau_ticks).map(|_| g.update(1.0)).last().unwrap();
    assert!((y - (1.0 - (-(tau_ticks as f64) * w * period).exp())).abs() < 1e-12);
    assert!((y - (1.0 - (-1.0f64).exp())).abs() < 0.01, "{y}");
}

#[test]
fn filter_dc_gain_is_one_and_priming_skips_the_transient() {
    let mut f = LowPass::new(5.0, T).unwrap();
    let y = (0..20_000).map(|_| f.update(-7.5)).last().unwrap();
    assert!((y + 7.5).abs() < 1e-12, "{y}");
    let mut p = LowPass::new(5.0, T).unwrap().primed_by_first_sample();
    assert_eq!(p.update(-7.5), -7.5);
    assert_eq!(p.update(-7.5), -7.5);
}

#[test]
fn filter_keeps_its_state_on_a_non_finite_sample() {
    let mut f = LowPass::new(20.0, T).unwrap();
    let y = f.update(3.0);
    assert!(f.update(f64::NAN).is_nan());
    assert_eq!(f.output(), Some(y));
}

#[test]
fn filter_validation_names_the_field() {
    assert_eq!(LowPass::new(20.0, 0.0).unwrap_err().field, "period");
    assert_eq!(LowPass::new(20.0, f64::NAN).unwrap_err().field, "period");
    assert_eq!(LowPass::new(-1.0, T).unwrap_err().field, "cutoff_hz");
    assert_eq!(LowPass::new(f64::INFINITY, T).unwrap_err().field, "cutoff_hz");
    assert_eq!(LowPass::new(500.0, T).unwrap_err().field, "cutoff_hz", "at Nyquist");
    assert!(LowPass::new(499.0, T).is_ok());
}

// ---------------------------------------------------------------- configuration

#[test]
fn config_validation_names_the_field() {
    let field = |edit: &dyn Fn(&mut HybridImpedanceConfig)| {
        let mut c = s9_config();
        edit(&mut c);
        HybridImpedance::new(&c).unwrap_err().field
    };
    assert!(HybridImpedance::new(&s9_config()).is_ok());
    assert_eq!(field(&|c| c.period = -1e-3), "period");
    assert_eq!(field(&|c| c.f_d = 0.0), "f_d");
    assert_eq!(field(&|c| c.base[1] = f64::NAN), "base[1]");
    assert_eq!(field(&|c| c.normal = [0.0, 0.0]), "normal");
    assert_eq!(field(&|c| c.reference.amplitude = -0.1), "reference.amplitude");
    assert_eq!(field(&|c| c.gains.k_f = 0.0), "gains.k_f");
    assert_eq!(field(&|c| c.gains.k_d = f64::NAN), "gains.k_d");
    assert_eq!(field(&|c| c.gains.contact_threshold = F_D), "gains.contact_threshold");
    assert_eq!(field(&|c| c.gains.filter_cutoff_hz = 600.0), "gains.filter_cutoff_hz");
    assert_eq!(field(&|c| c.model.m_2 = Some(-1.0)), "model.m_2");
}

#[test]
fn config_reads_from_toml_and_rejects_unknown_keys() {
    let text = "period = 0.001\nf_d = 10.0\nbase = [0.0, 0.0]\nreference = { start = 0.35 }\n\
                [gains]\nk_f = 0.25\n[model]\nm_2 = 1.2\n";
    let c: HybridImpedanceConfig = toml::from_str(text).unwrap();
    assert_eq!(c.gains.k_f, 0.25);
    assert_eq!(c.gains.k_p, 400.0, "unnamed gains keep their defaults");
    assert_eq!(c.normal, [1.0, 0.0]);
    assert!(HybridImpedance::new(&c).is_ok());
    assert!(toml::from_str::<HybridImpedanceConfig>(&format!("{text}k_typo = 1.0\n")).is_err());
    assert!(toml::from_str::<HybridImpedanceConfig>("period = 0.001\nf_d = 10.0\nbase = [0.0, 0.0]\n").is_err(), "reference is required");
}

// ---------------------------------------------------------------- the law, open loop

/// The EE acceleration the true (Table 1, frictionless) arm gets from `tau` and the wall force.
fn ee_accel(q: Vector2<f64>, qd: Vector2<f64>, tau: Vector2<f64>, force: Vector2<f64>) -> Vector2<f64> {
    let l = LinkParams::default();
    let jac = ee_jacobian(&l, q);
    let qdd = mass_matrix(&l, q).try_inverse().unwrap() * (tau + jac.transpose() * force - coriolis(&l, q, qd));
    jac * qdd + jdot_qdot(&l, q, qd)
}

#[test]
fn below_f_d_the_law_pushes_into_the_wall_and_above_it_backs_off() {
    // EE 2 mm inside the wall at rest, on its tangential reference.
    let q = ik(&LinkParams::default(), Vector2::new(X_W + 0.002, START[1]));
    let qd = Vector2::zeros();
    let accel_for = |push: f64| {
        let mut c = HybridImpedance::new(&s9_config()).unwrap();
        let f = Vector2::new(-push, 0.0); // the wall pushes the EE towards −x
        let tau = c.step(0.0, q, qd, f).unwrap();
        assert_eq!(c.phase(), Phase::Contact, "a push above the threshold ends the approach");
        assert!((c.push_force() - push).abs() < 1e-12);
        (ee_accel(q, qd, tau, f), c.commanded_accel())
    };
    let (low, u_low) = accel_for(5.0);
    assert!(low.x > 0.5 && u_low.x > 0.5, "F_E below F_d must accelerate into the wall: {low:?}");
    assert!((low - u_low).norm() < 1e-9, "with the exact model ẍ = u (the −Jᵀ F_E sign)");
    let (high, _) = accel_for(15.0);
    assert!(high.x < -0.5, "F_E above F_d must back off: {high:?}");
    let (eq, _) = accel_for(F_D);
    assert!(eq.norm() < 1e-9, "F_E = F_d at rest on the reference is an equilibrium: {eq:?}");
}

#[test]
fn before_contact_the_arm_approaches_the_wall_slowly() {
    let q = ik(&LinkParams::default(), Vector2::new(START[0], START[1]));
    let mut c = HybridImpedance::new(&s9_config()).unwrap();
    let tau = c.step(0.0, q, Vector2::zeros(), Vector2::zeros()).unwrap();
    assert_eq!(c.phase(), Phase::Approach);
    let a = ee_accel(q, Vector2::zeros(), tau, Vector2::zeros());
    assert!(a.x > 0.0 && a.y.abs() < 1e-9, "{a:?}");
    // At the approach speed the normal command vanishes: the speed is regulated, not the force.
    let speed = s9_config().gains.approach_speed;
    let qd = ee_jacobian(&LinkParams::default(), q).try_inverse().unwrap() * Vector2::new(speed, 0.0);
    c.step(0.001, q, qd, Vector2::zeros()).unwrap();
    assert!(c.commanded_accel().x.abs() < 1e-9, "{:?}", c.commanded_accel());
}

#[test]
fn non_finite_or_singular_inputs_give_an_error_and_leave_the_state_alone() {
    let q = ik(&LinkParams::default(), Vector2::new(X_W, START[1]));
    let mut c = HybridImpedance::new(&s9_config()).unwrap();
    c.step(0.0, q, Vector2::zeros(), Vector2::new(-0.5, 0.0)).unwrap();
    let before = c.filtered_force();
    let z = Vector2::zeros();
    assert_eq!(c.step(f64::NAN, q, z, z), Err(StepError::NonFinite { input: "t" }));
    assert_eq!(c.step(0.0, Vector2::new(q.x, f64::INFINITY), z, z), Err(StepError::NonFinite { input: "q[1]" }));
    assert_eq!(c.step(0.0, q, Vector2::new(f64::NAN, 0.0), z), Err(StepError::NonFinite { input: "qd[0]" }));
    assert_eq!(c.step(0.0, q, z, Vector2::new(-20.0, f64::NAN)), Err(StepError::NonFinite { input: "force[1]" }));
    assert!(matches!(c.step(0.0, Vector2::new(0.3, 0.0), z, z), Err(StepError::Singular { .. })));
    assert_eq!(c.filtered_force(), before);
    assert_eq!(c.phase(), Phase::Approach, "the rejected 20 N sample must not end the approach");
}

// ---------------------------------------------------------------- closed loop (S9)

struct Record {
    first_touch: Option<f64>,
    contact_time: Option<f64>,
    /// Ticks after the first touch at which the wall force was zero.
    lost_ticks: usize,
    peak_force: f64,
    /// Over the steady-state window (the last 2 s): mean of f − F_d, max and RMS of |f − F_d|,
    /// max tangential position error.
    ss_mean_err: f64,
    ss_max_err: f64,
    ss_rms_err: f64,
    ss_track_err: f64,
    /// RMS tick-to-tick change of the torque over the steady-state window, N·m.
    ss_tau_jitter: f64,
}

/// Lock-step S9: at tick k read state k (the plant's force from its last step), compute the
/// command, and apply it over the period after next (zero torque during the first period).
fn simulate(cfg: &HybridImpedanceConfig, plant: ArmParams, noise: NoiseConfig, duration: f64) -> Record {
    let q0 = ik(&plant.links, Vector2::new(START[0], START[1]));
    let mut arm = Arm2r::new(plant, Vector2::zeros(), q0, Vector2::zeros()).unwrap().with_wall(Some(Wall::at(X_W).unwrap()));
    let mut ctrl = HybridImpedance::new(cfg).unwrap();
    let mut sensors = Sensors::new(noise, 0);
    let n = (duration / T).round() as usize;
    let ss_from = n - (2.0 / T).round() as usize;
    let mut force = arm.contact_force();
    let mut pending = Vector2::zeros();
    let mut last_tau = Vector2::zeros();
    let (mut first_touch, mut lost_ticks, mut peak) = (None, 0, 0.0f64);
    let (mut sum_err, mut max_err, mut sq_err, mut track, mut sq_jit) = (0.0, 0.0f64, 0.0, 0.0f64, 0.0);
    for k in 0..n {
        let t = k as f64 * T;
        let push = -force.x;
        if first_touch.is_none() && push > 0.0 {
            first_touch = Some(t);
        }
        if first_touch.is_some() {
            peak = peak.max(push);
            lost_ticks += (push <= 0.0) as usize;
        }
        let obs = sensors.observe_arm(arm.q(), arm.qd(), force);
        let tau = ctrl.step(t, obs.q, obs.qd, obs.contact_force).expect("controller tick");
        if k >= ss_from {
            sum_err += push - F_D;
            let err = (push - F_D).abs();
            max_err = max_err.max(err);
            sq_err += err * err;
            let s_d = cfg.reference.at(t).0;
            track = track.max((forward_kinematics(&plant.links, Vector2::zeros(), arm.q()).ee.y - s_d).abs());
            sq_jit += (tau - last_tau).norm_squared();
        }
        last_tau = tau;
        force = arm.step(pending, T).contact_force;
        pending = tau;
    }
    let m = (n - ss_from) as f64;
    Record {
        first_touch,
        contact_time: ctrl.contact_time(),
        lost_ticks,
        peak_force: peak,
        ss_mean_err: sum_err / m,
        ss_max_err: max_err,
        ss_rms_err: (sq_err / m).sqrt(),
        ss_track_err: track,
        ss_tau_jitter: (sq_jit / m).sqrt(),
    }
}

fn report(name: &str, r: &Record) {
    println!(
        "{name}: first touch {:?} s, force control from {:?} s, peak {:.3} N (overshoot {:.2} %), \
         steady state (last 2 s) mean f − F_d {:+.4} N, max |f − F_d| {:.4} N ({:.3} %), RMS {:.4} N, tangential error {:.2e} m, \
         torque jitter {:.4} N·m",
        r.first_touch,
        r.contact_time,
        r.peak_force,
        100.0 * (r.peak_force - F_D).max(0.0) / F_D,
        r.ss_mean_err,
        r.ss_max_err,
        100.0 * r.ss_max_err / F_D,
        r.ss_rms_err,
        r.ss_track_err,
        r.ss_tau_jitter
    );
}

fn assert_s9(name: &str, r: &Record) {
    report(name, r);
    let touch = r.first_touch.expect("the arm must reach the wall");
    assert!(touch > 0.3 && touch < 2.0, "{name}: first touch at {touch} s");
    assert_eq!(r.lost_ticks, 0, "{name}: contact lost after the first touch");
    assert!(r.ss_max_err < 0.02 * F_D, "{name}: steady-state error {} N", r.ss_max_err);
    assert!(r.peak_force < 1.5 * F_D, "{name}: peak force {} N", r.peak_force);
}

#[test]
fn s9_holds_ten_newtons_on_the_wall() {
    let r = simulate(&s9_config(), ArmParams::default(), NoiseConfig::default(), 6.0);
    assert_s9("S9", &r);
    assert!(r.ss_track_err < 1e-4, "tangential position drifts: {} m", r.ss_track_err);
    assert!(r.contact_time.unwrap() >= r.first_touch.unwrap(), "force control starts at or after the touch");
}

#[test]
fn s9_slides_along_the_wall_keeping_the_force() {
    // The reference moves ±5 cm along the wall at 0.2 Hz; with the exact model the directions
    // decouple, so the force is as good as when holding still.
    let mut cfg = s9_config();
    cfg.reference = TangentialReference { start: START[1], speed: 0.0, amplitude: 0.05, frequency_hz: 0.2 };
    let r = simulate(&cfg, ArmParams::default(), NoiseConfig::default(), 6.0);
    assert_s9("S9 sliding", &r);
    assert!(r.ss_track_err < 1e-4, "tangential tracking error {} m", r.ss_track_err);
}

#[test]
fn s9_with_a_wrong_model_while_moving_slowly() {
    // The controller believes Table 1; the plant's link 2 is 20 % heavier and its joints have
    // viscous friction it does not know of. The reference moves along the wall at 2 cm/s.
    let mut plant = ArmParams::default();
    plant.links.m_2 *= 1.2;
    plant.links.i_2 *= 1.2;
    plant.friction = [0.05, 0.05];
    let mut cfg = s9_config();
    cfg.reference.speed = 0.02;
    let r = simulate(&cfg, plant, NoiseConfig::default(), 6.0);
    assert_s9("S9 wrong model, 2 cm/s", &r);
    assert!(r.ss_track_err < 1e-3, "tangential tracking error {} m", r.ss_track_err);
}

#[test]
fn s9_with_force_noise_the_low_pass_filter_pays() {
    // 0.5 N per component per sample: pessimistic for a Net F/T, enough to see the difference.
    let noise = NoiseConfig { force: 0.5, seed: 9, ..NoiseConfig::default() };
    let filtered = simulate(&s9_config(), ArmParams::default(), noise, 6.0);
    let mut raw_cfg = s9_config();
    raw_cfg.gains.filter_cutoff_hz = 450.0; // pole 0.06: practically no filtering
    let raw = simulate(&raw_cfg, ArmParams::default(), noise, 6.0);
    report("S9 noisy, 20 Hz filter", &filtered);
    report("S9 noisy, 450 Hz filter", &raw);
    assert_eq!(filtered.lost_ticks, 0, "contact lost under noise");
    assert!(filtered.ss_mean_err.abs() < 0.02 * F_D, "mean force error {} N", filtered.ss_mean_err);
    assert!(filtered.ss_rms_err < 0.7 * raw.ss_rms_err, "the filter must reduce the force ripple");
    assert!(filtered.ss_tau_jitter < 0.3 * raw.ss_tau_jitter, "the filter must smooth the torque");
    // Unfiltered, noise alone crosses the 1 N threshold long before the wall is reached.
    assert!(filtered.contact_time.unwrap() >= filtered.first_touch.unwrap(), "filtered: no false contact");
    assert!(raw.contact_time.unwrap() < raw.first_touch.unwrap() - 0.5, "raw: the approach ends on noise");
}

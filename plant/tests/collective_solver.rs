//! The O(N) pin solve against a dense KKT solve of the same equations, and mirror symmetry of
//! the closed chain.

mod common;

use cohort_plant::collective::{Collective, CollectiveConfig, CollectiveState};
use cohort_plant::geometry::{perp, rotation};
use cohort_plant::wmm::{dynamics, friction_torque, WmmState};
use common::{ring, shake, two_robot_bar, Rng};
use nalgebra::{DMatrix, DVector, Vector4};

/// Solves `[H 0 −Jᵀ; 0 M_o Gᵀ; J −G 0] [z̈; ẍ_o; F] = [τ−h−Dż; 0; −J̇ż − ψ̇² R a]` densely.
fn dense_solve(c: &Collective, torques: &[Vector4<f64>]) -> (Vec<Vector4<f64>>, Vec<[f64; 2]>, [f64; 3]) {
    let cfg = c.config();
    let st = c.state();
    let n = cfg.agents.len();
    let pl = cfg.payload.as_ref().unwrap();
    let payload = st.payload.unwrap();
    let dim = 4 * n + 3 + 2 * n;
    let (f0, c0) = (4 * n + 3, 4 * n);
    let mut k = DMatrix::<f64>::zeros(dim, dim);
    let mut rhs = DVector::<f64>::zeros(dim);
    k[(c0, c0)] = pl.mass;
    k[(c0 + 1, c0 + 1)] = pl.mass;
    k[(c0 + 2, c0 + 2)] = pl.inertia;
    #[allow(clippy::needless_range_loop)] // i indexes four parallel tables and the matrix blocks
    for i in 0..n {
        let p = &cfg.agents[i];
        let a = &st.agents[i];
        let d = dynamics(p, &a.q, &a.zd);
        let lever = rotation(payload.pose.z) * pl.grasp[i];
        let lp = perp(lever);
        let (zr, fr) = (4 * i, f0 + 2 * i);
        for r in 0..4 {
            for col in 0..4 {
                k[(zr + r, zr + col)] = d.mass[(r, col)];
            }
            for col in 0..2 {
                k[(zr + r, fr + col)] = -d.jacobian[(col, r)];
                k[(fr + col, zr + r)] = d.jacobian[(col, r)];
            }
            rhs[zr + r] = torques[i][r] - d.bias[r] - friction_torque(p, &a.zd)[r];
        }
        // Payload rows: M_o ẍ_o + Σ Gᵀ F = 0 ; pin rows: J z̈ − G ẍ_o = −J̇ż − ψ̇² R a.
        let g = [[1.0, 0.0, lp.x], [0.0, 1.0, lp.y]];
        for r in 0..2 {
            for col in 0..3 {
                k[(fr + r, c0 + col)] = -g[r][col];
                k[(c0 + col, fr + r)] = g[r][col];
            }
            rhs[fr + r] = -d.jdot_zd[r] - payload.velocity.z.powi(2) * lever[r];
        }
    }
    let x = k.lu().solve(&rhs).expect("dense KKT solvable");
    let zdd = (0..n).map(|i| Vector4::new(x[4 * i], x[4 * i + 1], x[4 * i + 2], x[4 * i + 3])).collect();
    let forces = (0..n).map(|i| [x[f0 + 2 * i], x[f0 + 2 * i + 1]]).collect();
    (zdd, forces, [x[c0], x[c0 + 1], x[c0 + 2]])
}

#[test]
fn linear_time_solve_matches_dense_kkt() {
    let mut rng = Rng::new(5);
    for n in 1..=16 {
        for trial in 0..3 {
            let (mut config, mut state) = ring(n, rng.uniform(-1.0, 1.0));
            for p in config.agents.iter_mut() {
                p.friction = [0.01, 0.02, 0.03, 0.04];
            }
            shake(&mut state, &mut rng, 2.0);
            let mut c = Collective::new(config, state).unwrap();
            let torques: Vec<_> = (0..n).map(|_| rng.vec4(3.0)).collect();
            let (zdd, forces, acc) = c.accelerations(&torques).unwrap();
            let (zdd_d, forces_d, acc_d) = dense_solve(&c, &torques);
            let scale = zdd_d.iter().map(|v| v.amax()).fold(1.0, f64::max);
            let fscale = forces_d.iter().map(|f| f[0].abs().max(f[1].abs())).fold(1.0, f64::max);
            for i in 0..n {
                assert!((zdd[i] - zdd_d[i]).amax() < 1e-9 * scale, "N={n} trial {trial} agent {i}: zdd {} vs {}", zdd[i], zdd_d[i]);
                assert!((forces[i].x - forces_d[i][0]).abs() < 1e-9 * fscale);
                assert!((forces[i].y - forces_d[i][1]).abs() < 1e-9 * fscale);
            }
            let acc = acc.unwrap();
            for k in 0..3 {
                assert!((acc[k] - acc_d[k]).abs() < 1e-9 * scale, "N={n}: payload acc {acc} vs {acc_d:?}");
            }
        }
    }
}

/// Mirror about the x axis: y → −y, φ → −φ, arm angles negated, right and left wheels swapped.
fn mirror(s: &WmmState) -> WmmState {
    let q = &s.q;
    let zd = &s.zd;
    WmmState {
        q: nalgebra::SVector::<f64, 7>::from([q[0], -q[1], -q[2], q[4], q[3], -q[5], -q[6]]),
        zd: Vector4::new(zd[1], zd[0], -zd[2], -zd[3]),
    }
}

fn mirror_torque(t: &Vector4<f64>) -> Vector4<f64> {
    Vector4::new(t[1], t[0], -t[2], -t[3])
}

#[test]
fn mirrored_robots_with_mirrored_torques_stay_mirrored() {
    let (config, mut state) = two_robot_bar();
    let s0 = WmmState { zd: Vector4::new(1.0, 0.8, -0.1, 0.1), ..state.agents[0] };
    state.agents[0] = s0;
    state.agents[1] = mirror(&s0);
    let mut c = Collective::new(config, state).unwrap();
    let (th1_0, th2_0) = (c.state().agents[0].q[5], c.state().agents[0].q[6]);
    let mut worst: f64 = 0.0;
    for k in 0..8000 {
        let t = k as f64 * 1e-3;
        // Robot 0 backs away, weaving (differential wheel torque), pulling the bar (pushing it
        // is physically unstable and would amplify rounding); its arm is held by a PD law; robot 1 gets the mirror image of robot 0's torques.
        let a = &c.state().agents[0];
        let tau0 = Vector4::new(
            -0.1 * t.sin() + 0.05 * (2.0 * t).sin(),
            -0.1 * t.sin() - 0.05 * (2.0 * t).sin(),
            -5.0 * (a.q[5] - th1_0) - a.zd[2],
            -5.0 * (a.q[6] - th2_0) - a.zd[3],
        );
        c.step(&[tau0, mirror_torque(&tau0)]).unwrap();
        let st = c.state();
        let m = mirror(&st.agents[0]);
        worst = worst.max((m.q - st.agents[1].q).amax()).max((m.zd - st.agents[1].zd).amax());
        let p = st.payload.unwrap();
        worst = worst.max(p.pose.y.abs()).max(p.pose.z.abs());
    }
    let moved = c.state().agents[0].q[0].abs() + c.state().agents[0].q[2].abs();
    println!("mirror: base moved |x| + |φ| = {moved:.3}, worst asymmetry {worst:.3e}");
    assert!(moved > 0.05, "the robots must move for the test to mean anything");
    assert!(worst < 1e-9, "asymmetry {worst:e}");
}

#[test]
fn collective_rejects_bad_setups() {
    let (config, state) = two_robot_bar();
    // An EE 5 cm off its grasp point is a configuration error, not something to paper over.
    let mut bad = state.clone();
    bad.agents[0].q[6] += 0.1;
    let e = Collective::new(config.clone(), bad).unwrap_err().to_string();
    assert!(e.contains("agent 0") && e.contains("grasp point"), "{e}");
    let mut nan = state.clone();
    nan.agents[1].zd[2] = f64::NAN;
    assert!(Collective::new(config.clone(), nan).unwrap_err().to_string().contains("agent 1"));
    let mut cfg = config.clone();
    cfg.agents[1].r = 0.0;
    let e = Collective::new(cfg, state.clone()).unwrap_err().to_string();
    assert!(e.contains("agents[1].r"), "{e}");
    let mut cfg = config.clone();
    cfg.payload.as_mut().unwrap().mass = -2.0;
    assert!(Collective::new(cfg, state.clone()).unwrap_err().to_string().contains("payload.mass"));
    let mut cfg = CollectiveConfig::free(1);
    cfg.substeps = 0;
    let single = CollectiveState::free(vec![WmmState::at_rest(0.0, 0.0, 0.0, 0.0, 0.5)]);
    assert!(Collective::new(cfg, single).unwrap_err().to_string().contains("substeps"));
}

#[test]
fn non_finite_torques_are_refused_not_applied() {
    let (config, state) = two_robot_bar();
    let mut c = Collective::new(config, state).unwrap();
    let r = c.step(&[Vector4::new(f64::NAN, 0.0, 0.0, 0.0), Vector4::new(0.1, 0.1, 0.0, 0.0)]).unwrap();
    assert_eq!(r.rejected_torques, 1);
    assert!(c.state().agents.iter().all(|a| a.is_finite()));
    assert!(c.step(&[Vector4::zeros()]).is_err(), "wrong torque count must be an error");
}

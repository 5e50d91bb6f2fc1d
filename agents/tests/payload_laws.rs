//! Payload-level and agent-level algebra against independent facts: `G G⁻¹ = I`, internal
//! forces carry no net wrench, the null-space projector cannot move the EE, the pose fit is
//! exact on exact data.

use cohort_agents::payload::{estimate, GraspMatrix, PinMeasurement};
use cohort_agents::wmm::OperationalSpace;
use cohort_plant::geometry::{perp, rotation};
use cohort_plant::wmm::{dynamics, Coords};
use cohort_plant::WmmParams;
use nalgebra::{DMatrix, Vector2, Vector4};

struct Lcg(u64);
impl Lcg {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

fn rim(n: usize, radius: f64, jitter: &mut Lcg) -> Vec<Vector2<f64>> {
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64 + jitter.uniform(-0.2, 0.2);
            Vector2::new(radius * a.cos(), radius * a.sin()) + Vector2::new(jitter.uniform(-0.05, 0.05), jitter.uniform(-0.05, 0.05))
        })
        .collect()
}

/// Net wrench about the payload origin of forces applied at the grasp points.
fn net_wrench(points: &[Vector2<f64>], forces: &[f64]) -> [f64; 3] {
    let mut w = [0.0; 3];
    for (i, a) in points.iter().enumerate() {
        let f = Vector2::new(forces[2 * i], forces[2 * i + 1]);
        w[0] += f.x;
        w[1] += f.y;
        w[2] += a.x * f.y - a.y * f.x;
    }
    w
}

#[test]
fn grasp_matrix_inverts_and_internal_forces_are_internal() {
    let mut rng = Lcg(17);
    for n in 2..=8 {
        let points = rim(n, 0.3 + 0.05 * n as f64, &mut rng);
        let g = GraspMatrix::new(&points).unwrap();
        assert_eq!(g.links().len(), 2 * n - 3);
        let prod = g.g() * g.g_inverse();
        assert!((prod - DMatrix::<f64>::identity(2 * n, 2 * n)).amax() < 1e-10, "N={n}: G G⁻¹ ≠ I");
        for c in 3..2 * n {
            let col: Vec<f64> = g.g_inverse().column(c).iter().copied().collect();
            let w = net_wrench(&points, &col);
            assert!(w.iter().all(|v| v.abs() < 1e-12), "N={n}: internal column {c} has net wrench {w:?}");
        }
        // The resultant columns deliver exactly the wrench asked for.
        for c in 0..3 {
            let col: Vec<f64> = g.g_inverse().column(c).iter().copied().collect();
            let w = net_wrench(&points, &col);
            for (k, v) in w.iter().enumerate() {
                assert!((v - if k == c { 1.0 } else { 0.0 }).abs() < 1e-12, "N={n}: resultant column {c} gives {w:?}");
            }
        }
        // Each agent's share reproduces G⁻¹ [F_o; F_int] row by row, and decompose() inverts it.
        let wrench = nalgebra::Vector3::new(3.0, -2.0, 0.7);
        let internal: Vec<f64> = (0..2 * n - 3).map(|k| 1.0 + k as f64).collect();
        let psi = 0.4;
        let applied: Vec<Vector2<f64>> = (0..n).map(|i| rotation(psi) * g.share(i, &internal).force(&wrench)).collect();
        let mut back = vec![0.0; 2 * n - 3];
        let w_back = g.decompose(psi, &applied, &mut back);
        assert!((w_back - wrench).amax() < 1e-10);
        for (a, b) in back.iter().zip(&internal) {
            assert!((a - b).abs() < 1e-10, "N={n}: internal {back:?} vs {internal:?}");
        }
    }
}

#[test]
fn two_point_internal_force_is_tension_along_the_bar() {
    let g = GraspMatrix::new(&[Vector2::new(0.0, 0.2), Vector2::new(0.0, -0.2)]).unwrap();
    let s0 = g.share(0, &[2.0]);
    let s1 = g.share(1, &[2.0]);
    // Positive tension: agent 0 (at +y) pulls towards +y, agent 1 towards −y.
    assert!((s0.internal - Vector2::new(0.0, 2.0)).norm() < 1e-12, "{}", s0.internal);
    assert!((s1.internal - Vector2::new(0.0, -2.0)).norm() < 1e-12);
}

#[test]
fn degenerate_grasps_are_rejected() {
    assert!(GraspMatrix::new(&[Vector2::new(0.0, 0.0)]).is_err());
    assert!(GraspMatrix::new(&[Vector2::new(0.1, 0.0), Vector2::new(0.1, 0.0)]).is_err());
    let collinear = [Vector2::new(-0.2, 0.0), Vector2::new(0.0, 0.0), Vector2::new(0.2, 0.0)];
    assert!(GraspMatrix::new(&collinear).is_err());
}

#[test]
fn null_space_torques_never_reach_the_end_effector() {
    let mut rng = Lcg(3);
    let p = WmmParams::default();
    let mut worst: f64 = 0.0;
    for _ in 0..500 {
        let q = Coords::from([
            rng.uniform(-2.0, 2.0),
            rng.uniform(-2.0, 2.0),
            rng.uniform(-3.0, 3.0),
            rng.uniform(-5.0, 5.0),
            rng.uniform(-5.0, 5.0),
            rng.uniform(-2.5, 2.5),
            rng.uniform(-2.5, 2.5),
        ]);
        let zd = Vector4::new(rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0));
        let d = dynamics(&p, &q, &zd);
        let Some(os) = OperationalSpace::new(&d) else { continue };
        let tau0 = Vector4::new(rng.uniform(-10.0, 10.0), rng.uniform(-10.0, 10.0), rng.uniform(-10.0, 10.0), rng.uniform(-10.0, 10.0));
        let h_inv = d.mass.try_inverse().unwrap();
        let ee_acc = d.jacobian * h_inv * os.null_projector * tau0;
        worst = worst.max(ee_acc.amax());
        // And the task force reaches the EE through Λ⁻¹ exactly.
        let f = Vector2::new(rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0));
        let acc = d.jacobian * h_inv * os.torque(&d, &f, &tau0);
        assert!((os.lambda * acc - f).amax() < 1e-9 * f.amax().max(1.0));
    }
    assert!(worst < 1e-9, "J H⁻¹ Nᵀ τ0 reached {worst:e}");
}

#[test]
fn pose_fit_is_exact_on_exact_pins() {
    let mut rng = Lcg(9);
    for n in 2..=8 {
        let grasp = rim(n, 0.35, &mut rng);
        let pose = [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-3.0, 3.0)];
        let twist = [rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-1.0, 1.0)];
        let rot = rotation(pose[2]);
        let pins: Vec<PinMeasurement> = grasp
            .iter()
            .map(|a| {
                let lever = rot * a;
                PinMeasurement {
                    grasp: *a,
                    position: Vector2::new(pose[0], pose[1]) + lever,
                    velocity: Vector2::new(twist[0], twist[1]) + perp(lever) * twist[2],
                }
            })
            .collect();
        let e = estimate(&pins).unwrap();
        for k in 0..3 {
            assert!((e.pose[k] - pose[k]).abs() < 1e-12, "N={n} pose {} vs {pose:?}", e.pose);
            assert!((e.velocity[k] - twist[k]).abs() < 1e-12, "N={n} twist {} vs {twist:?}", e.velocity);
        }
    }
    assert!(estimate(&[]).is_none());
}

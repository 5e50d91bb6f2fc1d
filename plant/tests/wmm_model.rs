//! The WMM model against independent facts: `A S = 0`, `H` symmetric positive definite, and
//! `H`, `h`, `J`, `J̇ż` against a finite-difference derivation from the full-coordinate
//! kinetic energy (7×7 `M(q)` built from differentiated positions, Lagrange's `c(q, q̇)`).

mod common;

use cohort_plant::wmm::{constraint_matrix, dynamics, positions, s_matrix, Coords};
use cohort_plant::WmmParams;
use common::Rng;
use nalgebra::{DMatrix, DVector, Vector4};

/// Fourth-order central difference of a vector function along coordinate `k`.
fn d_dq(f: &dyn Fn(&Coords) -> DVector<f64>, q: &Coords, k: usize, eps: f64) -> DVector<f64> {
    let at = |s: f64| {
        let mut qq = *q;
        qq[k] += s * eps;
        f(&qq)
    };
    (at(-2.0) - at(2.0) + (at(1.0) - at(-1.0)) * 8.0) / (12.0 * eps)
}

/// Stacked positions of every mass point, so one Jacobian serves all bodies.
fn stacked_points(p: &WmmParams, q: &Coords) -> DVector<f64> {
    let pt = positions(p, q);
    let pts = [pt.base_cm, pt.wheel_right, pt.wheel_left, pt.link1_cm, pt.link2_cm, pt.ee];
    DVector::from_iterator(12, pts.iter().flat_map(|v| [v.x, v.y]))
}

/// The 12×7 Jacobian of the stacked points, by finite differences.
fn point_jacobian(p: &WmmParams, q: &Coords) -> DMatrix<f64> {
    let mut j = DMatrix::zeros(12, 7);
    for k in 0..7 {
        j.set_column(k, &d_dq(&|qq| stacked_points(p, qq), q, k, 1e-3));
    }
    j
}

/// Full 7×7 mass matrix of the unconstrained system: `T = ½ q̇ᵀ M q̇`.
fn full_mass(p: &WmmParams, q: &Coords) -> DMatrix<f64> {
    let j = point_jacobian(p, q);
    let l = &p.links;
    let masses = [p.m_b, p.m_w, p.m_w, l.m_1, l.m_2];
    let mut m = DMatrix::zeros(7, 7);
    for (b, &mass) in masses.iter().enumerate() {
        let jb = j.rows(2 * b, 2);
        m += jb.transpose() * jb * mass;
    }
    // Rotations: rates as rows over q̇ = [ẋ, ẏ, φ̇, θ̇R, θ̇L, θ̇1, θ̇2].
    let rows: [([f64; 7], f64); 5] = [
        ([0., 0., 1., 0., 0., 0., 0.], p.i_b + 2.0 * p.i_wd),
        ([0., 0., 0., 1., 0., 0., 0.], p.i_w),
        ([0., 0., 0., 0., 1., 0., 0.], p.i_w),
        ([0., 0., 1., 0., 0., 1., 0.], l.i_1),
        ([0., 0., 1., 0., 0., 1., 1.], l.i_2),
    ];
    for (g, inertia) in rows {
        let g = DVector::from_row_slice(&g);
        m += &g * g.transpose() * inertia;
    }
    m
}

/// `S(q)` written from thesis (4.11), independently of the crate's `s_matrix`.
fn thesis_s(p: &WmmParams, q: &Coords) -> DMatrix<f64> {
    let c = p.r / (2.0 * p.b);
    let (s, co) = q[2].sin_cos();
    let mut m = DMatrix::zeros(7, 4);
    m[(0, 0)] = c * (p.b * co - p.d * s);
    m[(0, 1)] = c * (p.b * co + p.d * s);
    m[(1, 0)] = c * (p.b * s + p.d * co);
    m[(1, 1)] = c * (p.b * s - p.d * co);
    m[(2, 0)] = c;
    m[(2, 1)] = -c;
    for k in 0..4 {
        m[(3 + k, k)] = 1.0;
    }
    m
}

struct Reference {
    h_mat: DMatrix<f64>,
    h_vec: DVector<f64>,
    j: DMatrix<f64>,
    jdot_zd: DVector<f64>,
}

/// `H = Sᵀ M S`, `h = Sᵀ (M Ṡ ż + Ṁ q̇ − ∂T/∂q)`, `J = ∂p/∂q S`, `J̇ż`, all by differences.
fn reference(p: &WmmParams, q: &Coords, zd: &Vector4<f64>) -> Reference {
    let zd_d = DVector::from_column_slice(zd.as_slice());
    let s = thesis_s(p, q);
    let qd = &s * &zd_d;
    let m = full_mass(p, q);
    let dm: Vec<DMatrix<f64>> = (0..7)
        .map(|k| {
            let col = d_dq(&|qq| DVector::from_column_slice(full_mass(p, qq).as_slice()), q, k, 1e-3);
            DMatrix::from_column_slice(7, 7, col.as_slice())
        })
        .collect();
    let mut mdot_qd = DVector::zeros(7);
    let mut dt_dq = DVector::zeros(7);
    let mut sdot = DMatrix::zeros(7, 4);
    for k in 0..7 {
        mdot_qd += &dm[k] * &qd * qd[k];
        dt_dq[k] = 0.5 * qd.dot(&(&dm[k] * &qd));
        let ds = d_dq(&|qq| DVector::from_column_slice(thesis_s(p, qq).as_slice()), q, k, 1e-3);
        sdot += DMatrix::from_column_slice(7, 4, ds.as_slice()) * qd[k];
    }
    let c = mdot_qd - dt_dq;
    let h_mat = s.transpose() * &m * &s;
    let h_vec = s.transpose() * (&m * (&sdot * &zd_d) + c);
    let ee_jac = |qq: &Coords| point_jacobian(p, qq).rows(10, 2).into_owned() * thesis_s(p, qq);
    let j = ee_jac(q);
    let mut jdot = DMatrix::zeros(2, 4);
    for k in 0..7 {
        let dj = d_dq(&|qq| DVector::from_column_slice(ee_jac(qq).as_slice()), q, k, 1e-3);
        jdot += DMatrix::from_column_slice(2, 4, dj.as_slice()) * qd[k];
    }
    Reference { h_mat, h_vec, j, jdot_zd: jdot * zd_d }
}

fn random_state(rng: &mut Rng) -> (Coords, Vector4<f64>) {
    let q = Coords::from([
        rng.uniform(-3.0, 3.0),
        rng.uniform(-3.0, 3.0),
        rng.uniform(-3.2, 3.2),
        rng.uniform(-9.0, 9.0),
        rng.uniform(-9.0, 9.0),
        rng.uniform(-2.5, 2.5),
        rng.uniform(-2.5, 2.5),
    ]);
    (q, rng.vec4(3.0))
}

/// A robot that differs from the default in every parameter, so swapped symbols show up.
#[allow(clippy::field_reassign_with_default)] // one line per parameter reads as the table it is
fn odd_params() -> WmmParams {
    let mut p = WmmParams::default();
    p.m_w = 0.31;
    p.i_w = 4.5e-4;
    p.i_wd = 2.2e-4;
    p.m_b = 11.0;
    p.i_b = 0.41;
    p.r = 0.071;
    p.b = 0.27;
    p.d = 0.083;
    p.l_a = 0.137;
    p.links.m_1 = 1.9;
    p.links.m_2 = 1.41;
    p.links.i_1 = 0.09;
    p.links.i_2 = 0.037;
    p.links.l_1 = 0.61;
    p.links.l_2 = 0.29;
    p.links.l_c1 = 0.22;
    p.links.l_c2 = 0.17;
    p
}

fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
    let den: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt().max(1e-3);
    num / den
}

#[test]
fn s_annihilates_the_rolling_constraints() {
    let mut rng = Rng::new(1);
    for p in [WmmParams::default(), odd_params()] {
        for _ in 0..50 {
            let (q, _) = random_state(&mut rng);
            let a_s = constraint_matrix(&p, &q) * s_matrix(&p, &q);
            assert!(a_s.abs().max() < 1e-15, "A S = {a_s}");
            let diff = DMatrix::from_column_slice(7, 4, s_matrix(&p, &q).as_slice()) - thesis_s(&p, &q);
            assert!(diff.abs().max() < 1e-15);
        }
    }
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let mut rng = Rng::new(2);
    for p in [WmmParams::default(), odd_params()] {
        for _ in 0..200 {
            let (q, zd) = random_state(&mut rng);
            let h = dynamics(&p, &q, &zd).mass;
            assert!((h - h.transpose()).abs().max() == 0.0);
            let eig = h.symmetric_eigenvalues();
            assert!(eig.min() > 1e-6, "eigenvalues {eig}");
        }
    }
}

#[test]
fn model_matches_finite_difference_lagrangian() {
    let mut rng = Rng::new(3);
    let mut worst = [0.0f64; 4];
    for p in [WmmParams::default(), odd_params()] {
        for _ in 0..25 {
            let (q, zd) = random_state(&mut rng);
            let d = dynamics(&p, &q, &zd);
            let r = reference(&p, &q, &zd);
            let errs = [
                rel_err(d.mass.as_slice(), r.h_mat.as_slice()),
                rel_err(d.bias.as_slice(), r.h_vec.as_slice()),
                rel_err(d.jacobian.as_slice(), r.j.as_slice()),
                rel_err(d.jdot_zd.as_slice(), r.jdot_zd.as_slice()),
            ];
            for (w, e) in worst.iter_mut().zip(errs) {
                *w = w.max(e);
            }
            // Kinetic energy from the full 7×7 M, too.
            let qd = thesis_s(&p, &q) * DVector::from_column_slice(zd.as_slice());
            let t_full = 0.5 * qd.dot(&(full_mass(&p, &q) * &qd));
            assert!((t_full - d.kinetic_energy).abs() < 1e-9 * t_full.max(1e-3));
            assert!((positions(&p, &q).ee - d.ee).norm() < 1e-15);
        }
    }
    println!("worst relative error: H {:.1e}, h {:.1e}, J {:.1e}, Jdot_zd {:.1e}", worst[0], worst[1], worst[2], worst[3]);
    assert!(worst[0] < 1e-8 && worst[2] < 1e-8, "H or J off: {worst:?}");
    assert!(worst[1] < 1e-6 && worst[3] < 1e-6, "h or Jdot_zd off: {worst:?}");
}

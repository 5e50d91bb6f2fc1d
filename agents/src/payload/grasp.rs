//! The grasp description matrix by the virtual-linkage model (thesis (4.39)–(4.43);
//! docs/control.md, Grasp description matrix and virtual linkage).
//!
//! `G` maps the stacked forces the agents apply to the payload, `[f_1 … f_N]`, to the resultant
//! wrench (3) and the tensions of `2N − 3` virtual links (internal forces). We build `G⁻¹`
//! directly: its resultant columns are the minimum-norm distribution `Wᵀ(WWᵀ)⁻¹`, its internal
//! columns are equal and opposite pulls along each virtual link, so `W G⁻¹ = [I₃ 0]` by
//! construction, and `G` is its inverse. Everything is in the payload frame, where the grasp
//! points are constant; forces are rotated in and out by `R(ψ)`.

use nalgebra::{DMatrix, Matrix2x3, Vector2, Vector3};
use std::fmt;

/// Why a set of grasp points cannot carry a payload rigidly.
#[derive(Debug, Clone, PartialEq)]
pub enum GraspError {
    TooFewPoints(usize),
    /// Two grasp points coincide: a virtual link of zero length has no direction.
    Coincident(usize, usize),
    /// The virtual links do not form a rigid truss (e.g. three collinear points).
    NotRigid,
}

impl fmt::Display for GraspError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GraspError::TooFewPoints(n) => write!(f, "a grasp needs at least 2 points, got {n}"),
            GraspError::Coincident(a, b) => write!(f, "grasp points {a} and {b} coincide"),
            GraspError::NotRigid => write!(f, "grasp points do not form a rigid virtual linkage (collinear?)"),
        }
    }
}

impl std::error::Error for GraspError {}

/// One agent's rows of `G⁻¹`: what it must apply for a given resultant and internal set-point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentShare {
    /// `Ḡ_res,i`: payload-frame force per unit payload-frame wrench.
    pub resultant: Matrix2x3<f64>,
    /// `Ḡ_int,i F_int^d`: the constant payload-frame force that realises the internal set-points.
    pub internal: Vector2<f64>,
}

impl AgentShare {
    /// `f_i^d` in the payload frame for a payload-frame wrench.
    pub fn force(&self, wrench_local: &Vector3<f64>) -> Vector2<f64> {
        self.resultant * wrench_local + self.internal
    }
}

/// The virtual linkage of N grasp points: links, `G⁻¹`, `G`.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspMatrix {
    points: Vec<Vector2<f64>>,
    links: Vec<(usize, usize)>,
    inverse: DMatrix<f64>,
    forward: DMatrix<f64>,
}

impl GraspMatrix {
    /// Builds the linkage over `points` (payload frame, about the payload CM): link 0–1, then
    /// each new point joined to the two before it, a minimally rigid (Henneberg) truss.
    pub fn new(points: &[Vector2<f64>]) -> Result<Self, GraspError> {
        let n = points.len();
        if n < 2 {
            return Err(GraspError::TooFewPoints(n));
        }
        let mut links = vec![(0, 1)];
        for k in 2..n {
            links.push((k - 2, k));
            links.push((k - 1, k));
        }
        let mut w = DMatrix::<f64>::zeros(3, 2 * n);
        for (i, a) in points.iter().enumerate() {
            w[(0, 2 * i)] = 1.0;
            w[(1, 2 * i + 1)] = 1.0;
            w[(2, 2 * i)] = -a.y;
            w[(2, 2 * i + 1)] = a.x;
        }
        let wwt = (&w * w.transpose()).try_inverse().ok_or(GraspError::NotRigid)?;
        let res = w.transpose() * wwt;
        let mut inverse = DMatrix::<f64>::zeros(2 * n, 2 * n);
        inverse.columns_mut(0, 3).copy_from(&res);
        for (c, &(j, k)) in links.iter().enumerate() {
            let d = points[k] - points[j];
            let len = d.norm();
            if len < 1e-9 {
                return Err(GraspError::Coincident(j, k));
            }
            let e = d / len;
            // Tension is positive: the agents pull the two grasp points apart.
            inverse[(2 * j, 3 + c)] = -e.x;
            inverse[(2 * j + 1, 3 + c)] = -e.y;
            inverse[(2 * k, 3 + c)] = e.x;
            inverse[(2 * k + 1, 3 + c)] = e.y;
        }
        let svd = inverse.clone().svd(false, false);
        let cond = svd.singular_values.max() / svd.singular_values.min();
        if !(cond < 1e8) {
            return Err(GraspError::NotRigid);
        }
        let forward = inverse.clone().try_inverse().ok_or(GraspError::NotRigid)?;
        Ok(GraspMatrix { points: points.to_vec(), links, inverse, forward })
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The virtual links `(j, k)`, in the order of the internal-force entries.
    pub fn links(&self) -> &[(usize, usize)] {
        &self.links
    }

    pub fn points(&self) -> &[Vector2<f64>] {
        &self.points
    }

    /// `G` (2N × 2N): stacked applied forces → `[wrench; internal forces]`, payload frame.
    pub fn g(&self) -> &DMatrix<f64> {
        &self.forward
    }

    /// `G⁻¹` (2N × 2N).
    pub fn g_inverse(&self) -> &DMatrix<f64> {
        &self.inverse
    }

    /// Agent `i`'s rows of `G⁻¹`, with the internal set-points `internal` (one per link) folded in.
    pub fn share(&self, i: usize, internal: &[f64]) -> AgentShare {
        assert_eq!(internal.len(), self.links.len(), "one internal set-point per virtual link");
        let mut resultant = Matrix2x3::zeros();
        let mut int = Vector2::zeros();
        for r in 0..2 {
            for c in 0..3 {
                resultant[(r, c)] = self.inverse[(2 * i + r, c)];
            }
            for (c, t) in internal.iter().enumerate() {
                int[r] += self.inverse[(2 * i + r, 3 + c)] * t;
            }
        }
        AgentShare { resultant, internal: int }
    }

    /// Splits world-frame forces applied to the payload into its payload-frame wrench and the
    /// internal forces (tension of each link), written into `internal`. Allocation-free.
    pub fn decompose(&self, psi: f64, applied_world: &[Vector2<f64>], internal: &mut [f64]) -> Vector3<f64> {
        let rt = cohort_plant::geometry::rotation(-psi);
        let n = self.points.len();
        let mut wrench = Vector3::zeros();
        for v in internal.iter_mut() {
            *v = 0.0;
        }
        for (i, applied) in applied_world.iter().enumerate().take(n) {
            let f = rt * applied;
            for r in 0..2 * n {
                let contribution = self.forward[(r, 2 * i)] * f.x + self.forward[(r, 2 * i + 1)] * f.y;
                if r < 3 {
                    wrench[r] += contribution;
                } else {
                    internal[r - 3] += contribution;
                }
            }
        }
        wrench
    }
}

//! Reference trajectories from configuration: each coordinate is
//! `offset + rate·t + Σ amp_k sin(freq_k t + phase_k)`, with exact derivatives. That covers the
//! lines, circles and sinusoids of every case study without an expression language.

use cohort_plant::params::{check_finite, ParamError};
use nalgebra::{SVector, Vector2, Vector3};
use serde::Deserialize;

/// One sinusoidal term `amp · sin(freq · t + phase)`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wave {
    pub amp: f64,
    /// Angular frequency, rad/s.
    pub freq: f64,
    #[serde(default)]
    pub phase: f64,
}

/// A scalar signal of time with its first two derivatives.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Signal {
    #[serde(default)]
    pub offset: f64,
    #[serde(default)]
    pub rate: f64,
    #[serde(default)]
    pub waves: Vec<Wave>,
}

impl Signal {
    pub fn constant(offset: f64) -> Self {
        Signal { offset, ..Signal::default() }
    }

    pub fn line(offset: f64, rate: f64) -> Self {
        Signal { offset, rate, waves: Vec::new() }
    }

    pub fn with_wave(mut self, amp: f64, freq: f64, phase: f64) -> Self {
        self.waves.push(Wave { amp, freq, phase });
        self
    }

    /// `(value, first derivative, second derivative)` at `t`.
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        let (mut x, mut xd, mut xdd) = (self.offset + self.rate * t, self.rate, 0.0);
        for w in &self.waves {
            let (s, c) = (w.freq * t + w.phase).sin_cos();
            x += w.amp * s;
            xd += w.amp * w.freq * c;
            xdd -= w.amp * w.freq * w.freq * s;
        }
        (x, xd, xdd)
    }

    /// The most sine terms one coordinate may sum: each costs a `sin_cos` every tick, and the
    /// evaluation must stay a small part of a 1 ms period.
    pub const MAX_WAVES: usize = 64;

    /// Checks every number; `field` prefixes the names in errors.
    pub fn validate(&self, field: &str) -> Result<(), ParamError> {
        if self.waves.len() > Self::MAX_WAVES {
            return Err(ParamError {
                field: format!("{field}.waves"),
                message: format!("{} terms; a coordinate sums at most {}", self.waves.len(), Self::MAX_WAVES),
            });
        }
        check_finite(&format!("{field}.offset"), self.offset)?;
        check_finite(&format!("{field}.rate"), self.rate)?;
        for (k, w) in self.waves.iter().enumerate() {
            check_finite(&format!("{field}.waves[{k}].amp"), w.amp)?;
            check_finite(&format!("{field}.waves[{k}].freq"), w.freq)?;
            check_finite(&format!("{field}.waves[{k}].phase"), w.phase)?;
        }
        Ok(())
    }
}

/// A reference with `N` coordinates evaluated at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample<const N: usize> {
    pub position: SVector<f64, N>,
    pub velocity: SVector<f64, N>,
    pub acceleration: SVector<f64, N>,
}

/// `N` independent signals: a point path (`N = 2`) or a pose path (`N = 3`).
#[derive(Debug, Clone, PartialEq)]
pub struct Path<const N: usize>(pub [Signal; N]);

impl<const N: usize> Path<N> {
    pub fn at(&self, t: f64) -> Sample<N> {
        let mut s = Sample { position: SVector::zeros(), velocity: SVector::zeros(), acceleration: SVector::zeros() };
        for (k, sig) in self.0.iter().enumerate() {
            let (x, xd, xdd) = sig.eval(t);
            s.position[k] = x;
            s.velocity[k] = xd;
            s.acceleration[k] = xdd;
        }
        s
    }

    pub fn validate(&self, field: &str) -> Result<(), ParamError> {
        const AXES: [&str; 3] = ["x", "y", "psi"];
        for (k, sig) in self.0.iter().enumerate() {
            sig.validate(&format!("{field}.{}", AXES.get(k).copied().unwrap_or("?")))?;
        }
        Ok(())
    }
}

/// A planar point path `(x(t), y(t))`.
pub type PointPath = Path<2>;
/// A planar pose path `(x(t), y(t), ψ(t))`.
pub type PosePath = Path<3>;

impl PointPath {
    pub fn position(&self, t: f64) -> Vector2<f64> {
        self.at(t).position
    }
}

impl PosePath {
    pub fn pose(&self, t: f64) -> Vector3<f64> {
        self.at(t).position
    }
}

/// The configuration form: `{ x = {…}, y = {…} }` (and `psi` for poses, default 0).
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathSpec {
    #[serde(default)]
    pub x: Signal,
    #[serde(default)]
    pub y: Signal,
    #[serde(default)]
    pub psi: Signal,
}

impl PathSpec {
    pub fn point(&self, field: &str) -> Result<PointPath, ParamError> {
        if self.psi != Signal::default() {
            return Err(ParamError { field: format!("{field}.psi"), message: "a point path has no heading".into() });
        }
        let p = Path([self.x.clone(), self.y.clone()]);
        p.validate(field)?;
        Ok(p)
    }

    pub fn pose(&self, field: &str) -> Result<PosePath, ParamError> {
        let p = Path([self.x.clone(), self.y.clone(), self.psi.clone()]);
        p.validate(field)?;
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences() {
        let s = Signal::line(6.0, 0.3).with_wave(6.0, std::f64::consts::PI / 30.0, 0.5).with_wave(0.25, 2.0, -1.0);
        for &t in &[0.0, 1.3, 17.0, 45.5] {
            let h = 1e-4;
            let (x, xd, xdd) = s.eval(t);
            let (xp, xdp, _) = s.eval(t + h);
            let (xm, xdm, _) = s.eval(t - h);
            assert!(((xp - xm) / (2.0 * h) - xd).abs() < 1e-7);
            assert!(((xdp - xdm) / (2.0 * h) - xdd).abs() < 1e-7);
            assert!(((xp - 2.0 * x + xm) / (h * h) - xdd).abs() < 1e-4);
        }
    }

    #[test]
    fn paths_parse_and_validate() {
        let spec: PathSpec =
            toml::from_str("x = { offset = 0.5, rate = 0.1 }\ny = { waves = [{ amp = 0.25, freq = 0.6283185307179586 }] }").unwrap();
        let p = spec.pose("payload.reference").unwrap();
        let s = p.at(2.5);
        assert!((s.position.x - 0.75).abs() < 1e-15);
        assert!((s.position.y - 0.25).abs() < 1e-12);
        assert!(spec.point("base").is_ok());
        let bad: PathSpec = toml::from_str("x = { rate = nan }").unwrap();
        assert_eq!(bad.point("base").unwrap_err().field, "base.x.rate");
        assert!(toml::from_str::<PathSpec>("z = {}").is_err());
    }
}

//! Configuration of the hybrid impedance controller (docs/control.md, Hybrid impedance force
//! control), read from a scenario file and validated once, so the per-tick law never meets a bad
//! gain.
//!
//! The scenario fixes the period, the force set-point, the base, the wall normal and the
//! tangential reference; the gains default to the values tuned for S9 (`k_e` = 5000 N/m,
//! `b_e` = 50 N·s/m, Table 1 links) and the controller's arm model to Table 1.

use super::filter::LowPass;
use cohort_plant::params::{check_finite, check_non_negative, check_positive, ArmParams, ArmParamsSpec, ParamError};
use nalgebra::Vector2;
use serde::Deserialize;

/// Gains and switching thresholds. Units are those of the task-space acceleration `u` (m/s²).
///
/// In contact, with the model exact, the normal direction obeys
/// `ẍ_n + (k_d + k_f b_e) ẋ_n + k_f k_e δ = k_f F_d`: natural frequency `√(k_f k_e)`, and the
/// force settles at `F_d` with no error (the wall's stiffness acts as the integrator).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HybridGains {
    /// Tangential stiffness, 1/s²: `k_p e` in (7.5). Default 400 (20 rad/s).
    pub k_p: f64,
    /// Tangential damping, 1/s: `k_v ė` in (7.5). Default 40 (critically damped with `k_p`).
    pub k_v: f64,
    /// Force gain, m/(s²·N): `k_f (F_d − F_E)` in (7.5). Default 0.2 (`√(k_f k_e)` ≈ 32 rad/s).
    pub k_f: f64,
    /// Normal damping, 1/s: the extra `−k_v ẋ` term of (7.5) (the thesis reuses the symbol `k_v`;
    /// here it has its own gain since it must be tuned against the wall). Also the gain of the
    /// approach-speed loop. Default 60 (damping ratio ≈ 1.1 with the wall's own `b_e`).
    pub k_d: f64,
    /// Cutoff of the force low-pass filter, Hz. Default 20 (well above the 5 Hz force loop).
    pub filter_cutoff_hz: f64,
    /// Normal speed towards the wall before the first contact, m/s. Default 0.03, close to
    /// `k_f (F_d − threshold) / k_d` so `u_n` hardly jumps at the switch.
    pub approach_speed: f64,
    /// Filtered push force (N) at which the approach ends and force control starts; latched.
    /// Must be below `F_d`. Default 1 N (well above the filtered noise of a Net F/T sensor).
    pub contact_threshold: f64,
}

impl Default for HybridGains {
    fn default() -> Self {
        HybridGains { k_p: 400.0, k_v: 40.0, k_f: 0.2, k_d: 60.0, filter_cutoff_hz: 20.0, approach_speed: 0.03, contact_threshold: 1.0 }
    }
}

/// The reference along the wall, as a tangential coordinate `s = t · p_EE` (m):
/// `s_d(t) = start + speed t + amplitude sin(2π frequency_hz t)`. Zero speed and amplitude hold.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TangentialReference {
    pub start: f64,
    #[serde(default)]
    pub speed: f64,
    #[serde(default)]
    pub amplitude: f64,
    #[serde(default)]
    pub frequency_hz: f64,
}

impl TangentialReference {
    /// A reference that holds `s = start`.
    pub fn hold(start: f64) -> Self {
        TangentialReference { start, speed: 0.0, amplitude: 0.0, frequency_hz: 0.0 }
    }

    /// `(s_d, ṡ_d, s̈_d)` at time `t`.
    #[inline]
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let w = std::f64::consts::TAU * self.frequency_hz;
        let (sn, cs) = (w * t).sin_cos();
        (self.start + self.speed * t + self.amplitude * sn, self.speed + self.amplitude * w * cs, -self.amplitude * w * w * sn)
    }

    fn validate(&self) -> Result<(), ParamError> {
        check_finite("reference.start", self.start)?;
        check_finite("reference.speed", self.speed)?;
        check_non_negative("reference.amplitude", self.amplitude)?;
        check_non_negative("reference.frequency_hz", self.frequency_hz)
    }
}

fn default_normal() -> [f64; 2] {
    [1.0, 0.0]
}

/// Everything the controller needs; see the module doc for which fields are required.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HybridImpedanceConfig {
    /// Control period, s (S9: 0.001).
    #[serde(default)]
    pub period: f64,
    /// Magnitude of the force the EE should push into the wall with, N (> 0; S9: 10). The wall's
    /// force on the EE is then `−f_d · normal`.
    pub f_d: f64,
    /// The arm's shoulder in the world frame, m (the controller's own belief).
    pub base: [f64; 2],
    /// The wall normal pointing **into** the wall, world frame (normalised on validation).
    /// Default `[1, 0]`: the vertical wall `x ≥ x_w` of docs/model.md, The fixed-base 2R arm and
    /// the wall. The tangent is the normal turned by +90°, so for the default the tangential
    /// coordinate is `y`.
    #[serde(default = "default_normal")]
    pub normal: [f64; 2],
    pub reference: TangentialReference,
    #[serde(default)]
    pub gains: HybridGains,
    /// The controller's copy of the arm (Table 1 unless overridden); may differ from the plant's.
    /// Its joint friction, if any, is compensated (`+ D q̇`); zero by default (the thesis law).
    #[serde(default)]
    pub model: ArmParamsSpec,
}

/// The validated, resolved form the controller runs on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Resolved {
    pub period: f64,
    pub f_d: f64,
    pub base: Vector2<f64>,
    pub normal: Vector2<f64>,
    pub tangent: Vector2<f64>,
    pub reference: TangentialReference,
    pub gains: HybridGains,
    pub model: ArmParams,
    pub filter: LowPass,
}

fn prefixed(prefix: &str, e: ParamError) -> ParamError {
    ParamError { field: format!("{prefix}{}", e.field), message: e.message }
}

impl HybridImpedanceConfig {
    /// The S9 configuration for a given base and reference (default gains, wall normal `+x`).
    pub fn s9(base: [f64; 2], reference: TangentialReference) -> Self {
        HybridImpedanceConfig {
            period: 1e-3,
            f_d: 10.0,
            base,
            normal: default_normal(),
            reference,
            gains: HybridGains::default(),
            model: ArmParamsSpec::default(),
        }
    }

    /// Checks every field; the first bad one is returned with its (dotted) name.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.resolve().map(|_| ())
    }

    pub(crate) fn resolve(&self) -> Result<Resolved, ParamError> {
        check_positive("period", self.period)?;
        check_positive("f_d", self.f_d)?;
        check_finite("base[0]", self.base[0])?;
        check_finite("base[1]", self.base[1])?;
        check_finite("normal[0]", self.normal[0])?;
        check_finite("normal[1]", self.normal[1])?;
        let n = Vector2::new(self.normal[0], self.normal[1]);
        let len = n.norm();
        if len <= 1e-9 {
            return Err(ParamError { field: "normal".into(), message: format!("must be a non-zero vector, got {:?}", self.normal) });
        }
        self.reference.validate()?;
        let g = &self.gains;
        check_positive("gains.k_p", g.k_p)?;
        check_positive("gains.k_v", g.k_v)?;
        check_positive("gains.k_f", g.k_f)?;
        check_positive("gains.k_d", g.k_d)?;
        check_positive("gains.approach_speed", g.approach_speed)?;
        check_positive("gains.contact_threshold", g.contact_threshold)?;
        if g.contact_threshold >= self.f_d {
            return Err(ParamError {
                field: "gains.contact_threshold".into(),
                message: format!("must be below f_d = {} N, got {}", self.f_d, g.contact_threshold),
            });
        }
        let filter =
            LowPass::new(g.filter_cutoff_hz, self.period)
                .map_err(|e| if e.field == "cutoff_hz" { prefixed("gains.filter_", e) } else { e })?;
        let model = self.model.resolve().map_err(|e| prefixed("model.", e))?;
        let normal = n / len;
        Ok(Resolved {
            period: self.period,
            f_d: self.f_d,
            base: Vector2::new(self.base[0], self.base[1]),
            normal,
            tangent: Vector2::new(-normal.y, normal.x),
            reference: self.reference,
            gains: *g,
            model,
            filter: filter.primed_by_first_sample(),
        })
    }
}

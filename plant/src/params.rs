//! Physical parameters of the robots (docs/model.md, Parameters), read from configuration and
//! validated.
//!
//! A configuration names only what differs from the default robot; every value is checked and
//! a bad one gets a [`ParamError`] naming its field, so a typo never reaches the physics.

use serde::Deserialize;
use std::fmt;

/// A rejected parameter: which field, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    /// The configuration key, e.g. `r` or `friction[2]`.
    pub field: String,
    /// What is wrong with its value.
    pub message: String,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "field `{}`: {}", self.field, self.message)
    }
}

impl std::error::Error for ParamError {}

impl ParamError {
    /// The same error, its field named from an enclosing table: `under("agents[1]")` turns
    /// `r` into `agents[1].r`.
    pub fn under(self, prefix: &str) -> ParamError {
        ParamError { field: format!("{prefix}.{}", self.field), message: self.message }
    }
}

/// What a parameter may be; each check names the field on failure.
#[derive(Clone, Copy)]
enum Bound {
    Positive,
    NonNegative,
}

fn check(field: &str, value: f64, bound: Bound) -> Result<(), ParamError> {
    let bad = |message: String| ParamError { field: field.to_string(), message };
    if !value.is_finite() {
        return Err(bad(format!("must be a finite number, got {value}")));
    }
    match bound {
        Bound::Positive if value <= 0.0 => Err(bad(format!("must be > 0, got {value}"))),
        Bound::NonNegative if value < 0.0 => Err(bad(format!("must be >= 0, got {value}"))),
        _ => Ok(()),
    }
}

/// The two links of the planar arm (Table 1), shared by the WMM and the fixed-base 2R arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkParams {
    /// Link masses, kg.
    pub m_1: f64,
    pub m_2: f64,
    /// Link inertias about their CMs, kg·m².
    pub i_1: f64,
    pub i_2: f64,
    /// Link lengths, m.
    pub l_1: f64,
    pub l_2: f64,
    /// Joint-to-CM distances along each link, m.
    pub l_c1: f64,
    pub l_c2: f64,
}

impl Default for LinkParams {
    fn default() -> Self {
        LinkParams { m_1: 2.56, m_2: 1.07, i_1: 0.148, i_2: 0.0228, l_1: 0.514, l_2: 0.362, l_c1: 0.514 / 2.0, l_c2: 0.362 / 2.0 }
    }
}

impl LinkParams {
    fn validate(&self) -> Result<(), ParamError> {
        check("m_1", self.m_1, Bound::Positive)?;
        check("m_2", self.m_2, Bound::Positive)?;
        check("i_1", self.i_1, Bound::NonNegative)?;
        check("i_2", self.i_2, Bound::NonNegative)?;
        check("l_1", self.l_1, Bound::Positive)?;
        check("l_2", self.l_2, Bound::Positive)?;
        check("l_c1", self.l_c1, Bound::NonNegative)?;
        check("l_c2", self.l_c2, Bound::NonNegative)
    }
}

/// One wheeled mobile manipulator: base, two wheels, two-link arm (docs/model.md, Parameters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WmmParams {
    /// Wheel mass, kg.
    pub m_w: f64,
    /// Wheel spin inertia, kg·m².
    pub i_w: f64,
    /// Wheel yaw inertia (about the vertical), kg·m².
    pub i_wd: f64,
    /// Base mass, kg.
    pub m_b: f64,
    /// Base inertia about its CM, kg·m².
    pub i_b: f64,
    /// Wheel radius, m.
    pub r: f64,
    /// Half axle track, m.
    pub b: f64,
    /// Axle centre to base CM, m (the axle is `d` behind the CM).
    pub d: f64,
    /// Base CM to shoulder (look-ahead point `P_a`), m.
    pub l_a: f64,
    /// The arm's links.
    pub links: LinkParams,
    /// Diagonal viscous friction `D` on `[θ̇_R, θ̇_L, θ̇_1, θ̇_2]`, N·m·s/rad.
    pub friction: [f64; 4],
}

impl Default for WmmParams {
    fn default() -> Self {
        WmmParams {
            m_w: 0.159,
            i_w: 2.00e-4,
            i_wd: 1.00e-4,
            m_b: 17.25,
            i_b: 0.297,
            r: 0.0508,
            b: 0.20,
            d: 0.116,
            l_a: 0.100,
            links: LinkParams::default(),
            friction: [0.0; 4],
        }
    }
}

impl WmmParams {
    /// Checks every field; the first bad one is returned with its name.
    pub fn validate(&self) -> Result<(), ParamError> {
        check("m_w", self.m_w, Bound::NonNegative)?;
        check("i_w", self.i_w, Bound::NonNegative)?;
        check("i_wd", self.i_wd, Bound::NonNegative)?;
        check("m_b", self.m_b, Bound::Positive)?;
        check("i_b", self.i_b, Bound::NonNegative)?;
        check("r", self.r, Bound::Positive)?;
        check("b", self.b, Bound::Positive)?;
        check("d", self.d, Bound::NonNegative)?;
        check("l_a", self.l_a, Bound::NonNegative)?;
        self.links.validate()?;
        for (k, &f) in self.friction.iter().enumerate() {
            check(&format!("friction[{k}]"), f, Bound::NonNegative)?;
        }
        Ok(())
    }
}

/// The configuration form of [`WmmParams`]: every key optional, unknown keys rejected.
/// `l_c1`/`l_c2` default to half of the (possibly overridden) link lengths.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WmmParamsSpec {
    pub m_w: Option<f64>,
    pub i_w: Option<f64>,
    pub i_wd: Option<f64>,
    pub m_b: Option<f64>,
    pub i_b: Option<f64>,
    pub r: Option<f64>,
    pub b: Option<f64>,
    pub d: Option<f64>,
    pub l_a: Option<f64>,
    pub m_1: Option<f64>,
    pub m_2: Option<f64>,
    pub i_1: Option<f64>,
    pub i_2: Option<f64>,
    pub l_1: Option<f64>,
    pub l_2: Option<f64>,
    pub l_c1: Option<f64>,
    pub l_c2: Option<f64>,
    pub friction: Option<[f64; 4]>,
}

impl WmmParamsSpec {
    /// Fills the unnamed fields from the docs/model.md defaults and validates the result.
    pub fn resolve(&self) -> Result<WmmParams, ParamError> {
        let d = WmmParams::default();
        let links = LinkSpec {
            m_1: self.m_1,
            m_2: self.m_2,
            i_1: self.i_1,
            i_2: self.i_2,
            l_1: self.l_1,
            l_2: self.l_2,
            l_c1: self.l_c1,
            l_c2: self.l_c2,
        }
        .resolve();
        let p = WmmParams {
            m_w: self.m_w.unwrap_or(d.m_w),
            i_w: self.i_w.unwrap_or(d.i_w),
            i_wd: self.i_wd.unwrap_or(d.i_wd),
            m_b: self.m_b.unwrap_or(d.m_b),
            i_b: self.i_b.unwrap_or(d.i_b),
            r: self.r.unwrap_or(d.r),
            b: self.b.unwrap_or(d.b),
            d: self.d.unwrap_or(d.d),
            l_a: self.l_a.unwrap_or(d.l_a),
            links,
            friction: self.friction.unwrap_or(d.friction),
        };
        p.validate()?;
        Ok(p)
    }
}

/// Optional link values; CM offsets follow the lengths unless given.
struct LinkSpec {
    m_1: Option<f64>,
    m_2: Option<f64>,
    i_1: Option<f64>,
    i_2: Option<f64>,
    l_1: Option<f64>,
    l_2: Option<f64>,
    l_c1: Option<f64>,
    l_c2: Option<f64>,
}

impl LinkSpec {
    fn resolve(&self) -> LinkParams {
        let d = LinkParams::default();
        let l_1 = self.l_1.unwrap_or(d.l_1);
        let l_2 = self.l_2.unwrap_or(d.l_2);
        LinkParams {
            m_1: self.m_1.unwrap_or(d.m_1),
            m_2: self.m_2.unwrap_or(d.m_2),
            i_1: self.i_1.unwrap_or(d.i_1),
            i_2: self.i_2.unwrap_or(d.i_2),
            l_1,
            l_2,
            l_c1: self.l_c1.unwrap_or(l_1 / 2.0),
            l_c2: self.l_c2.unwrap_or(l_2 / 2.0),
        }
    }
}

/// The fixed-base planar 2R arm of thesis §7.5: the Table 1 links on a fixed base.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmParams {
    pub links: LinkParams,
    /// Diagonal viscous friction on `[θ̇_1, θ̇_2]`, N·m·s/rad.
    pub friction: [f64; 2],
}

impl ArmParams {
    /// Checks every field; the first bad one is returned with its name.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.links.validate()?;
        for (k, &f) in self.friction.iter().enumerate() {
            check(&format!("friction[{k}]"), f, Bound::NonNegative)?;
        }
        Ok(())
    }
}

/// The configuration form of [`ArmParams`].
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmParamsSpec {
    pub m_1: Option<f64>,
    pub m_2: Option<f64>,
    pub i_1: Option<f64>,
    pub i_2: Option<f64>,
    pub l_1: Option<f64>,
    pub l_2: Option<f64>,
    pub l_c1: Option<f64>,
    pub l_c2: Option<f64>,
    pub friction: Option<[f64; 2]>,
}

impl ArmParamsSpec {
    /// Fills the unnamed fields from Table 1 and validates the result.
    pub fn resolve(&self) -> Result<ArmParams, ParamError> {
        let links = LinkSpec {
            m_1: self.m_1,
            m_2: self.m_2,
            i_1: self.i_1,
            i_2: self.i_2,
            l_1: self.l_1,
            l_2: self.l_2,
            l_c1: self.l_c1,
            l_c2: self.l_c2,
        }
        .resolve();
        let p = ArmParams { links, friction: self.friction.unwrap_or([0.0; 2]) };
        p.validate()?;
        Ok(p)
    }
}

/// Checks a scalar that is not a robot parameter (a payload mass, a wall stiffness) the same way.
pub fn check_positive(field: &str, value: f64) -> Result<(), ParamError> {
    check(field, value, Bound::Positive)
}

/// Checks a scalar that may be zero but not negative, nor NaN.
pub fn check_non_negative(field: &str, value: f64) -> Result<(), ParamError> {
    check(field, value, Bound::NonNegative)
}

/// Checks that a value is a finite number (positions, angles).
pub fn check_finite(field: &str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ParamError { field: field.to_string(), message: format!("must be a finite number, got {value}") })
    }
}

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

/// The largest magnitude any parameter may have, in SI units: no gain, stiffness, rate or
/// length of a mobile manipulator comes near it, and beyond it products of two overflow the
/// dynamics' conditioning long before they overflow a float.
pub const MAX_MAGNITUDE: f64 = 1e9;
/// The smallest value a strictly positive parameter may have (a radius of 1e-300 m is a zero).
pub const MIN_POSITIVE: f64 = 1e-9;
/// Masses of bodies, kg: below a gram the 1 ms plant step is unstable, above 100 t no WMM lifts it.
pub const MASS: (f64, f64) = (1e-3, 1e5);
/// Inertias about a CM, kg·m² (the wheels' 1e-4 of Table 1 lies well inside).
pub const INERTIA: (f64, f64) = (1e-7, 1e5);
/// Lengths of links, wheels and axles, m.
pub const LENGTH: (f64, f64) = (1e-3, 1e2);

/// A number as an error shows it: plain where that is short, else in exponent form (`1e300`,
/// not three hundred digits).
#[derive(Clone, Copy, Debug)]
pub struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a.is_finite() && a != 0.0 && !(1e-4..1e7).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

/// What a parameter may be; each check names the field on failure.
#[derive(Clone, Copy)]
enum Bound {
    Positive,
    NonNegative,
    /// Strictly inside `[lo, hi]`, in `unit`; zero allowed when `zero` (a massless wheel).
    Range {
        lo: f64,
        hi: f64,
        unit: &'static str,
        zero: bool,
    },
}

const fn range((lo, hi): (f64, f64), unit: &'static str, zero: bool) -> Bound {
    Bound::Range { lo, hi, unit, zero }
}

fn check(field: &str, value: f64, bound: Bound) -> Result<(), ParamError> {
    let bad = |message: String| ParamError { field: field.to_string(), message };
    if !value.is_finite() {
        return Err(bad(format!("must be a finite number, got {}", Num(value))));
    }
    match bound {
        Bound::Positive if !(MIN_POSITIVE..=MAX_MAGNITUDE).contains(&value) => {
            Err(bad(format!("must be from {MIN_POSITIVE:e} to {MAX_MAGNITUDE:e} (> 0), got {}", Num(value))))
        }
        Bound::NonNegative if !(0.0..=MAX_MAGNITUDE).contains(&value) => {
            Err(bad(format!("must be from 0 to {MAX_MAGNITUDE:e}, got {}", Num(value))))
        }
        Bound::Range { lo, hi, unit, zero } if !((lo..=hi).contains(&value) || (zero && value == 0.0)) => {
            let or_zero = if zero { " (or 0)" } else { "" };
            Err(bad(format!("must be from {lo:e} to {hi:e} {unit}{or_zero}, got {}", Num(value))))
        }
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
        check("m_1", self.m_1, range(MASS, "kg", false))?;
        check("m_2", self.m_2, range(MASS, "kg", false))?;
        check("i_1", self.i_1, range(INERTIA, "kg·m²", true))?;
        check("i_2", self.i_2, range(INERTIA, "kg·m²", true))?;
        check("l_1", self.l_1, range(LENGTH, "m", false))?;
        check("l_2", self.l_2, range(LENGTH, "m", false))?;
        check("l_c1", self.l_c1, range(LENGTH, "m", true))?;
        check("l_c2", self.l_c2, range(LENGTH, "m", true))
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
        check("m_w", self.m_w, range(MASS, "kg", true))?;
        check("i_w", self.i_w, range(INERTIA, "kg·m²", true))?;
        check("i_wd", self.i_wd, range(INERTIA, "kg·m²", true))?;
        check("m_b", self.m_b, range(MASS, "kg", false))?;
        check("i_b", self.i_b, range(INERTIA, "kg·m²", true))?;
        check("r", self.r, range(LENGTH, "m", false))?;
        check("b", self.b, range(LENGTH, "m", false))?;
        check("d", self.d, range(LENGTH, "m", true))?;
        check("l_a", self.l_a, range(LENGTH, "m", true))?;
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

/// Checks that a value is a finite number of at most [`MAX_MAGNITUDE`] (positions, angles).
pub fn check_finite(field: &str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value.abs() <= MAX_MAGNITUDE {
        Ok(())
    } else {
        Err(ParamError {
            field: field.to_string(),
            message: format!("must be a finite number from -{MAX_MAGNITUDE:e} to {MAX_MAGNITUDE:e}, got {}", Num(value)),
        })
    }
}

/// Checks a mass, kg ([`MASS`]).
pub fn check_mass(field: &str, value: f64) -> Result<(), ParamError> {
    check(field, value, range(MASS, "kg", false))
}

/// Checks an inertia about a CM, kg·m² ([`INERTIA`]).
pub fn check_inertia(field: &str, value: f64) -> Result<(), ParamError> {
    check(field, value, range(INERTIA, "kg·m²", false))
}

/// Checks a length, m ([`LENGTH`]).
pub fn check_length(field: &str, value: f64) -> Result<(), ParamError> {
    check(field, value, range(LENGTH, "m", false))
}

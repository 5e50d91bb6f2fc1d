//! Engineering units the Net F/T can be configured in, and counts-per-unit: how raw counts
//! become newtons and newton-metres. The sensor's units are whatever its web configuration
//! says; this module converts them to SI so callers always get N and N·m.
//!
//! Unit codes (TCP READCALINFO `force_units` / `torque_units` bytes) follow the public drivers
//! (listed in docs/protocols.md, Counts per unit): force 1 lbf, 2 N, 3 klbf, 4 kN, 5 kgf, 6 gf;
//! torque 1 lbf·in, 2 lbf·ft, 3 N·m, 4 N·mm, 5 kgf·cm, 6 kN·m.

use std::fmt;

const LBF: f64 = 4.448_221_615_260_5; // N, exact by definition (0.45359237 kg × 9.80665)
const G0: f64 = 9.806_65; // m/s², standard gravity
const INCH: f64 = 0.0254; // m
const FOOT: f64 = 0.3048; // m

/// Force unit of the sensor's output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ForceUnit {
    Lbf,
    Newton,
    Klbf,
    Kilonewton,
    Kgf,
    Gf,
}

/// Torque unit of the sensor's output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TorqueUnit {
    LbfInch,
    LbfFoot,
    NewtonMetre,
    NewtonMillimetre,
    KgfCentimetre,
    KilonewtonMetre,
}

/// Lower-case, with separators (`-`, `·`, `*`, `.`, space, `_`) removed: "N-m", "Nm", "N·m" and
/// "n m" all become "nm".
fn normalise(s: &str) -> String {
    s.chars().filter(|c| !matches!(c, '-' | '·' | '*' | '.' | ' ' | '_' | '\t' | '\u{22c5}')).flat_map(char::to_lowercase).collect()
}

impl ForceUnit {
    pub const ALL: [ForceUnit; 6] =
        [ForceUnit::Lbf, ForceUnit::Newton, ForceUnit::Klbf, ForceUnit::Kilonewton, ForceUnit::Kgf, ForceUnit::Gf];

    /// Newtons per one of this unit.
    pub const fn newtons(self) -> f64 {
        match self {
            ForceUnit::Lbf => LBF,
            ForceUnit::Newton => 1.0,
            ForceUnit::Klbf => 1000.0 * LBF,
            ForceUnit::Kilonewton => 1000.0,
            ForceUnit::Kgf => G0,
            ForceUnit::Gf => G0 / 1000.0,
        }
    }

    /// The READCALINFO code.
    pub const fn code(self) -> u8 {
        match self {
            ForceUnit::Lbf => 1,
            ForceUnit::Newton => 2,
            ForceUnit::Klbf => 3,
            ForceUnit::Kilonewton => 4,
            ForceUnit::Kgf => 5,
            ForceUnit::Gf => 6,
        }
    }

    pub const fn from_code(code: u8) -> Option<ForceUnit> {
        match code {
            1 => Some(ForceUnit::Lbf),
            2 => Some(ForceUnit::Newton),
            3 => Some(ForceUnit::Klbf),
            4 => Some(ForceUnit::Kilonewton),
            5 => Some(ForceUnit::Kgf),
            6 => Some(ForceUnit::Gf),
            _ => None,
        }
    }

    /// The unit string as the web configuration writes it (`scfgfu`).
    pub const fn symbol(self) -> &'static str {
        match self {
            ForceUnit::Lbf => "lbf",
            ForceUnit::Newton => "N",
            ForceUnit::Klbf => "klbf",
            ForceUnit::Kilonewton => "kN",
            ForceUnit::Kgf => "kgf",
            ForceUnit::Gf => "gf",
        }
    }

    /// Tolerant parse of a unit string ("N", "lbf", "lb", "kN", "kgf", …; case and separators
    /// ignored). `None` if unknown: never guess a unit.
    pub fn parse(s: &str) -> Option<ForceUnit> {
        match normalise(s).as_str() {
            "lbf" | "lb" | "lbs" | "pound" | "pounds" => Some(ForceUnit::Lbf),
            "n" | "newton" | "newtons" => Some(ForceUnit::Newton),
            "klbf" | "klb" | "kip" | "kips" => Some(ForceUnit::Klbf),
            "kn" | "kilonewton" | "kilonewtons" => Some(ForceUnit::Kilonewton),
            "kgf" | "kg" => Some(ForceUnit::Kgf),
            "gf" | "g" => Some(ForceUnit::Gf),
            _ => None,
        }
    }
}

impl TorqueUnit {
    pub const ALL: [TorqueUnit; 6] = [
        TorqueUnit::LbfInch,
        TorqueUnit::LbfFoot,
        TorqueUnit::NewtonMetre,
        TorqueUnit::NewtonMillimetre,
        TorqueUnit::KgfCentimetre,
        TorqueUnit::KilonewtonMetre,
    ];

    /// Newton-metres per one of this unit.
    pub const fn newton_metres(self) -> f64 {
        match self {
            TorqueUnit::LbfInch => LBF * INCH,
            TorqueUnit::LbfFoot => LBF * FOOT,
            TorqueUnit::NewtonMetre => 1.0,
            TorqueUnit::NewtonMillimetre => 0.001,
            TorqueUnit::KgfCentimetre => G0 * 0.01,
            TorqueUnit::KilonewtonMetre => 1000.0,
        }
    }

    pub const fn code(self) -> u8 {
        match self {
            TorqueUnit::LbfInch => 1,
            TorqueUnit::LbfFoot => 2,
            TorqueUnit::NewtonMetre => 3,
            TorqueUnit::NewtonMillimetre => 4,
            TorqueUnit::KgfCentimetre => 5,
            TorqueUnit::KilonewtonMetre => 6,
        }
    }

    pub const fn from_code(code: u8) -> Option<TorqueUnit> {
        match code {
            1 => Some(TorqueUnit::LbfInch),
            2 => Some(TorqueUnit::LbfFoot),
            3 => Some(TorqueUnit::NewtonMetre),
            4 => Some(TorqueUnit::NewtonMillimetre),
            5 => Some(TorqueUnit::KgfCentimetre),
            6 => Some(TorqueUnit::KilonewtonMetre),
            _ => None,
        }
    }

    /// The unit string as the web configuration writes it (`scfgtu`).
    pub const fn symbol(self) -> &'static str {
        match self {
            TorqueUnit::LbfInch => "lbf-in",
            TorqueUnit::LbfFoot => "lbf-ft",
            TorqueUnit::NewtonMetre => "N-m",
            TorqueUnit::NewtonMillimetre => "N-mm",
            TorqueUnit::KgfCentimetre => "kgf-cm",
            TorqueUnit::KilonewtonMetre => "kN-m",
        }
    }

    /// Tolerant parse ("N-m", "Nm", "N·m", "lbf-in", "in-lb", "Nmm", …). `None` if unknown.
    pub fn parse(s: &str) -> Option<TorqueUnit> {
        match normalise(s).as_str() {
            "lbfin" | "lbin" | "inlb" | "inlbf" => Some(TorqueUnit::LbfInch),
            "lbfft" | "lbft" | "ftlb" | "ftlbf" => Some(TorqueUnit::LbfFoot),
            "nm" | "newtonmetre" | "newtonmeter" => Some(TorqueUnit::NewtonMetre),
            "nmm" => Some(TorqueUnit::NewtonMillimetre),
            "kgfcm" | "kgcm" => Some(TorqueUnit::KgfCentimetre),
            "knm" => Some(TorqueUnit::KilonewtonMetre),
            _ => None,
        }
    }
}

/// A counts-per-unit value that is not a positive finite number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InvalidCounts {
    pub field: &'static str,
    pub value: f64,
}

impl fmt::Display for InvalidCounts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} = {} is not a positive finite number", self.field, self.value)
    }
}

impl std::error::Error for InvalidCounts {}

/// Counts per force unit and per torque unit, with the units: the sensor's calibration as it
/// reports it (web `cfgcpf`/`cfgcpt`/`scfgfu`/`scfgtu`, or TCP READCALINFO), or configured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CountsPerUnit {
    counts_per_force: f64,
    counts_per_torque: f64,
    force_unit: ForceUnit,
    torque_unit: TorqueUnit,
    /// Newtons per count, newton-metres per count.
    n_per_count: f64,
    nm_per_count: f64,
}

impl CountsPerUnit {
    /// Validated: both counts must be positive and finite.
    pub fn new(
        counts_per_force: f64,
        counts_per_torque: f64,
        force_unit: ForceUnit,
        torque_unit: TorqueUnit,
    ) -> Result<CountsPerUnit, InvalidCounts> {
        for (field, value) in [("counts_per_force", counts_per_force), ("counts_per_torque", counts_per_torque)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(InvalidCounts { field, value });
            }
        }
        Ok(CountsPerUnit {
            counts_per_force,
            counts_per_torque,
            force_unit,
            torque_unit,
            n_per_count: force_unit.newtons() / counts_per_force,
            nm_per_count: torque_unit.newton_metres() / counts_per_torque,
        })
    }

    /// Counts per N and per N·m.
    pub fn si(counts_per_newton: f64, counts_per_newton_metre: f64) -> Result<CountsPerUnit, InvalidCounts> {
        CountsPerUnit::new(counts_per_newton, counts_per_newton_metre, ForceUnit::Newton, TorqueUnit::NewtonMetre)
    }

    pub fn counts_per_force(&self) -> f64 {
        self.counts_per_force
    }
    pub fn counts_per_torque(&self) -> f64 {
        self.counts_per_torque
    }
    pub fn force_unit(&self) -> ForceUnit {
        self.force_unit
    }
    pub fn torque_unit(&self) -> TorqueUnit {
        self.torque_unit
    }

    /// Counts (Fx, Fy, Fz, Tx, Ty, Tz) → N and N·m.
    pub fn to_si(&self, counts: [i32; 6]) -> [f64; 6] {
        let mut w = [0.0; 6];
        for i in 0..6 {
            let scale = if i < 3 { self.n_per_count } else { self.nm_per_count };
            w[i] = f64::from(counts[i]) * scale;
        }
        w
    }

    /// N and N·m → counts, rounded and saturated to i32 (NaN → 0). For simulated sensors.
    pub fn to_counts(&self, wrench: [f64; 6]) -> [i32; 6] {
        let mut c = [0i32; 6];
        for i in 0..6 {
            let scale = if i < 3 { self.n_per_count } else { self.nm_per_count };
            // `as` saturates and maps NaN to 0.
            c[i] = (wrench[i] / scale).round() as i32;
        }
        c
    }
}

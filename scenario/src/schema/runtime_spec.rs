//! `[runtime]`: how real time treats an agent whose command is late — how long its previous
//! command is held, and what brings it back once it is out (docs/architecture.md, "Faults").

use cohort_plant::params::ParamError;
use serde::Deserialize;

/// The default hold budget, s: tens of milliseconds, as fieldbus and drive watchdogs are, and
/// longer than the 1–30 ms stalls a loaded non-real-time Linux shows at times.
pub const DEFAULT_HOLD_LIMIT: f64 = 0.05;
/// The default run of answers in time that re-admits an agent, s.
pub const DEFAULT_READMIT_AFTER: f64 = 0.1;
/// The longest hold budget and re-admission run a file may ask for, s.
pub const MAX_HOLD_LIMIT: f64 = 10.0;
pub const MAX_READMIT_AFTER: f64 = 60.0;

/// `[runtime]` of a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RuntimeSpec {
    /// The longest a late agent's previous command is held, s; past it the robot's actuators go
    /// to their safe state.
    #[serde(default = "default_hold_limit")]
    pub hold_limit: f64,
    /// What brings an agent that was out for lateness back.
    #[serde(default)]
    pub readmit: ReadmitSpec,
    /// `readmit = "in_time"`: answers in time for this long, s, re-admit it.
    #[serde(default = "default_readmit_after")]
    pub readmit_after: f64,
}

impl Default for RuntimeSpec {
    fn default() -> Self {
        RuntimeSpec { hold_limit: DEFAULT_HOLD_LIMIT, readmit: ReadmitSpec::InTime, readmit_after: DEFAULT_READMIT_AFTER }
    }
}

fn default_hold_limit() -> f64 {
    DEFAULT_HOLD_LIMIT
}

fn default_readmit_after() -> f64 {
    DEFAULT_READMIT_AFTER
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReadmitSpec {
    /// Back in control after `readmit_after` seconds of answers in time.
    #[default]
    InTime,
    /// Never: lateness past the hold budget is a latched fault, as a drive's.
    Latched,
}

/// The policy in ticks of one period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HoldTicks {
    /// Misses in a row held; one more puts the agent out.
    pub hold: u32,
    /// Answers in time in a row that re-admit it (`None`: latched).
    pub readmit: Option<u32>,
}

impl RuntimeSpec {
    /// Checks the bounds, naming the field under `[runtime]`.
    pub fn validate(&self) -> Result<(), ParamError> {
        let bounded = |field: &str, v: f64, min: f64, max: f64| {
            if v.is_finite() && (min..=max).contains(&v) {
                Ok(())
            } else {
                Err(ParamError {
                    field: format!("runtime.{field}"),
                    message: format!("must be between {min} and {max} s, got {}", cohort_plant::params::Num(v)),
                })
            }
        };
        bounded("hold_limit", self.hold_limit, 0.0, MAX_HOLD_LIMIT)?;
        bounded("readmit_after", self.readmit_after, 0.0, MAX_READMIT_AFTER)
    }

    /// The policy for a loop of `period` seconds: whole periods held (a budget shorter than
    /// one period holds none), and at least one answer in time to come back.
    pub fn ticks(&self, period: f64) -> HoldTicks {
        let whole = |s: f64| (s / period + 1e-9).floor().min(f64::from(u32::MAX)) as u32;
        HoldTicks { hold: whole(self.hold_limit), readmit: (self.readmit == ReadmitSpec::InTime).then(|| whole(self.readmit_after).max(1)) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_and_ticks() {
        let d: RuntimeSpec = toml::from_str("").unwrap();
        assert_eq!(d, RuntimeSpec::default());
        assert_eq!(d.ticks(1e-3), HoldTicks { hold: 50, readmit: Some(100) });
        assert_eq!(d.ticks(2e-3), HoldTicks { hold: 25, readmit: Some(50) });
        let latched: RuntimeSpec = toml::from_str("readmit = \"latched\"\nhold_limit = 0.0005").unwrap();
        assert_eq!(latched.ticks(1e-3), HoldTicks { hold: 0, readmit: None });
        let quick: RuntimeSpec = toml::from_str("readmit_after = 0.0").unwrap();
        assert_eq!(quick.ticks(1e-3).readmit, Some(1), "at least one answer in time");
    }

    #[test]
    fn bounds_name_the_field() {
        for (text, field) in [
            ("hold_limit = -0.1", "runtime.hold_limit"),
            ("hold_limit = 11.0", "runtime.hold_limit"),
            ("hold_limit = nan", "runtime.hold_limit"),
            ("readmit_after = 1e9", "runtime.readmit_after"),
        ] {
            let r: RuntimeSpec = toml::from_str(text).unwrap();
            assert_eq!(r.validate().unwrap_err().field, field, "{text}");
        }
        assert!(toml::from_str::<RuntimeSpec>("readmit = \"sometimes\"").is_err());
        assert!(toml::from_str::<RuntimeSpec>("fault_after = 3").is_err());
    }
}

//! Force control (docs/control.md, Hybrid impedance force control; thesis (3.18) and (7.5)):
//! hybrid impedance control of the fixed-base 2R arm against a wall, with the measured contact
//! force low-pass filtered (thesis §8.2).
//!
//! The law takes the measured force as a plain input, so the same code runs against the
//! in-process plant (S9) and against a Net F/T sensor read over UDP (S12).

pub mod config;
pub mod filter;
pub mod hybrid_impedance;

pub use config::{HybridGains, HybridImpedanceConfig, TangentialReference};
pub use filter::LowPass;
pub use hybrid_impedance::{HybridImpedance, Phase, StepError, SINGULAR_SIN_Q2};

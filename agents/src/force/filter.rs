//! First-order low-pass filter for the measured contact force (thesis §8.2: "the sensed signal
//! is filtered through a first order low pass filter").
//!
//! Discretisation: **exact for a held input** (zero-order hold). The continuous filter
//! `τ ẏ + y = u`, `τ = 1 / (2π f_c)`, fed a sample held constant over one period `T`, ends the
//! period at
//!
//! ```text
//! y_k = a y_{k−1} + (1 − a) u_k,    a = exp(−2π f_c T)
//! ```
//!
//! so the output at tick `k` is the continuous filter's state at the end of the period over which
//! `u_k` is held. This form has no warping of the cutoff (unlike the bilinear transform), its DC
//! gain is exactly 1 and it is stable for every cutoff, and it uses the newest sample at once
//! (no extra period of delay in the force loop).

use cohort_plant::params::{check_positive, ParamError};

/// A validated first-order low-pass filter with its one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass {
    /// Pole `a = exp(−2π f_c T)`, in `(0, 1)`.
    a: f64,
    cutoff_hz: f64,
    period: f64,
    /// Last output; `None` until the first sample (or after [`reset`](Self::reset) to `None`).
    state: Option<f64>,
}

impl LowPass {
    /// A filter with cutoff `cutoff_hz` (Hz) sampled every `period` (s), starting at zero.
    ///
    /// Errors name the field: `period` must be finite and > 0; `cutoff_hz` finite, > 0 and below
    /// the Nyquist frequency `1 / (2 period)` (a higher cutoff would not filter anything the
    /// samples can represent, so asking for one is a configuration mistake).
    pub fn new(cutoff_hz: f64, period: f64) -> Result<Self, ParamError> {
        check_positive("period", period)?;
        check_positive("cutoff_hz", cutoff_hz)?;
        let nyquist = 0.5 / period;
        if cutoff_hz >= nyquist {
            return Err(ParamError {
                field: "cutoff_hz".into(),
                message: format!("must be below the Nyquist frequency {nyquist} Hz, got {cutoff_hz}"),
            });
        }
        let a = (-std::f64::consts::TAU * cutoff_hz * period).exp();
        Ok(LowPass { a, cutoff_hz, period, state: Some(0.0) })
    }

    /// The same filter, but taking its first sample as its initial state (no start-up transient
    /// when the signal is already far from zero, e.g. a restart while in contact).
    pub fn primed_by_first_sample(mut self) -> Self {
        self.state = None;
        self
    }

    pub fn cutoff_hz(&self) -> f64 {
        self.cutoff_hz
    }

    pub fn period(&self) -> f64 {
        self.period
    }

    /// The pole `a = exp(−2π f_c T)`.
    pub fn pole(&self) -> f64 {
        self.a
    }

    /// Sets the state (`None`: take the next sample as the state).
    pub fn reset(&mut self, state: Option<f64>) {
        self.state = state;
    }

    /// The last output (`None` if primed and not yet fed).
    pub fn output(&self) -> Option<f64> {
        self.state
    }

    /// Feeds one sample and returns the new output. A non-finite sample is not filtered: the state
    /// is kept and the sample is returned, so the caller sees the fault instead of a poisoned state.
    #[inline]
    pub fn update(&mut self, u: f64) -> f64 {
        if !u.is_finite() {
            return u;
        }
        let y = match self.state {
            None => u,
            Some(prev) => self.a * prev + (1.0 - self.a) * u,
        };
        self.state = Some(y);
        y
    }
}

//! The Cohort runtime: messages, iceoryx2 plumbing, the scheduler, supervision, timing.

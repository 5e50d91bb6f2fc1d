//! Controllers of the Cohort agents (CONTROL.md): pure code, an observation in, a command out.

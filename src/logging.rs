//! The one log subscriber of every `cohort` process: diagnostics (not a run's results, which
//! go to stdout) on stderr as `level: message`. The level comes from `--log` or the
//! `COHORT_LOG` environment variable (e.g. `warn`, `info`, `debug`, `cohort=debug`), default
//! `warn`; children inherit it. iceoryx2's own diagnostics are routed here through its `log`
//! backend. Nothing logs from a steady-state loop: loops count, and report once at the end.

use std::io::Write;

/// The environment variable that sets the level (and carries `--log` to the children).
pub const ENV: &str = "COHORT_LOG";

/// `--log LEVEL`: comma-separated directives, each a level (`off error warn info debug trace`),
/// a module (all of its logs), or `module=level`.
pub fn parse_level(s: &str) -> Result<String, String> {
    const LEVELS: [&str; 6] = ["off", "error", "warn", "info", "debug", "trace"];
    let module = |m: &str| !m.is_empty() && m.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':');
    let directive_ok = |d: &str| match d.split_once('=') {
        Some((m, level)) => module(m) && LEVELS.contains(&level.to_ascii_lowercase().as_str()),
        None => LEVELS.contains(&d.to_ascii_lowercase().as_str()) || module(d),
    };
    if !s.is_empty() && s.split(',').all(directive_ok) {
        Ok(s.to_string())
    } else {
        Err(format!("`{s}`: expected levels (off, error, warn, info, debug, trace), modules, or module=level, comma-separated"))
    }
}

/// Installs the subscriber; `flag` (from `--log`) wins over the environment.
pub fn init(flag: Option<&str>) {
    if let Some(level) = flag {
        // Single-threaded here (before any child or thread starts): children inherit it.
        std::env::set_var(ENV, level);
    }
    let spec = std::env::var(ENV).unwrap_or_else(|_| "warn".into());
    let mut builder = env_logger::Builder::new();
    builder.parse_filters(&spec).format(|buf, r| writeln!(buf, "{}: {}", r.level().as_str().to_ascii_lowercase(), r.args()));
    if builder.try_init().is_ok() {
        iceoryx2::prelude::set_log_level(iceoryx2_level(log::max_level()));
    }
}

fn iceoryx2_level(l: log::LevelFilter) -> iceoryx2::prelude::LogLevel {
    use iceoryx2::prelude::LogLevel;
    match l {
        log::LevelFilter::Off => LogLevel::Fatal,
        log::LevelFilter::Error => LogLevel::Error,
        log::LevelFilter::Warn => LogLevel::Warn,
        log::LevelFilter::Info => LogLevel::Info,
        log::LevelFilter::Debug => LogLevel::Debug,
        log::LevelFilter::Trace => LogLevel::Trace,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_are_checked() {
        for ok in ["warn", "INFO", "cohort=debug", "off", "iceoryx2=error,cohort=trace", "cohort", "cohort::roles=info"] {
            assert!(parse_level(ok).is_ok(), "{ok}");
        }
        for bad in ["", "cohort=", "warn,foo=bogus", "a b", "=warn", "cohort=loud"] {
            assert!(parse_level(bad).is_err(), "{bad}");
        }
    }
}

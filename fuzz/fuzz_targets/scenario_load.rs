//! Scenario files: TOML parsing, every field's validation, building the plant and agents.
#![no_main]

use cohort_scenario::Scenario;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // `Scenario::load` refuses files that are not UTF-8 before parsing; the rest is here.
    let Ok(text) = std::str::from_utf8(data) else { return };
    match Scenario::parse(text, "fuzz.toml") {
        // What loads has at least one tick, and its text is kept as read.
        Ok(s) => assert!(s.ticks() >= 1 && s.text() == text),
        // Every refusal names the file, and a line only where the text has one.
        Err(e) => {
            assert_eq!(e.file, "fuzz.toml");
            let lines = text.lines().count().max(1);
            assert!(e.line.is_none_or(|l| (1..=lines + 1).contains(&l)), "line {:?} of {lines}: {e}", e.line);
            assert!(!e.to_string().contains('\n'), "a refusal is one line: {e}");
        }
    }
});

//! The record's columns are named from the scenario before any tick; every shipped scenario's
//! rows fill exactly those columns (the recorder asserts it on every row).

use cohort_scenario::closed_loop::ClosedLoop;
use cohort_scenario::recorder::Recorder;
use cohort_scenario::Scenario;
use std::path::PathBuf;

#[test]
fn every_shipped_scenario_fills_its_named_columns() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let s = Scenario::load(&path).unwrap();
        let r = Recorder::new(&s, 1);
        let names = r.record().names.clone();
        assert_eq!(names[0], "time");
        assert!(r.record().columns.iter().all(Vec::is_empty), "{}: named, not yet filled", path.display());
        let unique: std::collections::BTreeSet<_> = names.iter().collect();
        assert_eq!(unique.len(), names.len(), "{}: duplicate column names", path.display());
        let mut sim = ClosedLoop::new(&s).unwrap();
        let mut r = r;
        sim.run(3, &mut r).unwrap();
        assert_eq!(r.record().names, names, "{}: the schema does not change while recording", path.display());
        assert!(r.record().columns.iter().all(|c| c.len() == 3), "{}", path.display());
        let n = s.spec.agents.len();
        let k = s.spec.plant.kind;
        for i in 0..n {
            assert!(r.record().column(&format!("agent{i}.sensed[{}]", k.sensing_len() - 1)).is_some());
            assert!(r.record().column(&format!("agent{i}.sensed[{}]", k.sensing_len())).is_none());
            assert!(r.record().column(&format!("agent{i}.command[{}]", k.command_kind().len() - 1)).is_some());
        }
        seen += 1;
    }
    assert!(seen >= 16, "only {seen} scenarios found");
}

/// A criterion whose window the run never reaches is reported as not judged, with the reason,
/// never as a NaN that fails; the criteria it could judge still count.
#[test]
fn a_window_beyond_the_run_is_not_judged() {
    use cohort_scenario::criteria::Metrics;
    let s = Scenario::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/s05_two_wmm_bar.toml")).unwrap();
    let mut sim = ClosedLoop::new(&s).unwrap();
    let mut m = Metrics::new(&s);
    sim.run(3000, &mut m).unwrap(); // 3 s; base_error is judged from 4 s on, payload_error from 2 s
    let results = m.results();
    let get = |name: &str| results.iter().find(|r| r.name == name).unwrap().clone();
    let base = get("base_error");
    assert!(base.not_judged.as_deref().is_some_and(|w| w.contains("starts at 4 s")), "{base}");
    assert!(base.passed && base.to_string().contains("not judged"));
    let payload = get("payload_error");
    assert!(payload.not_judged.is_none() && payload.measured.is_finite() && payload.passed, "{payload}");
    assert!(m.passed());
    // Run on past 4 s: now it is judged.
    sim.run(1500, &mut m).unwrap();
    assert!(m.results().iter().all(|r| r.not_judged.is_none()));
}

//! The layer rule, checked on the manifests: every dependency points down. The maths
//! (plant, agents) knows nothing of scenarios, IPC or records; no crate that talks iceoryx2
//! depends on the crate that defines the controller trait.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// Each workspace crate's normal (non-dev) dependencies, by name.
fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run cargo metadata");
    assert!(out.status.success(), "cargo metadata: {}", String::from_utf8_lossy(&out.stderr));
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("metadata JSON");
    let mut g = BTreeMap::new();
    for p in meta["packages"].as_array().expect("packages") {
        let deps = p["dependencies"]
            .as_array()
            .expect("dependencies")
            .iter()
            .filter(|d| d["kind"].is_null())
            .map(|d| d["name"].as_str().unwrap_or_default().to_string())
            .collect();
        g.insert(p["name"].as_str().unwrap_or_default().to_string(), deps);
    }
    g
}

/// Everything `name` depends on, directly or through workspace crates.
fn closure(g: &BTreeMap<String, BTreeSet<String>>, name: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut todo = vec![name.to_string()];
    while let Some(n) = todo.pop() {
        for d in g.get(&n).into_iter().flatten() {
            if seen.insert(d.clone()) {
                todo.push(d.clone());
            }
        }
    }
    seen
}

#[test]
fn every_dependency_points_down() {
    let g = graph();
    for c in ["cohort-plant", "cohort-agents", "cohort-scenario", "cohort-record", "cohort-msgs", "cohort-runtime", "cohort-io"] {
        assert!(g.contains_key(c), "{c} is a workspace crate");
    }
    let deps = |c: &str| closure(&g, c);
    let ours = |c: &str| deps(c).into_iter().filter(|d| d.starts_with("cohort-")).collect::<BTreeSet<_>>();
    let set = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<BTreeSet<_>>();
    // Maths at the bottom.
    assert_eq!(ours("cohort-plant"), set(&[]));
    assert_eq!(ours("cohort-agents"), set(&["cohort-plant"]), "control knows only the model");
    assert!(!deps("cohort-agents").contains("iceoryx2") && !deps("cohort-plant").contains("iceoryx2"));
    // Scenarios and records are pure too: no IPC.
    assert_eq!(ours("cohort-scenario"), set(&["cohort-plant", "cohort-agents", "cohort-record"]));
    assert_eq!(ours("cohort-record"), set(&[]));
    assert!(!deps("cohort-scenario").contains("iceoryx2"));
    // Infrastructure never depends on controllers, scenarios or records.
    for infra in ["cohort-msgs", "cohort-runtime", "cohort-io"] {
        for above in ["cohort-agents", "cohort-scenario", "cohort-record"] {
            assert!(!deps(infra).contains(above), "{infra} must not depend on {above}");
        }
    }
    // Every library crate that talks iceoryx2 stays clear of the controller trait's crate. The
    // binary (`cohort`) sits above all of them by design: it wires the layers together.
    for (c, _) in g.iter().filter(|(c, _)| c.starts_with("cohort-") && deps(c).contains("iceoryx2")) {
        assert!(!deps(c).contains("cohort-agents"), "{c} talks iceoryx2 and depends on cohort-agents");
    }
}

//! `cohort model wmm` end to end: the real binary against the independent symbolic reference,
//! and its handling of malformed input (one line on stderr, exit code 2).

use serde_json::Value;
use std::process::{Command, Output};

fn cohort(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cohort")).args(args).output().expect("run cohort")
}

fn floats(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(floats).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap()],
        _ => panic!("unexpected JSON {v}"),
    }
}

fn csv(v: &Value) -> String {
    floats(v).iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(",")
}

fn reference_cases() -> Vec<Value> {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/plant/tests/reference/wmm_reference.json")).unwrap();
    let doc: Value = serde_json::from_str(&text).unwrap();
    doc["cases"].as_array().unwrap().clone()
}

fn check_against(out: &Output, case: &Value) {
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    let got: Value = serde_json::from_slice(&out.stdout).expect("stdout is one JSON object");
    for key in ["H", "h", "J", "Jdot_zd", "ee", "kinetic_energy"] {
        let (a, b) = (floats(&got[key]), floats(&case[key]));
        assert_eq!(a.len(), b.len(), "{key}");
        let scale = b.iter().fold(1e-3f64, |m, v| m.max(v.abs()));
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-12 * scale, "{key}: {x} vs {y}");
        }
    }
    assert_eq!(floats(&got["H"]).len(), 16);
    assert_eq!(got["H"].as_array().unwrap().len(), 4, "H is a list of 4 rows");
    assert_eq!(got["J"].as_array().unwrap().len(), 2, "J is a list of 2 rows");
}

#[test]
fn default_robot_matches_reference() {
    let cases = reference_cases();
    let defaults: Vec<&Value> = cases.iter().filter(|c| c["params"]["m_b"].as_f64() == Some(17.25)).collect();
    assert!(!defaults.is_empty());
    for case in defaults {
        let out = cohort(&["model", "wmm", "--q", &csv(&case["q"]), "--zd", &csv(&case["zd"])]);
        check_against(&out, case);
    }
}

#[test]
fn params_file_overrides_the_robot() {
    let cases = reference_cases();
    let case = cases.iter().find(|c| c["params"]["m_b"].as_f64() != Some(17.25)).expect("a non-default case");
    let dir = std::env::temp_dir().join(format!("cohort-cli-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("robot.toml");
    let toml_text: String = case["params"].as_object().unwrap().iter().map(|(k, v)| format!("{k} = {v}\n")).collect();
    std::fs::write(&file, toml_text).unwrap();
    let out = cohort(&["model", "wmm", "--q", &csv(&case["q"]), "--zd", &csv(&case["zd"]), "--params", file.to_str().unwrap()]);
    check_against(&out, case);
    std::fs::remove_dir_all(&dir).unwrap();
}

fn assert_one_line_error(out: &Output, needle: &str) {
    assert_eq!(out.status.code(), Some(2), "exit code");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "one line expected, got {err:?}");
    assert!(err.contains(needle), "{err:?} should mention {needle:?}");
    assert!(out.stdout.is_empty());
}

#[test]
fn malformed_input_is_one_line_and_exit_2() {
    assert_one_line_error(&cohort(&["model", "wmm", "--q", "0,0,0,0,0,0", "--zd", "0,0,0,0"]), "--q needs 7");
    assert_one_line_error(&cohort(&["model", "wmm", "--q", "0,0,0,0,0,0,x", "--zd", "0,0,0,0"]), "not a number");
    assert_one_line_error(&cohort(&["model", "wmm", "--q", "0,0,0,0,0,0,0", "--zd", "0,0,NaN,0"]), "--zd");
    assert_one_line_error(&cohort(&["model", "wmm", "--q", "0,0,0,0,0,0,0", "--zd", "1,2,3,4,5"]), "--zd needs 4");
    let dir = std::env::temp_dir().join(format!("cohort-cli-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.toml");
    std::fs::write(&file, "m_b = 17.0\nr = -0.05\n").unwrap();
    let out = cohort(&["model", "wmm", "--q", "0,0,0,0,0,0,0", "--zd", "0,0,0,0", "--params", file.to_str().unwrap()]);
    assert_one_line_error(&out, "bad.toml:2: field `r`");
    std::fs::write(&file, "m_b = 17.0\nwheel = 3\n").unwrap();
    let out = cohort(&["model", "wmm", "--q", "0,0,0,0,0,0,0", "--zd", "0,0,0,0", "--params", file.to_str().unwrap()]);
    assert_one_line_error(&out, "wheel");
    std::fs::remove_dir_all(&dir).unwrap();
}

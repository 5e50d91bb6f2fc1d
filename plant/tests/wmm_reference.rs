//! The WMM model against an independent symbolic derivation (sympy, 30-digit arithmetic):
//! `reference/wmm_reference.py` writes `reference/wmm_reference.json`; this test reads it.

use cohort_plant::params::WmmParamsSpec;
use cohort_plant::wmm::{dynamics, Coords};
use nalgebra::Vector4;
use serde_json::Value;

fn floats(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(floats).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap()],
        _ => panic!("unexpected JSON {v}"),
    }
}

fn assert_close(name: &str, case: usize, ours: &[f64], reference: &[f64]) {
    assert_eq!(ours.len(), reference.len(), "{name}: length");
    let scale = reference.iter().fold(1e-3f64, |m, v| m.max(v.abs()));
    for (k, (a, b)) in ours.iter().zip(reference).enumerate() {
        assert!((a - b).abs() <= 1e-12 * scale, "case {case} {name}[{k}]: ours {a} vs symbolic {b}");
    }
}

#[test]
fn model_matches_symbolic_reference() {
    let text = include_str!("reference/wmm_reference.json");
    let doc: Value = serde_json::from_str(text).unwrap();
    let cases = doc["cases"].as_array().unwrap();
    assert!(cases.len() >= 8, "reference data has {} cases", cases.len());
    let mut non_default = 0;
    for (i, c) in cases.iter().enumerate() {
        let spec: WmmParamsSpec = serde_json::from_value(c["params"].clone()).unwrap();
        let p = spec.resolve().unwrap();
        non_default += usize::from(p != cohort_plant::WmmParams::default());
        let q: [f64; 7] = floats(&c["q"]).try_into().unwrap();
        let zd: [f64; 4] = floats(&c["zd"]).try_into().unwrap();
        let d = dynamics(&p, &Coords::from(q), &Vector4::from(zd));
        // The reference is row-major; nalgebra stores column-major, so compare transposes.
        assert_close("H", i, d.mass.transpose().as_slice(), &floats(&c["H"]));
        assert_close("h", i, d.bias.as_slice(), &floats(&c["h"]));
        assert_close("J", i, d.jacobian.transpose().as_slice(), &floats(&c["J"]));
        assert_close("Jdot_zd", i, d.jdot_zd.as_slice(), &floats(&c["Jdot_zd"]));
        assert_close("ee", i, d.ee.as_slice(), &floats(&c["ee"]));
        assert_close("kinetic_energy", i, &[d.kinetic_energy], &floats(&c["kinetic_energy"]));
    }
    assert!(non_default >= 2, "reference must exercise non-default parameters");
}

//! `cohort bench ipc` end to end with a tiny sample count: two real processes, every variant
//! produces samples, the output parses, and the run leaves nothing in shared memory. Only
//! properties are asserted, never timings (this runs on noisy shared machines).

mod common;

use common::leftovers_with_prefix as leftovers;
use std::process::Command;

const VARIANTS: [&str; 6] =
    ["ours blocking", "raw iceoryx2 blocking", "udp loopback blocking", "ours spinning", "raw iceoryx2 spinning", "udp loopback spinning"];

#[test]
fn every_variant_measures_and_nothing_is_left_behind() {
    let out = std::env::temp_dir().join(format!("cohort-bench-ipc-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = Command::new(env!("CARGO_BIN_EXE_cohort"))
        .args(["bench", "ipc", "--samples", "40", "--blocks", "2", "--interval-us", "0", "--out"])
        .arg(&out)
        .output()
        .expect("run cohort");
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{text}{}", String::from_utf8_lossy(&o.stderr));

    // One row per variant: name, hop count, then p50 p90 p99 p99.9 max rtt/2 allocs as numbers.
    for name in VARIANTS {
        let row = text
            .lines()
            .find(|l| l.starts_with(name) && l[name.len()..].starts_with(' '))
            .unwrap_or_else(|| panic!("no row {name}: {text}"));
        let nums: Vec<f64> = row[name.len()..].split_whitespace().map(|x| x.parse().unwrap_or_else(|_| panic!("{row}"))).collect();
        assert_eq!(nums.len(), 8, "{row}");
        assert_eq!(nums[0], 80.0, "two one-way hops per recorded round trip: {row}");
        // Percentiles are ordered and positive; the exact max may sit a rounding step (HDR's
        // 3 significant digits) below the top percentile's bucket.
        assert!(nums[1] > 0.0 && nums[1..5].windows(2).all(|w| w[0] <= w[1]), "{row}");
        assert!(nums[5] >= nums[4] * 0.99, "{row}");
    }
    for wait in ["blocking", "spinning"] {
        let row =
            text.lines().find(|l| l.starts_with(&format!("ratio ours/raw {wait}"))).unwrap_or_else(|| panic!("no ratio {wait}: {text}"));
        let v: Vec<f64> = row.split_whitespace().filter_map(|x| x.parse().ok()).collect();
        assert!(v.len() == 2 && v.iter().all(|r| r.is_finite() && *r > 0.0), "{row}");
    }

    // The files a report is built from.
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("ipc.json")).unwrap()).unwrap();
    let variants = json["variants"].as_array().unwrap();
    assert_eq!(variants.len(), 6);
    for v in variants {
        assert_eq!(v["hop_ns"]["count"], 80);
        let hgrm = std::fs::read_to_string(out.join(v["hgrm"].as_str().unwrap())).unwrap();
        assert!(hgrm.contains("Percentile") && hgrm.contains("Total count    =           80"), "{hgrm}");
    }

    // The run's iceoryx2 prefix is named, and nothing with it is left.
    let prefix = text.lines().find_map(|l| l.strip_prefix("iceoryx2 prefix ")).and_then(|r| r.split(':').next()).expect("prefix line");
    assert!(prefix.starts_with("cohort_"), "{prefix}");
    assert!(text.contains(", 0 left"), "{text}");
    assert_eq!(leftovers(prefix), Vec::<String>::new());
    let _ = std::fs::remove_dir_all(&out);
}

//! Every figure family from a synthetic record (and S5 from a short real run): well-formed,
//! titled SVG; missing or ragged columns draw less and never panic.

use super::write_figures;
use cohort_scenario::closed_loop::ClosedLoop;
use cohort_scenario::criteria::Metrics;
use cohort_scenario::recorder::{Both, Record, Recorder};
use cohort_scenario::{FaultKind, FaultSpec, ObstacleZone, Scenario, ScenarioSpec};
use std::path::{Path, PathBuf};

fn scenario(file: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(file);
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// A fresh folder for one test's figures: under `$COHORT_FIGURES` when set (kept there for
/// a person to look at), else under the system's temporary folder (removed by [`done`]).
fn out_dir(name: &str) -> PathBuf {
    let d = match std::env::var_os("COHORT_FIGURES") {
        Some(root) => PathBuf::from(root).join(name),
        None => std::env::temp_dir().join(format!("cohort-figures-{}-{name}", std::process::id())),
    };
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn done(dir: PathBuf) {
    if std::env::var_os("COHORT_FIGURES").is_none() {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// A record of `rows` ticks of 10 ms, each column `f(t)`.
fn record(rows: usize, cols: Vec<Col>) -> Record {
    let mut r = Record::default();
    let time: Vec<f64> = (0..rows).map(|k| k as f64 * 0.01).collect();
    r.names.push("time".into());
    r.columns.push(time.clone());
    for (name, f) in cols {
        r.names.push(name);
        r.columns.push(time.iter().map(|&t| f(t)).collect());
    }
    r
}

type Col = (String, Box<dyn Fn(f64) -> f64>);

fn col(name: impl Into<String>, f: impl Fn(f64) -> f64 + 'static) -> Col {
    (name.into(), Box::new(f))
}

/// Checks that `svg` is one balanced `<svg>` element (tags nest, attributes quoted).
fn assert_well_formed(svg: &str, title: &str) {
    let body = svg.trim_start();
    assert!(body.starts_with("<svg") || body.starts_with("<?xml"), "not an SVG: {}", &body[..body.len().min(80)]);
    let mut stack: Vec<&str> = Vec::new();
    let mut rest = body;
    while let Some(open) = rest.find('<') {
        let close = rest[open..].find('>').expect("unclosed tag") + open;
        let tag = &rest[open + 1..close];
        assert_eq!(tag.matches('"').count() % 2, 0, "unbalanced quotes in <{tag}>");
        if let Some(name) = tag.strip_prefix('/') {
            assert_eq!(stack.pop(), Some(name.trim()), "mismatched </{name}>");
        } else if !tag.starts_with('?') && !tag.starts_with('!') && !tag.ends_with('/') {
            stack.push(tag.split_whitespace().next().unwrap_or(""));
        }
        rest = &rest[close + 1..];
    }
    assert!(stack.is_empty(), "unclosed elements {stack:?}");
    assert!(svg.contains(title), "title {title:?} missing");
}

fn check(paths: &[PathBuf], id: &str, expect: &[(&str, &str)]) {
    let names: Vec<String> = paths.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
    for (what, title) in expect {
        let file = format!("{id}-{what}.svg");
        let k = names.iter().position(|n| *n == file).unwrap_or_else(|| panic!("{file} not written: {names:?}"));
        let svg = std::fs::read_to_string(&paths[k]).unwrap();
        assert!(svg.len() > 1000, "{file} nearly empty");
        assert_well_formed(&svg, &format!("{id} — {title}"));
    }
}

fn collective_columns(n: usize, links: bool) -> Vec<Col> {
    let mut c = vec![
        col("payload.x", |t| 0.5 + 0.1 * t + 0.02 * (-t).exp()),
        col("payload.y", |t| 0.25 * (0.2 * std::f64::consts::PI * t).sin()),
        col("payload.psi", |t| 0.01 * (-t).exp()),
        col("payload_ref.x", |t| 0.5 + 0.1 * t),
        col("payload_ref.y", |t| 0.25 * (0.2 * std::f64::consts::PI * t).sin()),
        col("payload_ref.psi", |_| 0.0),
    ];
    if links {
        c.push(col("internal.link0_1", |t| 1.0 + (-t).exp()));
        c.push(col("internal.link0_2", |t| 1.0 - 0.5 * (-t).exp()));
        c.push(col("internal.link1_2", |t| 1.0 + 0.1 * (3.0 * t).sin()));
    }
    for i in 0..n {
        let a = i as f64 * std::f64::consts::TAU / n as f64;
        let (cx, cy) = (a.cos(), a.sin());
        for (p, r) in [("ee", 0.3), ("shoulder", 1.0), ("axle", 1.2)] {
            c.push(col(format!("agent{i}.{p}.x"), move |t| 0.5 + 0.1 * t + r * cx + 0.01 * (-t).exp()));
            c.push(col(format!("agent{i}.{p}.y"), move |t| r * cy + 0.25 * (0.2 * std::f64::consts::PI * t).sin()));
        }
        for (p, r) in [("ee_ref", 0.3), ("shoulder_ref", 1.0)] {
            c.push(col(format!("agent{i}.{p}.x"), move |t| 0.5 + 0.1 * t + r * cx));
            c.push(col(format!("agent{i}.{p}.y"), move |t| r * cy + 0.25 * (0.2 * std::f64::consts::PI * t).sin()));
        }
        c.push(col(format!("agent{i}.theta1"), |t| 0.1 * t));
        for k in 0..4 {
            c.push(col(format!("agent{i}.command[{k}]"), move |t| (k as f64 + 1.0) * (t + i as f64).sin()));
        }
        c.push(col(format!("agent{i}.safe"), move |t| if i == 2 && t >= 1.5 { 1.0 } else { 0.0 }));
    }
    c
}

#[test]
fn collective_figures_from_a_synthetic_record() {
    let mut spec = scenario("s11_agent_failure.toml").spec;
    spec.agents.truncate(3);
    spec.faults = vec![FaultSpec { agent: 2, at: 1.5, kind: FaultKind::Kill }];
    let dir = out_dir("collective");
    let paths = write_figures(&record(300, collective_columns(3, true)), &spec, &dir).unwrap();
    check(
        &paths,
        "S11",
        &[
            ("trajectories", "paths in the plane"),
            ("errors", "tracking errors"),
            ("internal-forces", "internal forces"),
            ("torques", "motor torques"),
        ],
    );
    let errors = std::fs::read_to_string(dir.join("S11-errors.svg")).unwrap();
    assert!(errors.contains("wmm-3 lost (1.50 s)"), "the loss of agent 2 is marked");
    done(dir);
}

/// A unicycle scenario's spec (the plant kind chooses the figures), with the bounds the record is drawn against.
fn unicycle_spec() -> ScenarioSpec {
    let mut spec = scenario("s03_unicycles_head_on.toml").spec;
    spec.id = "S3".into();
    spec.obstacles = vec![ObstacleZone { centre: [5.0, 10.0], detection: 4.0, avoidance: 2.0 }];
    spec.criteria.tracking_error = Some(cohort_scenario::Bound { max: 0.05, after: 30.0 });
    spec.criteria.robot_distance = Some(1.0);
    spec
}

#[test]
fn unicycle_figures_from_a_synthetic_record() {
    let w = std::f64::consts::PI / 30.0;
    let mut c = Vec::new();
    for i in 0..2 {
        let (cx, ph) = (5.0 + 10.0 * i as f64, std::f64::consts::PI * (1 - i) as f64);
        c.push(col(format!("agent{i}.x"), move |t| cx + 5.0 * (w * t + ph).cos() * (1.0 - (-t).exp())));
        c.push(col(format!("agent{i}.y"), move |t| 15.0 + 5.0 * (w * t + ph).sin() * (1.0 - (-t).exp())));
        c.push(col(format!("agent{i}.phi"), move |t| w * t));
        c.push(col(format!("agent{i}.ref.x"), move |t| cx + 5.0 * (w * t + ph).cos()));
        c.push(col(format!("agent{i}.ref.y"), move |t| 15.0 + 5.0 * (w * t + ph).sin()));
        c.push(col(format!("agent{i}.command[0]"), |t| 0.5 + 0.1 * (-t).exp()));
        c.push(col(format!("agent{i}.command[1]"), move |_| w));
        c.push(col(format!("agent{i}.safe"), |_| 0.0));
    }
    let dir = out_dir("unicycle");
    let paths = write_figures(&record(6000, c), &unicycle_spec(), &dir).unwrap();
    check(
        &paths,
        "S3",
        &[("trajectories", "paths in the plane"), ("errors", "position errors"), ("distances", "clearances"), ("commands", "commands")],
    );
    check(&paths, "S3", &[("errors-zoom", "position errors, t ≥ 30 s")]);
    let plane = std::fs::read_to_string(dir.join("S3-trajectories.svg")).unwrap();
    assert!(plane.contains("obstacle: avoidance radius"));
    let zoom = std::fs::read_to_string(dir.join("S3-errors-zoom.svg")).unwrap();
    assert!(zoom.contains("bound 50 mm (off scale)"), "a far bound is named, not drawn");
    done(dir);
}

#[test]
fn a_follower_is_measured_against_its_formation_slot() {
    let spec = scenario("s04_leader_follower.toml").spec;
    let c = vec![
        col("agent0.x", |t| 0.5 * t),
        col("agent0.y", |_| 0.0),
        col("agent0.phi", |_| 0.0),
        col("agent1.x", |t| 0.5 * t + (-t).exp()),
        col("agent1.y", |_| 2.0),
        col("agent1.phi", |_| 0.0),
    ];
    let dir = out_dir("formation");
    let paths = write_figures(&record(3000, c), &spec, &dir).unwrap();
    check(&paths, "S4", &[("trajectories", "paths in the plane"), ("errors", "position errors"), ("distances", "clearances")]);
    let errors = std::fs::read_to_string(dir.join("S4-errors.svg")).unwrap();
    assert!(errors.contains("follower to its slot"));
    done(dir);
}

#[test]
fn arm_figures_from_a_synthetic_record() {
    let spec = scenario("s09_force_control.toml").spec;
    let c = vec![
        col("agent0.q1", |t| 1.1 + 0.01 * t),
        col("agent0.q2", |t| -1.4 + 0.01 * t),
        col("agent0.qd1", |_| 0.01),
        col("agent0.qd2", |_| 0.01),
        col("agent0.ee.x", |t| 0.57 + (0.03 * t).min(0.032)),
        col("agent0.ee.y", |_| 0.35),
        col("agent0.contact.x", |t| -(5000.0 * (0.57 + (0.03 * t).min(0.032) - 0.6)).max(0.0)),
        col("agent0.contact.y", |_| 0.0),
        col("agent0.command[0]", |t| t.sin()),
        col("agent0.command[1]", |t| t.cos()),
        col("agent0.safe", |_| 0.0),
    ];
    let dir = out_dir("arm");
    let paths = write_figures(&record(600, c), &spec, &dir).unwrap();
    check(
        &paths,
        "S9",
        &[
            ("trajectories", "arm and EE path"),
            ("contact-force", "contact force"),
            ("joints", "joint angles"),
            ("torques", "joint torques"),
        ],
    );
    let force = std::fs::read_to_string(dir.join("S9-contact-force.svg")).unwrap();
    assert!(force.contains("set-point F_d = 10 N"), "the set-point comes from the controller spec");
    done(dir);
}

#[test]
fn missing_and_ragged_columns_draw_less_and_never_panic() {
    let spec = scenario("s11_agent_failure.toml").spec;
    let dir = out_dir("missing");
    // No time column: an error, not a panic.
    assert!(write_figures(&Record::default(), &spec, &dir).is_err());
    // Time only: nothing to draw.
    assert_eq!(write_figures(&record(10, vec![]), &spec, &dir).unwrap(), Vec::<PathBuf>::new());
    // Zero rows, and a single row.
    let empty = record(0, collective_columns(2, true));
    write_figures(&empty, &spec, &dir).unwrap();
    write_figures(&record(1, collective_columns(2, true)), &spec, &dir).unwrap();
    // Agents without references or payload; a ragged column; non-finite values.
    let mut partial = record(
        50,
        vec![
            col("agent0.theta1", |_| 0.0),
            col("agent0.ee.x", |t| t),
            col("agent0.ee.y", |_| f64::NAN),
            col("agent1.command[2]", |_| f64::INFINITY),
        ],
    );
    partial.names.push("internal.link0_1".into());
    partial.columns.push(vec![1.0; 7]);
    write_figures(&partial, &spec, &dir).unwrap();
    // Every column of every family dropped one at a time.
    let full = record(40, collective_columns(3, true));
    for k in 1..full.names.len() {
        let mut r = full.clone();
        r.names.remove(k);
        r.columns.remove(k);
        write_figures(&r, &spec, &dir).unwrap();
    }
    done(dir);
}

fn real_run(file: &str, seconds: Option<f64>, dir: &Path) -> Result<Vec<PathBuf>, String> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(file);
    let s = Scenario::load(&path).map_err(|e| e.to_string())?;
    let mut sim = ClosedLoop::new(&s).map_err(|e| e.to_string())?;
    let mut metrics = Metrics::new(&s);
    let mut rec = Recorder::new(&s, 10);
    let ticks = seconds.map_or(s.ticks(), |d| (d / s.spec.period).round() as u64);
    sim.run(ticks, &mut Both(&mut metrics, &mut rec)).map_err(|e| format!("plant fault {e}"))?;
    write_figures(rec.record(), &s.spec, dir)
}

#[test]
fn s5_figures_from_a_short_real_run() {
    let dir = out_dir("s5");
    let paths = real_run("s05_two_wmm_bar.toml", Some(0.5), &dir).unwrap();
    check(
        &paths,
        "S5",
        &[
            ("trajectories", "paths in the plane"),
            ("errors", "tracking errors"),
            ("internal-forces", "internal forces"),
            ("torques", "motor torques"),
        ],
    );
    done(dir);
}

//! Clearances (S2, S3, S7, S8): each robot's distance to each obstacle centre against the
//! avoidance radius, and each pair's distance against the robot–robot bound.

use super::plot::{self, Line, Panel};
use super::{bound, length_text, Data};

/// Where agent `i` is for distances (the metrics' robot point): a WMM's axle centre, a
/// unicycle's position.
fn robot_point(d: &Data, i: usize) -> Option<Vec<(f64, f64)>> {
    d.path(&format!("agent{i}.axle")).or_else(|| d.path(&format!("agent{i}")))
}

/// Clearances, when the scenario has obstacles or a robot–robot bound: each robot's distance
/// to each obstacle centre against the avoidance radius, and each pair's distance.
pub(super) fn distance_panels(d: &Data, n: usize) -> Vec<Panel> {
    let crit = &d.scenario.criteria;
    let points: Vec<Option<Vec<(f64, f64)>>> = (0..n).map(|i| robot_point(d, i)).collect();
    let Some(time) = d.col("time") else { return Vec::new() };
    let (t0, t1) = (d.t_start(), d.t_end());
    let over_time =
        |p: &[(f64, f64)], f: &dyn Fn((f64, f64)) -> f64| -> Vec<(f64, f64)> { time.iter().zip(p).map(|(&t, &q)| (t, f(q))).collect() };
    let mut panels = Vec::new();
    let obstacles = &d.scenario.obstacles;
    if !obstacles.is_empty() {
        let mut lines = Vec::new();
        for (i, p) in points.iter().enumerate() {
            let Some(p) = p else { continue };
            for (k, o) in obstacles.iter().enumerate() {
                let s = over_time(p, &|q| (q.0 - o.centre[0]).hypot(q.1 - o.centre[1]));
                let label = if obstacles.len() > 1 { format!("{} to obstacle {}", d.name(i), k + 1) } else { d.name(i) };
                lines.push(Line::new(label, s, plot::colour(i)));
            }
        }
        let radii: Vec<f64> = obstacles.iter().map(|o| o.avoidance).collect();
        for r in radii {
            lines.push(Line::new("avoidance radius", vec![(t0, r), (t1, r)], plot::RED_ZONE).dashed());
        }
        if let Some(m) = crit.obstacle_distance {
            lines.push(bound(format!("bound {}", length_text(m)), vec![(t0, m), (t1, m)]));
        }
        if lines.iter().any(|l| l.label.as_deref() != Some("avoidance radius") && l.colour != plot::GREY) {
            panels.push(Panel::new("from obstacle centre (m)", lines));
        }
    }
    if n >= 2 && (crit.robot_distance.is_some() || !obstacles.is_empty()) {
        let mut lines = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let (Some(p), Some(q)) = (&points[i], &points[j]) else { continue };
                let s: Vec<(f64, f64)> = time.iter().zip(p.iter().zip(q)).map(|(&t, (a, b))| (t, (a.0 - b.0).hypot(a.1 - b.1))).collect();
                lines.push(Line::new(format!("{}–{}", d.name(i), d.name(j)), s, plot::colour(lines.len())));
            }
        }
        if let (false, Some(m)) = (lines.is_empty(), crit.robot_distance) {
            lines.push(bound(format!("bound {}", length_text(m)), vec![(t0, m), (t1, m)]));
        }
        panels.push(Panel::new("robot–robot distance (m)", lines));
    }
    panels
}

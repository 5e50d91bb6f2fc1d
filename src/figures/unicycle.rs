//! Unicycles (thesis Figures 31–33, 35; S1–S4): paths with their references, obstacles,
//! position errors, clearances and the `v`, `ω` commands.

use super::plot::{self, colour, Line, Panel};
use super::{distance_panels, length_panel, push_time, with_keys, Data, Figures, Span};
use cohort_agents::controllers::ControllerSpec;

pub(super) fn figures(d: &Data) -> Result<Figures, String> {
    let mut out = Figures::new();
    let n = d.agents();
    if let Some(svg) = plot::plane_figure(&d.title("paths in the plane"), &with_keys(plane_lines(d, n)), &d.obstacle_zones())? {
        out.push(("trajectories".into(), svg));
    }
    let events = d.events();
    let crit = &d.scenario.criteria;
    let errors = |from: f64| -> Vec<Panel> {
        let mut lines = Vec::new();
        let mut bounds: Vec<Span> = [crit.tracking_error, crit.formation_error].into_iter().filter_map(|b| d.span(b)).collect();
        for i in 0..n {
            let error = match formation_slot(d, i) {
                Some(slot) => d.path(&format!("agent{i}")).map(|p| {
                    let e = p.iter().zip(&slot).map(|(p, s)| (p.0 - s.0).hypot(p.1 - s.1));
                    (format!("{} to its slot", d.name(i)), d.time.iter().copied().zip(e).collect())
                }),
                None => d.distance(&format!("agent{i}"), &format!("agent{i}.ref")).map(|e| (d.name(i), e)),
            };
            if let Some((label, e)) = error {
                lines.push(Line::new(label, d.until_lost(i, e), colour(i)));
            }
            bounds.extend(d.recovery_spans(&format!("agent{i}.ref")));
        }
        length_panel(d, "position error ‖e‖", lines, &bounds, from).into_iter().collect()
    };
    let recovery = (0..n).flat_map(|i| d.recovery_spans(&format!("agent{i}.ref"))).map(|s| s.from).reduce(f64::min);
    let zoom = d.zoom_from(&[crit.tracking_error, crit.formation_error]).or(recovery);
    push_time(&mut out, "errors", d.title("position errors"), &errors, &events, zoom)?;
    push_time(&mut out, "distances", d.title("clearances"), &|_| distance_panels(d, n), &events, None)?;
    let per_value = |k: usize| -> Vec<Line> {
        (0..n).filter_map(|i| d.series(&format!("agent{i}.command[{k}]")).map(|s| Line::new(d.name(i), s, colour(i)))).collect()
    };
    let commands = [Panel::new("linear speed v (m/s)", per_value(0)), Panel::new("turn rate ω (rad/s)", per_value(1))];
    push_time(&mut out, "commands", d.title("commands"), &|_| commands.to_vec(), &events, None)?;
    Ok(out)
}

/// A follower's slot over time, `p_leader + R(φ_leader) offset` (as the metrics measure it).
fn formation_slot(d: &Data, i: usize) -> Option<Vec<(f64, f64)>> {
    let (leader, offset) = d.scenario.agents.get(i).and_then(|a| match &a.controller {
        ControllerSpec::Formation(c) => c.leader.map(|l| (l, c.offset)),
        _ => None,
    })?;
    let (p, phi) = (d.path(&format!("agent{leader}"))?, d.col(&format!("agent{leader}.phi"))?);
    Some(
        p.iter()
            .zip(phi)
            .map(|(p, f)| (p.0 + f.cos() * offset[0] - f.sin() * offset[1], p.1 + f.sin() * offset[0] + f.cos() * offset[1]))
            .collect(),
    )
}

fn plane_lines(d: &Data, n: usize) -> Vec<Line> {
    let mut lines = Vec::new();
    for i in 0..n {
        if let Some(p) = d.path(&format!("agent{i}.ref")).or_else(|| formation_slot(d, i)) {
            lines.push(Line::new("", p, colour(i)).dashed().unlabelled());
        }
        if let Some(p) = d.path(&format!("agent{i}")) {
            lines.push(Line::new(d.name(i), p, colour(i)).with_start());
        }
    }
    lines
}

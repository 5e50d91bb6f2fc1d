//! Collectives of WMMs, free or carrying a payload (thesis Figures 39–44; S5–S8, S10, S11):
//! paths in the plane, tracking errors, internal forces and motor torques.

use super::plot::{self, colour, light, Line, Panel, INK};
use super::{bound, command_lines, distance_panels, length_panel, number, push_time, with_keys, Data, Figures, Span};
use cohort_scenario::Bound;

pub(super) fn figures(d: &Data) -> Result<Figures, String> {
    let mut out = Figures::new();
    let n = d.agents();
    if let Some(svg) = plot::plane_figure(&d.title("paths in the plane"), &with_keys(plane_lines(d, n)), &d.obstacle_zones())? {
        out.push(("trajectories".into(), svg));
    }
    let events = d.events();
    let c = &d.scenario.criteria;
    let recovery = (0..n).flat_map(|i| d.recovery_spans(&format!("agent{i}.{}_ref", base_point(d, i)))).map(|s| s.from).reduce(f64::min);
    let zoom = d.zoom_from(&[c.payload_error, c.base_error, c.ee_error, c.tracking_error]).or(recovery);
    push_time(&mut out, "errors", d.title("tracking errors"), &|from| error_panels(d, n, from), &events, zoom)?;
    push_time(&mut out, "distances", d.title("clearances"), &|_| distance_panels(d, n), &events, None)?;
    let zoom = d.zoom_from(&[c.internal_force]);
    push_time(&mut out, "internal-forces", d.title("internal forces of the virtual links"), &|_| vec![internal_panel(d)], &events, zoom)?;
    let torques: Vec<Panel> = (0..n)
        .map(|i| {
            Panel::new(
                format!("{} torque (N·m)", d.name(i)),
                command_lines(d, i, &["τ_R right wheel", "τ_L left wheel", "τ_1 joint 1", "τ_2 joint 2"]),
            )
        })
        .collect();
    push_time(&mut out, "torques", d.title("motor torques"), &|_| torques.clone(), &events, None)?;
    Ok(out)
}

/// Which base point agent `i` tracks (its reference's name), else the shoulder.
fn base_point(d: &Data, i: usize) -> &'static str {
    if d.has(&format!("agent{i}.axle_ref.x")) && !d.has(&format!("agent{i}.shoulder_ref.x")) {
        "axle"
    } else {
        "shoulder"
    }
}

fn plane_lines(d: &Data, n: usize) -> Vec<Line> {
    let mut lines = Vec::new();
    if let Some(p) = d.path("payload_ref") {
        lines.push(Line::new("payload", p, INK).dashed().unlabelled());
    }
    if let Some(p) = d.path("payload") {
        lines.push(Line::new("payload", p, INK).with_start());
    }
    lines.extend(grasp_snapshots(d, n));
    for i in 0..n {
        let c = colour(i);
        let name = d.name(i);
        let point = base_point(d, i);
        if let Some(p) = d.path(&format!("agent{i}.{point}_ref")) {
            lines.push(Line::new("", p, light(c)).dashed().unlabelled());
        }
        if let Some(p) = d.path(&format!("agent{i}.{point}")) {
            lines.push(Line::new(format!("{name} base ({point})"), p, light(c)).with_start());
        }
        if let Some(p) = d.path(&format!("agent{i}.ee_ref")) {
            lines.push(Line::new("", p, c).dashed().unlabelled());
        }
        if let Some(p) = d.path(&format!("agent{i}.ee")) {
            lines.push(Line::new(format!("{name} EE"), p, c).with_start());
        }
    }
    lines
}

/// The grasp points joined (the payload's outline as held) at a few instants.
fn grasp_snapshots(d: &Data, n: usize) -> Vec<Line> {
    let ees: Option<Vec<Vec<(f64, f64)>>> = (0..n).map(|i| d.path(&format!("agent{i}.ee"))).collect();
    let (Some(ees), Some(time)) = (ees, d.col("time")) else { return Vec::new() };
    if n < 2 || time.is_empty() || !d.has("payload.x") {
        return Vec::new();
    }
    let (t0, t1) = (time[0], d.t_end());
    let step = [1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0].into_iter().find(|s| (t1 - t0) / s <= 6.0).unwrap_or(200.0);
    let mut instants = Vec::new();
    let mut t = t0;
    while t <= t1 + 1e-9 {
        instants.push(time.partition_point(|&x| x < t - 1e-9).min(time.len() - 1));
        t += step;
    }
    let label = format!("grasp points every {step} s");
    instants
        .into_iter()
        .map(|k| {
            let mut ring: Vec<(f64, f64)> = ees.iter().map(|p| p[k]).collect();
            if n > 2 {
                ring.push(ring[0]);
            }
            Line::new(label.clone(), ring, plot::GREY).width(1)
        })
        .collect()
}

fn error_panels(d: &Data, n: usize, from: f64) -> Vec<Panel> {
    let crit = &d.scenario.criteria;
    let mut panels = Vec::new();
    let mut payload = Vec::new();
    if let Some(e) = d.difference("payload.x", "payload_ref.x") {
        payload.push(Line::new("x − x_d", e, colour(0)));
    }
    if let Some(e) = d.difference("payload.y", "payload_ref.y") {
        payload.push(Line::new("y − y_d", e, colour(1)));
    }
    if let Some(e) = d.distance("payload", "payload_ref") {
        payload.push(Line::new("‖p − p_d‖", e, INK));
    }
    let mut bounds: Vec<Span> = d.span(crit.payload_error).into_iter().collect();
    if let Some(f) = crit.fault {
        bounds.extend(d.span(Some(Bound { max: f.payload_error_throughout, after: d.t_start() })));
        bounds.extend(d.events().iter().filter_map(|e| d.span(Some(Bound { max: f.recovery.max, after: e.time + f.recovery.within }))));
    }
    panels.extend(length_panel(d, "payload error", payload, &bounds, from));
    if let Some(e) = d.difference("payload.psi", "payload_ref.psi") {
        let deg = e.into_iter().map(|(t, v)| (t, wrap(v).to_degrees())).collect();
        panels.push(Panel::new("payload ψ − ψ_d (°)", vec![Line::new("ψ − ψ_d", deg, INK)]));
    }
    let per_agent = |what: &str, reference: &dyn Fn(usize) -> (String, String)| -> Vec<Line> {
        (0..n)
            .filter_map(|i| {
                let (a, b) = reference(i);
                let label =
                    if d.lost_at(i).is_some() { format!("{} {what} (until lost)", d.name(i)) } else { format!("{} {what}", d.name(i)) };
                d.distance(&a, &b).map(|e| Line::new(label, d.until_lost(i, e), colour(i)))
            })
            .collect()
    };
    let base = per_agent("base", &|i| {
        let p = base_point(d, i);
        (format!("agent{i}.{p}"), format!("agent{i}.{p}_ref"))
    });
    // A free WMM's tracking error is its base point's (the axle); recovery after obstacles too.
    let mut bounds: Vec<Span> = [crit.base_error, crit.tracking_error].into_iter().filter_map(|b| d.span(b)).collect();
    for i in 0..n {
        bounds.extend(d.recovery_spans(&format!("agent{i}.{}_ref", base_point(d, i))));
    }
    panels.extend(length_panel(d, "base error ‖e‖", base, &bounds, from));
    let ee = per_agent("EE", &|i| (format!("agent{i}.ee"), format!("agent{i}.ee_ref")));
    panels.extend(length_panel(d, "EE error ‖e‖", ee, &d.span(crit.ee_error).into_iter().collect::<Vec<_>>(), from));
    panels
}

/// An angle difference wrapped to (−π, π].
fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

fn internal_panel(d: &Data) -> Panel {
    let mut lines: Vec<Line> = Vec::new();
    for (name, col) in d.link_columns() {
        if let Some(s) = d.series(&col) {
            lines.push(Line::new(name, s, colour(lines.len())));
        }
    }
    if let (false, Some(f)) = (lines.is_empty(), d.internal_setpoint()) {
        let (t0, t1) = (d.t_start(), d.t_end());
        lines.push(Line::new(format!("set-point {f} N (tension > 0)"), vec![(t0, f), (t1, f)], INK).dashed());
        if let Some(b) = d.scenario.criteria.internal_force {
            let from = b.after.max(t0);
            for s in [1.0, -1.0] {
                let v = f + s * b.max;
                lines.push(bound(format!("bound set-point ± {} N", number(b.max)), vec![(from, v), (t1, v)]));
            }
        }
    }
    Panel::new("internal force (N)", lines)
}

impl Data<'_> {
    /// `(legend name, column)` of every virtual link `internal.linkJ_K` in the record.
    fn link_columns(&self) -> Vec<(String, String)> {
        let mut links = Vec::new();
        for name in self.column_names() {
            let Some(pair) = name.strip_prefix("internal.link") else { continue };
            let Some((j, k)) = pair.split_once('_') else { continue };
            let (Ok(j), Ok(k)) = (j.parse::<usize>(), k.parse::<usize>()) else { continue };
            links.push((format!("{}–{}", self.name(j), self.name(k)), name.clone()));
        }
        links
    }
}

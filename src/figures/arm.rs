//! The fixed-base 2R arm against a wall (thesis Figures 55–57; S9, S12): contact force against
//! its set-point, the EE relative to the wall, joint angles and rates, EE path, torques.

use super::plot::{self, colour, Line, Panel, INK};
use super::{bound, command_lines, number, push_time, with_keys, Data, Figures};

pub(super) fn figures(d: &Data) -> Result<Figures, String> {
    let mut out = Figures::new();
    let wall = d.scenario.plant.wall.as_ref().map(|w| w.x_w);
    if let Some(svg) = plot::plane_figure(&d.title("arm and EE path in the plane"), &with_keys(plane_lines(d, wall)), &d.obstacle_zones())?
    {
        out.push(("trajectories".into(), svg));
    }
    let events = d.events();
    let (t0, t1) = (d.t_start(), d.t_end());
    let mut force = Vec::new();
    if let (Some(fx), Some(fy)) = (d.col("agent0.contact.x"), d.col("agent0.contact.y")) {
        let time = d.col("time").unwrap_or_default();
        let f = time.iter().zip(fx.iter().zip(fy)).map(|(&t, (x, y))| (t, x.hypot(*y))).collect();
        force.push(Line::new("‖F‖ measured", f, colour(0)));
    } else if let Some(f) = d.series_map("agent0.contact.x", f64::abs) {
        force.push(Line::new("|F_x| measured", f, colour(0)));
    }
    if let (false, Some(fd)) = (force.is_empty(), d.contact_setpoint()) {
        force.push(Line::new(format!("set-point F_d = {fd} N"), vec![(t0, fd), (t1, fd)], INK).dashed());
        if let Some(c) = d.scenario.criteria.contact {
            let from = (t1 - c.window).max(t0);
            for s in [1.0, -1.0] {
                let f = fd * (1.0 + s * c.force_error);
                force.push(bound(
                    format!("bound F_d ± {} % (last {} s)", number(c.force_error * 100.0), number(c.window)),
                    vec![(from, f), (t1, f)],
                ));
            }
        }
    }
    let mut panels = vec![Panel::new("contact force (N)", force)];
    if let (Some(x), Some(xw)) = (d.series("agent0.ee.x"), wall) {
        let pen = x.into_iter().map(|(t, x)| (t, (x - xw) * 1e3)).collect();
        panels.push(Panel::new(
            "EE x − x_w (mm)",
            vec![Line::new("EE x − x_w (inside > 0)", pen, colour(0)), Line::new("wall", vec![(t0, 0.0), (t1, 0.0)], plot::GREY).dashed()],
        ));
    }
    let mut along = Vec::new();
    if let Some(r) = d.series("agent0.ee_ref.y") {
        along.push(Line::new("y desired", r, INK).dashed());
    }
    if let Some(y) = d.series("agent0.ee.y") {
        along.push(Line::new("y actual", y, colour(1)));
    }
    panels.push(Panel::new("EE y along the wall (m)", along));
    let zoom = d.scenario.criteria.contact.map(|c| t1 - c.window).filter(|&t| t > t0);
    push_time(&mut out, "contact-force", d.title("contact force and EE"), &|_| panels.clone(), &events, zoom)?;
    let pair = |a: &str, b: &str, la: &str, lb: &str| -> Vec<Line> {
        [(a, la, 0), (b, lb, 1)].into_iter().filter_map(|(c, l, k)| d.series(c).map(|s| Line::new(l, s, colour(k)))).collect()
    };
    let joints = [
        Panel::new("joint angle (rad)", pair("agent0.q1", "agent0.q2", "q_1", "q_2")),
        Panel::new("joint rate (rad/s)", pair("agent0.qd1", "agent0.qd2", "q̇_1", "q̇_2")),
    ];
    push_time(&mut out, "joints", d.title("joint angles and rates"), &|_| joints.to_vec(), &events, None)?;
    let torques = [Panel::new("joint torque (N·m)", command_lines(d, 0, &["τ_1", "τ_2"]))];
    push_time(&mut out, "torques", d.title("joint torques"), &|_| torques.to_vec(), &events, None)?;
    Ok(out)
}

fn plane_lines(d: &Data, wall: Option<f64>) -> Vec<Line> {
    let mut lines = Vec::new();
    if let Some(p) = d.path("agent0.ee_ref") {
        lines.push(Line::new("", p, colour(0)).dashed().unlabelled());
    }
    let Some(ee) = d.path("agent0.ee") else { return lines };
    let arm = arm_poses(d);
    if let Some(xw) = wall {
        let ys = ee.iter().chain(arm.iter().flat_map(|l| l.points.iter())).map(|p| p.1);
        let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| (lo.min(y), hi.max(y)));
        if lo.is_finite() {
            let pad = ((hi - lo) * 0.1).max(0.05);
            lines.push(Line::new(format!("wall x = {xw} m"), vec![(xw, lo - pad), (xw, hi + pad)], INK).width(4));
        }
    }
    lines.extend(arm);
    lines.push(Line::new("EE", ee, colour(0)).with_start());
    lines
}

/// The arm drawn (shoulder, elbow, EE) at the first and last row. The link lengths are solved
/// from the first row (`EE − shoulder = l_1 u(q_1) + l_2 u(q_1 + q_2)`) and must reproduce the
/// last row's EE within 1 mm, else the angle convention is not the one assumed: nothing drawn.
fn arm_poses(d: &Data) -> Vec<Line> {
    let s = d.scenario.agents.first().and_then(|a| a.robot.shoulder).unwrap_or([0.0, 0.0]);
    let cols = ["agent0.q1", "agent0.q2", "agent0.ee.x", "agent0.ee.y"].map(|c| d.col(c));
    let [Some(q1), Some(q2), Some(ex), Some(ey)] = cols else { return Vec::new() };
    let u = |a: f64| (a.cos(), a.sin());
    let Some(last) = q1.len().checked_sub(1) else { return Vec::new() };
    let (a, b) = (q1[0], q1[0] + q2[0]);
    let det = q2[0].sin();
    if det.abs() < 1e-3 {
        return Vec::new();
    }
    let (dx, dy) = (ex[0] - s[0], ey[0] - s[1]);
    let (l1, l2) = ((dx * b.sin() - dy * b.cos()) / det, (a.cos() * dy - a.sin() * dx) / det);
    let pose = |k: usize| {
        let (e, f) = (u(q1[k]), u(q1[k] + q2[k]));
        let elbow = (s[0] + l1 * e.0, s[1] + l1 * e.1);
        (elbow, (elbow.0 + l2 * f.0, elbow.1 + l2 * f.1))
    };
    let (_, end) = pose(last);
    if !(l1 > 0.0 && l2 > 0.0) || (end.0 - ex[last]).hypot(end.1 - ey[last]) > 1e-3 {
        return Vec::new();
    }
    let time = d.col("time").unwrap_or_default();
    [(0, plot::light(plot::GREY)), (last, plot::GREY)]
        .into_iter()
        .map(|(k, c)| {
            let (elbow, _) = pose(k);
            Line::new(format!("arm at t = {} s", number(time[k])), vec![(s[0], s[1]), elbow, (ex[k], ey[k])], c).width(4)
        })
        .collect()
}

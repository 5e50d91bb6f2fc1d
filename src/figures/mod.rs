//! The figures a person looks at after a run (docs/scenarios.md, The shipped cases; thesis Figures
//! 31–33, 35, 39–44, 57), drawn from a run's [`Record`] as SVG files `<id>-<what>.svg`.
//!
//! Which figures appear depends on the columns the record holds:
//! - collectives of WMMs ([`collective`]): paths in the plane (payload, end effectors, base
//!   points, desired dashed vs actual solid), tracking errors, internal forces, torques;
//! - unicycles ([`unicycle`]): paths with their references, position errors, `v` and `ω`;
//! - the fixed-base arm ([`arm`]): contact force against its set-point, joint angles and
//!   rates, EE path, torques.
//!
//! With obstacles or a robot–robot bound, a `clearances` figure ([`clearances`]) too. Obstacles
//! appear as circles (detection and avoidance radius); agents lost during the run as dotted
//! vertical lines in every time plot; criteria bounds as thin grey dashed lines. Where a
//! criterion applies only after a transient, a `<what>-zoom` figure repeats the plot from then
//! on. Missing columns leave out what they would have drawn; nothing here panics on an odd
//! record.

mod arm;
mod clearances;
mod collective;
mod draw;
mod plot;
mod unicycle;

#[cfg(test)]
mod tests;

use clearances::distance_panels;
use cohort_agents::controllers::ControllerSpec;
use cohort_plant::hosted::PlantKind;
use cohort_scenario::recorder::Record;
use cohort_scenario::{Bound, FaultKind, ScenarioSpec};
use plot::{Dash, Event, Line, Panel, Zone};
use std::path::{Path, PathBuf};

/// Writes every figure that `record` has the columns for into `dir` (created if missing) and
/// returns their paths, in drawing order. Set-points (internal force, contact force) and
/// criteria bounds are read from `scenario`.
pub fn write_figures(record: &Record, scenario: &ScenarioSpec, dir: &Path) -> Result<Vec<PathBuf>, String> {
    let data = Data::new(record, scenario)?;
    // The scenario's plant kind says which figures apply; the record's columns only which of them.
    let figures = match scenario.plant.kind {
        PlantKind::Arm => arm::figures(&data)?,
        PlantKind::Collective => collective::figures(&data)?,
        PlantKind::Unicycles => unicycle::figures(&data)?,
    };
    if figures.is_empty() {
        return Ok(Vec::new());
    }
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut written = Vec::with_capacity(figures.len());
    for (what, svg) in figures {
        let path = dir.join(format!("{}-{what}.svg", file_stem(&scenario.id)));
        std::fs::write(&path, svg).map_err(|e| format!("{}: {e}", path.display()))?;
        written.push(path);
    }
    Ok(written)
}

/// `(what, svg)` pairs: the part of the file name after the id, and the SVG text.
type Figures = Vec<(String, String)>;

/// The scenario id as a file-name stem: letters, digits, `-` and `_` kept, the rest `_`.
fn file_stem(id: &str) -> String {
    let s: String = id.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect();
    if s.is_empty() {
        "run".into()
    } else {
        s
    }
}

/// A record read by column name, with the scenario for names, set-points and bounds.
pub(crate) struct Data<'a> {
    record: &'a Record,
    pub scenario: &'a ScenarioSpec,
    pub time: &'a [f64],
}

impl<'a> Data<'a> {
    fn new(record: &'a Record, scenario: &'a ScenarioSpec) -> Result<Self, String> {
        let time = record.column("time").ok_or_else(|| "the record has no `time` column".to_string())?;
        Ok(Data { record, scenario, time })
    }

    /// A column, only if as long as `time` (a ragged record draws nothing from it).
    pub fn col(&self, name: &str) -> Option<&'a [f64]> {
        self.record.column(name).filter(|c| c.len() == self.time.len())
    }

    pub fn column_names(&self) -> &'a [String] {
        &self.record.names
    }

    pub fn has(&self, name: &str) -> bool {
        self.col(name).is_some()
    }

    /// `(t, value)` of a column.
    pub fn series(&self, name: &str) -> Option<Vec<(f64, f64)>> {
        self.col(name).map(|c| self.time.iter().copied().zip(c.iter().copied()).collect())
    }

    /// `(t, f(value))` of a column.
    pub fn series_map(&self, name: &str, f: impl Fn(f64) -> f64) -> Option<Vec<(f64, f64)>> {
        self.col(name).map(|c| self.time.iter().zip(c).map(|(&t, &v)| (t, f(v))).collect())
    }

    /// The point `<prefix>.x`, `<prefix>.y` over time.
    pub fn path(&self, prefix: &str) -> Option<Vec<(f64, f64)>> {
        let (x, y) = (self.col(&format!("{prefix}.x"))?, self.col(&format!("{prefix}.y"))?);
        Some(x.iter().copied().zip(y.iter().copied()).collect())
    }

    /// `(t, a − b)` of two columns.
    pub fn difference(&self, a: &str, b: &str) -> Option<Vec<(f64, f64)>> {
        let (a, b) = (self.col(a)?, self.col(b)?);
        Some(self.time.iter().zip(a.iter().zip(b)).map(|(&t, (a, b))| (t, a - b)).collect())
    }

    /// `(t, ‖a − b‖)` of two points given by their column prefixes.
    pub fn distance(&self, a: &str, b: &str) -> Option<Vec<(f64, f64)>> {
        let (pa, pb) = (self.path(a)?, self.path(b)?);
        Some(self.time.iter().zip(pa.iter().zip(&pb)).map(|(&t, (p, q))| (t, (p.0 - q.0).hypot(p.1 - q.1))).collect())
    }

    /// How many agents the record has columns for (`agent<i>.…`).
    pub fn agents(&self) -> usize {
        let index = |n: &String| n.strip_prefix("agent")?.split('.').next()?.parse::<usize>().ok();
        self.record.names.iter().filter_map(index).max().map_or(0, |i| i + 1)
    }

    /// Agent `i` as the scenario names it, else `agent i`.
    pub fn name(&self, i: usize) -> String {
        self.scenario.agents.get(i).and_then(|a| a.name.clone()).unwrap_or_else(|| format!("agent {i}"))
    }

    pub fn title(&self, what: &str) -> String {
        format!("{} — {what}", self.scenario.id)
    }

    /// Agents lost during the run: where `safe` (actuators held safe) first rises, else the
    /// scenario's kills.
    pub fn events(&self) -> Vec<Event> {
        let mut events = Vec::new();
        for i in 0..self.agents() {
            if let Some(t) = self.lost_at(i) {
                events.push(Event { time: t, label: format!("{} lost ({t:.2} s)", self.name(i)) });
            }
        }
        events
    }

    /// The internal-force set-point of the cooperative controllers, N.
    pub fn internal_setpoint(&self) -> Option<f64> {
        self.scenario.agents.iter().find_map(|a| match &a.controller {
            ControllerSpec::Cooperative(s) => Some(s.internal_force),
            _ => None,
        })
    }

    /// The contact-force set-point `F_d` of the force controller, N.
    pub fn contact_setpoint(&self) -> Option<f64> {
        self.scenario.agents.iter().find_map(|a| match &a.controller {
            ControllerSpec::HybridImpedance(c) => Some(c.f_d),
            _ => None,
        })
    }

    pub fn t_start(&self) -> f64 {
        self.time.first().copied().unwrap_or(0.0)
    }

    /// The end of the run: the scenario's duration when the last recorded row is within one
    /// recording interval of it (a record keeps one tick in a few), else the last row's time.
    pub fn t_end(&self) -> f64 {
        let last = self.time.last().copied().unwrap_or(0.0);
        let step = match self.time {
            [.., a, b] => b - a,
            _ => 0.0,
        };
        let d = self.scenario.duration;
        if d >= last && d - last <= 1.5 * step {
            d
        } else {
            last
        }
    }

    /// The scenario's obstacles as zones: detection radius dashed, avoidance radius shaded.
    pub fn obstacle_zones(&self) -> Vec<Zone> {
        let mut zones = Vec::new();
        for o in &self.scenario.obstacles {
            let centre = (o.centre[0], o.centre[1]);
            zones.push(Zone {
                label: "obstacle: detection radius".into(),
                centre,
                radius: o.detection,
                colour: plot::GREY,
                dash: Dash::Dashed,
                fill: false,
            });
            zones.push(Zone {
                label: "obstacle: avoidance radius".into(),
                centre,
                radius: o.avoidance,
                colour: plot::RED_ZONE,
                dash: Dash::Solid,
                fill: true,
            });
        }
        zones
    }

    /// A criterion's bound over the rest of the run, from its `after`.
    pub fn span(&self, b: Option<Bound>) -> Option<Span> {
        b.map(|b| Span { from: b.after.max(self.t_start()), to: self.t_end(), max: b.max })
    }

    /// The recovery bound of agent `i` (`criteria.recovery`): from `within` s after its
    /// reference `<reference>.x/.y` leaves every obstacle's detection region until it enters
    /// one again.
    pub fn recovery_spans(&self, reference: &str) -> Vec<Span> {
        let (Some(r), Some(path)) = (self.scenario.criteria.recovery, self.path(reference)) else { return Vec::new() };
        let obstacles = &self.scenario.obstacles;
        let inside: Vec<bool> =
            path.iter().map(|p| obstacles.iter().any(|o| (p.0 - o.centre[0]).hypot(p.1 - o.centre[1]) < o.detection)).collect();
        let mut spans = Vec::new();
        for k in 1..inside.len() {
            if inside[k - 1] && !inside[k] {
                let to = inside[k..].iter().position(|&i| i).map_or(self.t_end(), |j| self.time[k + j]);
                let from = self.time[k] + r.within;
                if from < to {
                    spans.push(Span { from, to, max: r.max });
                }
            }
        }
        spans
    }

    /// A length bound as a line in plot units (`scale` per m); `None` when it spans no time.
    pub fn bound_line(&self, s: Span, scale: f64) -> Option<Line> {
        let v = s.max * scale;
        (s.from < s.to).then(|| bound(format!("bound {}", length_text(s.max)), vec![(s.from, v), (s.to, v)]))
    }

    /// When agent `i` was lost, if it was.
    pub fn lost_at(&self, i: usize) -> Option<f64> {
        match self.col(&format!("agent{i}.safe")) {
            Some(safe) => safe.windows(2).position(|w| w[0] < 0.5 && w[1] >= 0.5).map(|k| self.time[k + 1]),
            None => self.scenario.faults.iter().find(|f| f.agent == i && f.kind == FaultKind::Kill).map(|f| f.at),
        }
    }

    /// Agent `i`'s tracking error ends where it was lost: a dead agent tracks nothing.
    pub fn until_lost(&self, i: usize, mut series: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
        if let Some(t) = self.lost_at(i) {
            series.retain(|p| p.0 <= t);
        }
        series
    }

    /// The latest `after` of the given criteria bounds: from then on all of them apply.
    pub fn zoom_from(&self, bounds: &[Option<Bound>]) -> Option<f64> {
        let t = bounds.iter().flatten().map(|b| b.after).fold(f64::NEG_INFINITY, f64::max);
        (t > self.t_start() && t < self.t_end()).then_some(t)
    }
}

/// A length bound `max` (m) over `[from, to]` (s).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Span {
    pub from: f64,
    pub to: f64,
    pub max: f64,
}

/// A criterion's bound, drawn thin grey dashed, not stretching the axis to reach it.
pub(crate) fn bound(label: String, points: Vec<(f64, f64)>) -> Line {
    Line::new(label, points, plot::GREY).dashed().width(1).soft()
}

/// A length in m for a label, in the unit that reads best (`5 mm`, `0.05 m` → `50 mm`).
pub(crate) fn length_text(m: f64) -> String {
    if m.abs() >= 1.0 {
        format!("{} m", number(m))
    } else if m.abs() >= 1e-3 {
        format!("{} mm", number(m * 1e3))
    } else {
        format!("{} µm", number(m * 1e6))
    }
}

/// A value for a label: at most 4 significant digits, no trailing zeros.
pub(crate) fn number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let magnitude = v.abs().log10().floor().clamp(-12.0, 3.0) as i32;
    let s = format!("{:.*}", (3 - magnitude).max(0) as usize, v);
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Metres, millimetres or micrometres, whichever reads best for the largest |y| of `lines`
/// (in m): `(factor, unit)`.
pub(crate) fn length_unit(lines: &[Line]) -> (f64, &'static str) {
    let max = lines.iter().flat_map(|l| l.points.iter().map(|p| p.1.abs())).fold(0.0, f64::max);
    if max < 2e-4 {
        (1e6, "µm")
    } else if max < 0.2 {
        (1e3, "mm")
    } else {
        (1.0, "m")
    }
}

/// Multiplies every y of `lines` by `k`.
pub(crate) fn scaled(mut lines: Vec<Line>, k: f64) -> Vec<Line> {
    for l in &mut lines {
        for p in &mut l.points {
            p.1 *= k;
        }
    }
    lines
}

/// Commands of agent `i` over time, one line per value, labelled.
pub(crate) fn command_lines(d: &Data, i: usize, labels: &[&str]) -> Vec<Line> {
    labels
        .iter()
        .enumerate()
        .filter_map(|(k, label)| d.series(&format!("agent{i}.command[{k}]")).map(|s| Line::new(*label, s, plot::colour(k))))
        .collect()
}

/// One time figure, kept if it had anything to draw; with `zoom` from `t`, also `<what>-zoom`,
/// the same panels for `t ≥ t` only (past the transient, where the criteria apply). `panels`
/// builds the panels shown from a time on (`-∞`: all), so that units suit what is shown.
pub(crate) fn push_time(
    out: &mut Figures,
    what: &str,
    title: String,
    panels: &dyn Fn(f64) -> Vec<Panel>,
    events: &[Event],
    zoom: Option<f64>,
) -> Result<(), String> {
    if let Some(svg) = plot::time_figure(&title, &panels(f64::NEG_INFINITY), events)? {
        out.push((what.to_string(), svg));
    }
    if let Some(t0) = zoom {
        let later: Vec<Panel> = panels(t0)
            .into_iter()
            .map(|p| {
                let lines = p.lines.into_iter().map(|l| Line { points: from_time(&l.points, t0), ..l }).collect();
                Panel::new(p.y_label, lines)
            })
            .collect();
        if let Some(svg) = plot::time_figure(&format!("{title}, t ≥ {} s", number(t0)), &later, events)? {
            out.push((format!("{what}-zoom"), svg));
        }
    }
    Ok(())
}

/// A panel of lengths `lines` (m) from `from` on, in the unit that suits them, with the given
/// criteria bounds; `None` when nothing is left to show.
pub(crate) fn length_panel(d: &Data, name: &str, lines: Vec<Line>, bounds: &[Span], from: f64) -> Option<Panel> {
    let lines: Vec<Line> = lines.into_iter().map(|l| Line { points: from_time(&l.points, from), ..l }).collect();
    if lines.iter().all(|l| l.points.is_empty()) {
        return None;
    }
    let (k, unit) = length_unit(&lines);
    let mut lines = scaled(lines, k);
    lines.extend(bounds.iter().filter_map(|b| d.bound_line(*b, k)));
    Some(Panel::new(format!("{name} ({unit})"), lines))
}

/// The part of a time series from `t0` on, starting exactly at `t0` (interpolated) when it
/// spans `t0`.
fn from_time(points: &[(f64, f64)], t0: f64) -> Vec<(f64, f64)> {
    let k = points.partition_point(|p| p.0 < t0);
    let mut out = Vec::with_capacity(points.len() - k + 1);
    if k > 0 && k < points.len() && points[k].0 > t0 {
        let (a, b) = (points[k - 1], points[k]);
        out.push((t0, a.1 + (b.1 - a.1) * (t0 - a.0) / (b.0 - a.0)));
    }
    out.extend_from_slice(&points[k..]);
    out
}

/// `lines` after the legend keys `actual` (solid) and `desired` (dashed), when some line is
/// dashed (a reference) to tell apart.
pub(crate) fn with_keys(lines: Vec<Line>) -> Vec<Line> {
    if !lines.iter().any(|l| l.dash == Dash::Dashed && !l.points.is_empty()) {
        return lines;
    }
    let mut out = vec![Line::key("actual", plot::INK, Dash::Solid), Line::key("desired", plot::INK, Dash::Dashed)];
    out.extend(lines);
    out
}

//! The drawing beneath [`super::plot`]: legends, titles, axes with their tick labels, thinning
//! of long series, and the choice of ranges.

use super::plot::{Colour, Dash, Line, FONT, INK, MAX_POINTS, TITLE_H, Y_LABELS};
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

pub(super) enum Sample {
    Line(Dash, u32),
    Patch,
    Dot,
}

pub(super) struct Entry {
    pub label: String,
    pub colour: Colour,
    pub sample: Sample,
}

pub(super) type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
pub(super) type Area<'b> = DrawingArea<SVGBackend<'b>, plotters::coord::Shift>;

pub(super) fn err<E: std::fmt::Display>(e: E) -> String {
    format!("drawing a figure: {e}")
}

/// Keeps at most [`MAX_POINTS`] of a time series: the minimum and maximum of each bucket, in
/// time order, so that spikes and oscillations survive.
fn thin_series(p: &[(f64, f64)]) -> Vec<(f64, f64)> {
    if p.len() <= MAX_POINTS {
        return p.to_vec();
    }
    let bucket = p.len().div_ceil(MAX_POINTS / 2);
    let mut out = Vec::with_capacity(MAX_POINTS + 2);
    for c in p.chunks(bucket) {
        let (mut lo, mut hi) = (0, 0);
        for (k, q) in c.iter().enumerate() {
            if q.1 < c[lo].1 {
                lo = k;
            }
            if q.1 > c[hi].1 {
                hi = k;
            }
        }
        out.push(c[lo.min(hi)]);
        if lo != hi {
            out.push(c[lo.max(hi)]);
        }
    }
    out
}

/// Keeps at most [`MAX_POINTS`] of a path in the plane (a stride, the last point kept).
fn thin_path(p: &[(f64, f64)]) -> Vec<(f64, f64)> {
    if p.len() <= MAX_POINTS {
        return p.to_vec();
    }
    let stride = p.len().div_ceil(MAX_POINTS);
    let mut out: Vec<_> = p.iter().step_by(stride).copied().collect();
    out.push(p[p.len() - 1]);
    out
}

pub(super) fn style(c: Colour, width: u32) -> ShapeStyle {
    ShapeStyle { color: c, filled: false, stroke_width: width }
}

pub(super) fn draw_polyline(chart: &mut Chart, pts: Vec<(f64, f64)>, c: Colour, dash: Dash, width: u32) -> Result<(), String> {
    let s = style(c, width);
    match dash {
        Dash::Solid => chart.draw_series(std::iter::once(PathElement::new(pts, s))).map(|_| ()),
        Dash::Dashed => chart.draw_series(std::iter::once(DashedPathElement::new(pts, 9, 6, s))).map(|_| ()),
        Dash::Dotted => chart.draw_series(std::iter::once(DashedPathElement::new(pts, 2, 4, s))).map(|_| ()),
    }
    .map_err(err)
}

pub(super) fn draw_line(chart: &mut Chart, l: &Line, path: bool) -> Result<(), String> {
    if l.points.is_empty() {
        return Ok(());
    }
    let pts = if path { thin_path(&l.points) } else { thin_series(&l.points) };
    draw_polyline(chart, pts, l.colour, l.dash, l.width)?;
    if l.start {
        let p = l.points[0];
        chart.draw_series(std::iter::once(Circle::new(p, 4, l.colour.filled()))).map_err(err)?;
    }
    Ok(())
}

/// Legend entries of `lines`, one per distinct label, in order.
pub(super) fn entries(lines: &[Line], out: &mut Vec<Entry>) {
    for l in lines.iter().filter(|l| l.key || !l.points.is_empty()) {
        if let Some(label) = &l.label {
            push_entry(out, Entry { label: label.clone(), colour: l.colour, sample: Sample::Line(l.dash, l.width) });
        }
    }
    if lines.iter().any(|l| l.start && !l.points.is_empty()) {
        push_entry(out, Entry { label: "start".into(), colour: INK, sample: Sample::Dot });
    }
}

pub(super) fn push_entry(out: &mut Vec<Entry>, e: Entry) {
    if !out.iter().any(|o| o.label == e.label) {
        out.push(e);
    }
}

pub(super) fn legend_width(entries: &[Entry]) -> u32 {
    let chars = entries.iter().map(|e| e.label.chars().count()).max().unwrap_or(0) as u32;
    (chars * 8 + 60).clamp(150, 330)
}

pub(super) fn draw_legend(area: &Area, entries: &[Entry]) -> Result<(), String> {
    let (_, h) = area.dim_in_pixel();
    let step = if entries.is_empty() { 20 } else { ((h as i32 - 16) / entries.len() as i32).clamp(10, 21) };
    let size = if step < 17 { 14 } else { 17 };
    for (k, e) in entries.iter().enumerate() {
        let y = 16 + k as i32 * step;
        match e.sample {
            Sample::Line(dash, width) => {
                let s = style(e.colour, width.max(2));
                let pts = vec![(6, y), (38, y)];
                match dash {
                    Dash::Solid => area.draw(&PathElement::new(pts, s)),
                    Dash::Dashed => area.draw(&DashedPathElement::new(pts, 9, 6, s)),
                    Dash::Dotted => area.draw(&DashedPathElement::new(pts, 2, 4, s)),
                }
                .map_err(err)?
            }
            Sample::Patch => area.draw(&Rectangle::new([(10, y - 6), (34, y + 6)], e.colour.mix(0.25).filled())).map_err(err)?,
            Sample::Dot => area.draw(&Circle::new((22, y), 4, e.colour.filled())).map_err(err)?,
        }
        let text = TextStyle::from((FONT, size).into_font()).color(&BLACK).pos(Pos::new(HPos::Left, VPos::Center));
        area.draw(&Text::new(e.label.clone(), (46, y), text)).map_err(err)?;
    }
    Ok(())
}

pub(super) fn draw_title(root: &Area, title: &str) -> Result<(), String> {
    let (w, _) = root.dim_in_pixel();
    let text = TextStyle::from((FONT, 25).into_font()).color(&BLACK).pos(Pos::new(HPos::Center, VPos::Center));
    root.draw(&Text::new(title.to_string(), (w as i32 / 2, TITLE_H as i32 / 2 + 2), text)).map_err(err)
}

/// `[lo, hi]` of `values`, padded; a flat or empty set gets a unit-sized window.
pub(super) fn padded(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !lo.is_finite() || !hi.is_finite() {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    // Flat, or differences at rounding level (1e-13 m is zero): a small window about it.
    if span <= 1e-9 + 1e-9 * lo.abs().max(hi.abs()) {
        let d = (lo.abs() * 0.1).max(1e-3);
        return (lo - d, hi + d);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// Decimals for the tick labels of an axis spanning `span` with at most `labels` ticks: those of
/// the finest 1–2–5 step plotters could pick, so no label is rounded to a wrong value.
fn decimals(span: f64, labels: usize) -> usize {
    let min_step = span / labels as f64;
    if !(min_step.is_finite() && min_step > 0.0) {
        return 1;
    }
    let k = min_step.log10().floor();
    let nice =
        [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * 10f64.powf(k)).find(|s| *s >= min_step * (1.0 - 1e-9)).unwrap_or(10f64.powf(k + 1.0));
    (-nice.log10().floor()).clamp(0.0, 8.0) as usize
}

/// A tick label with `d` decimals, never `-0`.
fn tick(v: f64, d: usize) -> String {
    let s = format!("{v:.d$}");
    if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        format!("{:.d$}", 0.0)
    } else {
        s
    }
}

/// Width of the y label area for the tick labels of `range` and the axis description beside
/// them, px.
pub(super) fn label_area((lo, hi): (f64, f64)) -> u32 {
    let d = decimals(hi - lo, Y_LABELS);
    let chars = tick(lo, d).chars().count().max(tick(hi, d).chars().count()) as u32;
    (chars * 9 + 44).clamp(84, 180)
}

pub(super) fn mesh(chart: &mut Chart, x_desc: &str, y_desc: &str) -> Result<(), String> {
    const XL: usize = 10;
    const YL: usize = Y_LABELS;
    let (xr, yr) = (chart.x_range(), chart.y_range());
    let (dx, dy) = (decimals(xr.end - xr.start, XL), decimals(yr.end - yr.start, YL));
    let fx = move |v: &f64| tick(*v, dx);
    let fy = move |v: &f64| tick(*v, dy);
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .bold_line_style(BLACK.mix(0.12))
        .light_line_style(BLACK.mix(0.04))
        .x_labels(XL)
        .y_labels(YL)
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .draw()
        .map_err(err)
}

/// `lines` with every soft line far outside the others' range (beyond twice their span, or
/// their magnitude when nearly flat) turned into a legend key `… (off scale)`.
pub(super) fn on_scale(lines: &[Line]) -> Vec<Line> {
    let hard = lines.iter().filter(|l| !l.soft).flat_map(|l| l.points.iter().map(|p| p.1));
    let (lo, hi) = hard.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let span = (hi - lo).max(0.5 * lo.abs().max(hi.abs())).max(1e-9);
    let near = |v: f64| !lo.is_finite() || (v >= lo - 2.0 * span && v <= hi + 2.0 * span);
    lines
        .iter()
        .map(|l| {
            if !l.soft || l.points.iter().all(|p| near(p.1)) {
                l.clone()
            } else {
                let label = l.label.as_ref().map(|s| format!("{s} (off scale)"));
                Line { label, points: Vec::new(), key: true, ..l.clone() }
            }
        })
        .collect()
}

//! Drawing shared by every figure: time-series panels stacked over one time axis, and a plane
//! view with equal axis scales. Each plot has its legend in a column beside it, so a legend
//! never hides data. Everything renders to an SVG string.

use super::draw::{
    draw_legend, draw_line, draw_polyline, draw_title, entries, err, label_area, legend_width, mesh, on_scale, padded, push_entry, style,
    Entry, Sample,
};
use plotters::prelude::*;

pub type Colour = RGBAColor;

pub(super) const FONT: &str = "sans-serif";
const WIDTH: u32 = 1100;
pub(super) const TITLE_H: u32 = 44;
const PANEL_H: u32 = 250;
const SINGLE_PANEL_H: u32 = 400;
/// At most this many tick labels on a y axis.
pub(super) const Y_LABELS: usize = 7;
/// Points kept per line (min–max per bucket for time series, a stride for paths).
pub(super) const MAX_POINTS: usize = 1600;

pub const INK: Colour = RGBAColor(0, 0, 0, 1.0);
pub const GREY: Colour = RGBAColor(110, 110, 110, 1.0);
pub const RED_ZONE: Colour = RGBAColor(200, 40, 40, 1.0);

/// Colour of agent `i` (matplotlib's tab10 less its grey, cycled).
pub fn colour(i: usize) -> Colour {
    const P: [(u8, u8, u8); 9] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (188, 189, 34),
        (23, 190, 207),
    ];
    let (r, g, b) = P[i % P.len()];
    // The second round darker, the third lighter, so that up to 27 lines stay apart.
    let k = match (i / P.len()) % 3 {
        0 => 1.0,
        1 => 0.6,
        _ => 1.25,
    };
    let f = |v: u8| (v as f64 * k).min(255.0).round() as u8;
    RGBAColor(f(r), f(g), f(b), 1.0)
}

/// A lighter tint of `c` (opaque, so overlapping lines stay crisp).
pub fn light(c: Colour) -> Colour {
    let t = |v: u8| (v as f64 + (255.0 - v as f64) * 0.45).round() as u8;
    RGBAColor(t(c.0), t(c.1), t(c.2), 1.0)
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Dash {
    Solid,
    Dashed,
    Dotted,
}

/// One polyline with its legend entry (`None`: no entry).
#[derive(Debug, Clone)]
pub struct Line {
    pub label: Option<String>,
    pub points: Vec<(f64, f64)>,
    pub colour: Colour,
    pub dash: Dash,
    pub width: u32,
    /// Mark the first point with a dot (where a path starts).
    pub start: bool,
    /// A legend entry only (a key to the line styles), nothing drawn.
    pub key: bool,
    /// A reference line (a bound) that does not stretch the axis to reach it.
    pub soft: bool,
}

impl Line {
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, colour: Colour) -> Self {
        let points = points.into_iter().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
        Line { label: Some(label.into()), points, colour, dash: Dash::Solid, width: 2, start: false, key: false, soft: false }
    }
    /// A legend entry explaining a line style; draws nothing.
    pub fn key(label: impl Into<String>, colour: Colour, dash: Dash) -> Self {
        Line { label: Some(label.into()), points: Vec::new(), colour, dash, width: 2, start: false, key: true, soft: false }
    }
    pub fn dashed(mut self) -> Self {
        self.dash = Dash::Dashed;
        self
    }
    pub fn width(mut self, w: u32) -> Self {
        self.width = w;
        self
    }
    pub fn soft(mut self) -> Self {
        self.soft = true;
        self
    }
    pub fn unlabelled(mut self) -> Self {
        self.label = None;
        self
    }
    pub fn with_start(mut self) -> Self {
        self.start = true;
        self
    }
}

/// A circle in the plane (an obstacle's radius); `fill` shades its inside.
#[derive(Debug, Clone)]
pub struct Zone {
    pub label: String,
    pub centre: (f64, f64),
    pub radius: f64,
    pub colour: Colour,
    pub dash: Dash,
    pub fill: bool,
}

/// A vertical marker across every time panel (an agent lost, say).
#[derive(Debug, Clone)]
pub struct Event {
    pub time: f64,
    pub label: String,
}

/// One time-series plot: its y-axis description and lines.
#[derive(Debug, Clone)]
pub struct Panel {
    pub y_label: String,
    pub lines: Vec<Line>,
}

impl Panel {
    pub fn new(y_label: impl Into<String>, lines: Vec<Line>) -> Self {
        Panel { y_label: y_label.into(), lines }
    }
    fn has_data(&self) -> bool {
        self.lines.iter().any(|l| !l.points.is_empty())
    }
}

/// Panels stacked over one time axis, a legend beside each; events drawn across all of them.
/// `None` when no panel has data.
pub fn time_figure(title: &str, panels: &[Panel], events: &[Event]) -> Result<Option<String>, String> {
    let panels: Vec<&Panel> = panels.iter().filter(|p| p.has_data()).collect();
    if panels.is_empty() {
        return Ok(None);
    }
    let (t0, t1) = {
        let ts = panels.iter().flat_map(|p| p.lines.iter()).flat_map(|l| l.points.iter().map(|p| p.0));
        let (lo, hi) = ts.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| (lo.min(t), hi.max(t)));
        if hi > lo {
            // A run recorded every few ticks stops just short of its duration: show the duration.
            let end = hi.ceil();
            (lo, if end - hi < 0.01 * (hi - lo) { end } else { hi })
        } else {
            (lo - 0.5, lo + 0.5)
        }
    };
    let events: Vec<&Event> = events.iter().filter(|e| e.time >= t0 && e.time <= t1).collect();
    // Soft lines (bounds) that would squash the data are left out and said to be off scale.
    let shown: Vec<Vec<Line>> = panels.iter().map(|p| on_scale(&p.lines)).collect();
    let legends: Vec<Vec<Entry>> = shown
        .iter()
        .map(|lines| {
            let mut v = Vec::new();
            entries(lines, &mut v);
            for e in &events {
                push_entry(&mut v, Entry { label: e.label.clone(), colour: INK, sample: Sample::Line(Dash::Dotted, 2) });
            }
            v
        })
        .collect();
    let lw = legends.iter().map(|l| legend_width(l)).max().unwrap_or(150);
    let y_ranges: Vec<(f64, f64)> =
        shown.iter().map(|lines| padded(lines.iter().filter(|l| !l.key).flat_map(|l| l.points.iter().map(|p| p.1)))).collect();
    let y_area = y_ranges.iter().map(|&r| label_area(r)).max().unwrap_or(84);
    let panel_h = if panels.len() == 1 { SINGLE_PANEL_H } else { PANEL_H };
    let height = TITLE_H + panel_h * panels.len() as u32 + 10;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (head, body) = root.split_vertically(TITLE_H);
        draw_title(&head, title)?;
        let body = body.margin(0, 10, 0, 0);
        let rows = body.split_evenly((panels.len(), 1));
        for ((((area, panel), lines), legend), &(y0, y1)) in rows.iter().zip(&panels).zip(&shown).zip(&legends).zip(&y_ranges) {
            let (plot, side) = area.split_horizontally(WIDTH - lw);
            let mut chart = ChartBuilder::on(&plot)
                .margin_top(10)
                .margin_right(24)
                .margin_left(6)
                .x_label_area_size(50)
                .y_label_area_size(y_area)
                .build_cartesian_2d(t0..t1, y0..y1)
                .map_err(err)?;
            mesh(&mut chart, "time (s)", &panel.y_label)?;
            for e in &events {
                draw_polyline(&mut chart, vec![(e.time, y0), (e.time, y1)], INK, Dash::Dotted, 2)?;
            }
            for l in lines {
                draw_line(&mut chart, l, false)?;
            }
            draw_legend(&side.margin(10, 0, 0, 0), legend)?;
        }
        root.present().map_err(err)?;
    }
    Ok(Some(svg))
}

/// Paths in the plane with equal axis scales, obstacle zones beneath them. `None` when there is
/// no path to draw.
pub fn plane_figure(title: &str, lines: &[Line], zones: &[Zone]) -> Result<Option<String>, String> {
    if !lines.iter().any(|l| !l.points.is_empty()) {
        return Ok(None);
    }
    let mut legend = Vec::new();
    entries(lines, &mut legend);
    for z in zones {
        let sample = if z.fill { Sample::Patch } else { Sample::Line(z.dash, 2) };
        push_entry(&mut legend, Entry { label: z.label.clone(), colour: z.colour, sample });
    }
    let xs = lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.0))
        .chain(zones.iter().flat_map(|z| [z.centre.0 - z.radius, z.centre.0 + z.radius]));
    let ys = lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.1))
        .chain(zones.iter().flat_map(|z| [z.centre.1 - z.radius, z.centre.1 + z.radius]));
    let (x0, x1) = padded(xs);
    let (y0, y1) = padded(ys);
    let lw = legend_width(&legend);
    // Label areas and margins around the plotting area, as built below.
    let y_area = label_area((y0, y1));
    let (left, right, top, bottom) = (y_area + 10, 24, 10, 54 + 10);
    let pw = (WIDTH - lw - left - right) as f64;
    let ph = (pw * (y1 - y0) / (x1 - x0)).clamp(360.0, 780.0).max(legend.len() as f64 * 21.0 + 20.0);
    let height = TITLE_H + ph.round() as u32 + top + bottom;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (head, body) = root.split_vertically(TITLE_H);
        draw_title(&head, title)?;
        let (plot, side) = body.split_horizontally(WIDTH - lw);
        let build = |xr: (f64, f64), yr: (f64, f64)| {
            ChartBuilder::on(&plot)
                .margin_top(top)
                .margin_right(right)
                .margin_left(10)
                .margin_bottom(10)
                .x_label_area_size(54)
                .y_label_area_size(y_area)
                .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
                .map_err(err)
        };
        // Equal scales: one metre is as many pixels along x as along y.
        let (w, h) = build((x0, x1), (y0, y1))?.plotting_area().dim_in_pixel();
        let scale = ((x1 - x0) / w as f64).max((y1 - y0) / h as f64);
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let (hx, hy) = (scale * w as f64 / 2.0, scale * h as f64 / 2.0);
        let mut chart = build((cx - hx, cx + hx), (cy - hy, cy + hy))?;
        mesh(&mut chart, "x (m)", "y (m)")?;
        for z in zones {
            let ring: Vec<(f64, f64)> = (0..=120)
                .map(|k| {
                    let a = k as f64 / 120.0 * std::f64::consts::TAU;
                    (z.centre.0 + z.radius * a.cos(), z.centre.1 + z.radius * a.sin())
                })
                .collect();
            if z.fill {
                chart.draw_series(std::iter::once(Polygon::new(ring.clone(), z.colour.mix(0.18).filled()))).map_err(err)?;
            }
            draw_polyline(&mut chart, ring, z.colour, z.dash, 2)?;
            chart.draw_series(std::iter::once(Cross::new(z.centre, 5, style(z.colour, 2)))).map_err(err)?;
        }
        for l in lines {
            draw_line(&mut chart, l, true)?;
        }
        draw_legend(&side.margin(top as i32, 0, 0, 0), &legend)?;
        root.present().map_err(err)?;
    }
    Ok(Some(svg))
}

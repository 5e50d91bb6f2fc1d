//! `cohort-tools plot` (hidden; the report script calls it): latency-percentile plots of
//! HdrHistogram percentile-distribution files (`.hgrm`, as the runtime writes them). The x axis
//! counts "nines" (90 %, 99 %, 99.9 %, … evenly spaced, i.e. log₁₀ 1/(1−p)), the y axis is the
//! latency on a log scale, so a distribution's body and its tail read on one figure.

use clap::Args;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args)]
pub struct PlotArgs {
    /// The SVG to write.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub title: String,
    /// Horizontal reference lines, `label=µs` (e.g. a 1 ms period).
    #[arg(long = "mark")]
    pub marks: Vec<String>,
    /// Distributions to draw, `label=file.hgrm`, in legend order.
    #[arg(required = true)]
    pub series: Vec<String>,
}

/// `(nines, µs)` points of one `.hgrm` file; the final 100 % line (infinitely many nines) is
/// left out, as HdrHistogram's own plotter does.
pub fn read_hgrm(path: &Path) -> Result<Vec<(f64, f64)>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut points = Vec::new();
    for line in text.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < 3 || line.starts_with('#') {
            continue;
        }
        let (Ok(us), Ok(p)) = (f[0].parse::<f64>(), f[1].parse::<f64>()) else { continue };
        if p < 1.0 && us > 0.0 {
            points.push((-(1.0 - p).log10(), us));
        }
    }
    Ok(points)
}

/// "99.9 %" for 3 nines.
fn nines_label(x: f64) -> String {
    let p = 100.0 * (1.0 - 10f64.powf(-x));
    let digits = (x.round() as i64 - 2).max(0) as usize;
    format!("{p:.digits$} %")
}

fn colour(i: usize) -> RGBColor {
    const P: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(23, 190, 207),
    ];
    P[i % P.len()]
}

fn err<E: std::fmt::Display>(e: E) -> String {
    format!("drawing: {e}")
}

/// Draws `series` (label, points) with horizontal `marks` (label, µs) into an SVG string.
pub fn draw(title: &str, series: &[(String, Vec<(f64, f64)>)], marks: &[(String, f64)]) -> Result<String, String> {
    let all = series.iter().flat_map(|(_, p)| p.iter());
    let x_max = all.clone().map(|p| p.0).fold(1.0f64, f64::max).ceil().max(2.0);
    let lo = all.clone().map(|p| p.1).chain(marks.iter().map(|m| m.1)).fold(f64::INFINITY, f64::min);
    let hi = all.map(|p| p.1).chain(marks.iter().map(|m| m.1)).fold(0.0f64, f64::max);
    if !lo.is_finite() || hi <= 0.0 {
        return Err("no data to plot".into());
    }
    let (y0, y1) = (10f64.powf(lo.log10().floor()), 10f64.powf(hi.log10().ceil()).max(lo * 10.0));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 560)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(16)
            .margin_right(48)
            .x_label_area_size(44)
            .y_label_area_size(70)
            .build_cartesian_2d(0f64..x_max, (y0..y1).log_scale())
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_labels(x_max as usize + 1)
            .x_label_formatter(&|x| nines_label(*x))
            .y_label_formatter(&|y| if *y >= 1.0 { format!("{y:.0}") } else { format!("{y}") })
            .x_desc("percentile")
            .y_desc("latency (µs)")
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        for (label, us) in marks {
            let style = ShapeStyle::from(&RGBColor(120, 120, 120)).stroke_width(1);
            chart
                .draw_series(DashedLineSeries::new([(0.0, *us), (x_max, *us)], 6, 4, style))
                .map_err(err)?
                .label(label.clone())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
        }
        for (i, (label, points)) in series.iter().enumerate() {
            let c = colour(i);
            chart
                .draw_series(LineSeries::new(points.iter().copied(), c.stroke_width(2)))
                .map_err(err)?
                .label(label.clone())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

fn split(s: &str) -> Result<(String, String), String> {
    s.split_once('=').map(|(a, b)| (a.to_string(), b.to_string())).ok_or(format!("{s:?}: expected label=value"))
}

pub fn run(args: &PlotArgs) -> ExitCode {
    let go = || -> Result<(), String> {
        let mut series = Vec::new();
        for s in &args.series {
            let (label, file) = split(s)?;
            series.push((label, read_hgrm(Path::new(&file))?));
        }
        let marks = args
            .marks
            .iter()
            .map(|m| split(m).and_then(|(l, v)| Ok((l, v.parse::<f64>().map_err(|e| format!("{m}: {e}"))?))))
            .collect::<Result<Vec<_>, _>>()?;
        let svg = draw(&args.title, &series, &marks)?;
        std::fs::write(&args.out, svg).map_err(|e| format!("{}: {e}", args.out.display()))
    };
    match go() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cohort-tools plot: {e}");
            ExitCode::from(1)
        }
    }
}

/// Horizontal stacked bars: one row per `(label, [(part, value)])`, parts coloured alike
/// across rows and named in the legend. For small breakdowns (where a tick's time goes).
pub fn bars(title: &str, x_desc: &str, rows: &[(String, Vec<(String, f64)>)]) -> Result<String, String> {
    let x_max = rows.iter().map(|(_, p)| p.iter().map(|q| q.1.max(0.0)).sum::<f64>()).fold(0.0f64, f64::max) * 1.6;
    if rows.is_empty() || x_max <= 0.0 {
        return Err("no data to plot".into());
    }
    let n = rows.len();
    let labels: Vec<String> = rows.iter().map(|r| r.0.clone()).collect();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 120 + 60 * n as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(16)
            .margin_right(48)
            .x_label_area_size(44)
            .y_label_area_size(90)
            .build_cartesian_2d(0f64..x_max, -0.5f64..n as f64 - 0.5)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(n)
            .y_label_formatter(&|y| {
                let i = y.round();
                if (y - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
                    labels[n - 1 - i as usize].clone()
                } else {
                    String::new()
                }
            })
            .x_desc(x_desc)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        let parts: Vec<String> = rows.iter().flat_map(|r| r.1.iter().map(|p| p.0.clone())).fold(Vec::new(), |mut v, p| {
            if !v.contains(&p) {
                v.push(p);
            }
            v
        });
        for (k, part) in parts.iter().enumerate() {
            let c = colour(k);
            let mut rects = Vec::new();
            for (i, (_, segs)) in rows.iter().enumerate() {
                let y = (n - 1 - i) as f64;
                let start: f64 = segs.iter().take_while(|s| &s.0 != part).map(|s| s.1.max(0.0)).sum();
                if let Some(s) = segs.iter().find(|s| &s.0 == part) {
                    rects.push(Rectangle::new([(start, y - 0.3), (start + s.1.max(0.0), y + 0.3)], c.filled()));
                }
            }
            chart
                .draw_series(rects)
                .map_err(err)?
                .label(part.clone())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 16, y + 5)], c.filled()));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use cohort_runtime::stats::Latency;

    #[test]
    fn nines_are_labelled_as_percentiles() {
        assert_eq!(nines_label(0.0), "0 %");
        assert_eq!(nines_label(1.0), "90 %");
        assert_eq!(nines_label(2.0), "99 %");
        assert_eq!(nines_label(3.0), "99.9 %");
        assert_eq!(nines_label(4.0), "99.99 %");
    }

    #[test]
    fn a_histogram_file_reads_back_and_draws() {
        let mut l = Latency::new("t");
        for v in 1..=10_000u64 {
            l.record(v * 1000);
        }
        let path = std::env::temp_dir().join(format!("cohort-plot-{}.hgrm", std::process::id()));
        std::fs::write(&path, l.percentile_distribution()).unwrap();
        let p = read_hgrm(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        // Monotone in both axes; the median near 5 ms.
        assert!(p.windows(2).all(|w| w[0].0 <= w[1].0 && w[0].1 <= w[1].1));
        let median = p.iter().find(|q| q.0 >= -(0.5f64).log10()).unwrap();
        assert!((median.1 - 5000.0).abs() < 10.0, "{median:?}");
        let svg = draw("test", &[("a".into(), p)], &[("1 ms".into(), 1000.0)]).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("99.9 %") && svg.contains("1 ms"));
    }
}

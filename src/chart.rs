//! PNG line and point charts for `iisph validate` (plotters, with DejaVu Sans compiled in).

use crate::CliError;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use std::path::Path;

/// How a series is drawn.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Line,
    Points,
}

/// One named curve or point set.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub kind: Kind,
}

impl Series {
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self { name: name.into(), points, kind: Kind::Line }
    }
    pub fn points(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self { name: name.into(), points, kind: Kind::Points }
    }
}

/// A chart: title, axis labels, log axes, and an optional horizontal reference line.
pub struct Chart<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub log_x: bool,
    pub log_y: bool,
    pub hline: Option<(f64, &'a str)>,
}

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let font = include_bytes!("../assets/DejaVuSans.ttf");
        if plotters::style::register_font("sans-serif", FontStyle::Normal, font).is_err() {
            unreachable!("the bundled DejaVu Sans parses");
        }
    });
}

/// Draws a colour bar into the right edge of a rendered frame: the ramp of
/// shaders/billboard.wgsl from `range.0` (bottom) to `range.1` (top), its ends and middle
/// labelled, and the field's name and unit above it.
pub fn colour_bar(image: &mut image::RgbaImage, (name, unit): (&str, &str), range: (f32, f32)) -> Result<(), CliError> {
    register_font();
    let (w, h) = image.dimensions();
    let mut rgb: Vec<u8> = image.pixels().flat_map(|p| [p[0], p[1], p[2]]).collect();
    let font = (h / 36).clamp(10, 22);
    let (bar_w, bar_h) = ((h / 40).max(8), (h as f32 * 0.45) as u32);
    let label_w = 6 * font;
    let x0 = w.saturating_sub(label_w + bar_w + 12) as i32;
    let y0 = ((h - bar_h) / 2) as i32;
    let fmt = |v: f32| {
        if v.abs() >= 100.0 || v == 0.0 {
            format!("{v:.0}")
        } else if v.abs() >= 1.0 {
            format!("{v:.2}")
        } else {
            format!("{v:.3}")
        }
    };
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        let draw_err = |e: DrawingAreaErrorKind<_>| CliError::Input(format!("colour bar: {e}"));
        for row in 0..bar_h as i32 {
            let t = 1.0 - row as f32 / (bar_h - 1).max(1) as f32;
            let c = iisph_gpu::ramp(t).map(|v| (v * 255.0).round() as u8);
            root.draw(&Rectangle::new([(x0, y0 + row), (x0 + bar_w as i32, y0 + row + 1)], RGBColor(c[0], c[1], c[2]).filled()))
                .map_err(draw_err)?;
        }
        let style = ("sans-serif", font as f64).into_font().color(&RGBColor(230, 230, 235));
        let tx = x0 + bar_w as i32 + 6;
        for (t, v) in [(0.0, range.1), (0.5, 0.5 * (range.0 + range.1)), (1.0, range.0)] {
            let y = y0 + (t * bar_h as f32) as i32 - font as i32 / 2;
            root.draw(&Text::new(fmt(v), (tx, y), style.clone())).map_err(draw_err)?;
        }
        // The title centred over the bar and its labels, moved left where it would leave the
        // image.
        let title = format!("{name} ({unit})");
        let width = root.estimate_text_size(&title, &style).map_err(draw_err)?.0 as i32;
        let centre = x0 + (bar_w + 6 + label_w) as i32 / 2;
        let title_x = (centre - width / 2).min(w as i32 - width - 4).max(0);
        root.draw(&Text::new(title, (title_x, y0 - 2 * font as i32), style)).map_err(draw_err)?;
        root.present().map_err(draw_err)?;
    }
    for (p, c) in image.pixels_mut().zip(rgb.chunks_exact(3)) {
        p.0 = [c[0], c[1], c[2], p[3]];
    }
    Ok(())
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> CliError {
    CliError::Core(iisph_core::Error::io(path, std::io::Error::other(e.to_string())))
}

/// The finite (and, on log axes, positive) points of every series, and their ranges.
fn bounds(series: &[Series], c: &Chart) -> Option<((f64, f64), (f64, f64))> {
    let ok = |v: f64, log: bool| v.is_finite() && (!log || v > 0.0);
    let pts: Vec<(f64, f64)> =
        series.iter().flat_map(|s| s.points.iter().copied()).filter(|&(x, y)| ok(x, c.log_x) && ok(y, c.log_y)).collect();
    let mut ys: Vec<f64> = pts.iter().map(|p| p.1).collect();
    if let Some((y, _)) = c.hline {
        ys.push(y);
    }
    let xs: Vec<f64> = pts.iter().map(|p| p.0).collect();
    let span = |v: &[f64], log: bool| {
        let (lo, hi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
        if !(lo.is_finite() && hi.is_finite()) {
            return None;
        }
        Some(if log {
            (lo / 1.5, hi * 1.5)
        } else {
            let pad = ((hi - lo) * 0.05).max(1e-12 + lo.abs() * 0.05);
            (lo - pad, hi + pad)
        })
    };
    Some((span(&xs, c.log_x)?, span(&ys, c.log_y)?))
}

/// The corner of the plot whose legend box covers the fewest points of `series`: the box
/// is 45 % of the width and as tall as the legend's rows, in the axes' own (log or linear)
/// coordinates over `range`.
fn legend_corner(series: &[Series], c: &Chart, range: ((f64, f64), (f64, f64))) -> SeriesLabelPosition {
    let unit = |v: f64, (lo, hi): (f64, f64), log: bool| if log { (v.ln() - lo.ln()) / (hi.ln() - lo.ln()) } else { (v - lo) / (hi - lo) };
    let rows = series.len() + c.hline.is_some() as usize;
    let (w, h) = (0.45, ((rows as f64 + 1.0) * 22.0 / 440.0).min(0.95));
    let corners = [
        (SeriesLabelPosition::UpperRight, 1.0 - w, 1.0 - h),
        (SeriesLabelPosition::UpperLeft, 0.0, 1.0 - h),
        (SeriesLabelPosition::LowerRight, 1.0 - w, 0.0),
        (SeriesLabelPosition::LowerLeft, 0.0, 0.0),
    ];
    let covered = |x0: f64, y0: f64| {
        series
            .iter()
            .flat_map(|s| s.points.iter())
            .map(|&(x, y)| (unit(x, range.0, c.log_x), unit(y, range.1, c.log_y)))
            .filter(|&(u, v)| u >= x0 && u <= x0 + w && v >= y0 && v <= y0 + h)
            .count()
    };
    corners.into_iter().min_by_key(|&(_, x0, y0)| covered(x0, y0)).map_or(SeriesLabelPosition::UpperRight, |c| c.0)
}

fn draw<X, Y>(path: &Path, c: &Chart, series: &[Series], x: X, y: Y) -> Result<(), Box<dyn std::error::Error>>
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(c.title, ("sans-serif", 22))
        .margin(14)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_desc(c.x_label)
        .y_desc(c.y_label)
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style(("sans-serif", 14))
        .draw()?;
    for (k, s) in series.iter().enumerate() {
        let color = Palette99::pick(k).to_rgba();
        let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(|(a, b)| a.is_finite() && b.is_finite()).collect();
        let drawn = match s.kind {
            // Segment by segment: a polyline's mitred joins shoot far past a sharp spike
            // (seen as lines below zero in the noisy wall-pressure curves).
            Kind::Line => chart.draw_series(pts.windows(2).map(|w| PathElement::new(vec![w[0], w[1]], color.stroke_width(2))))?,
            Kind::Points => chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 4, color.filled())))?,
        };
        drawn.label(s.name.clone()).legend(move |(x, y)| Rectangle::new([(x, y - 4), (x + 16, y + 4)], color.filled()));
    }
    if let Some((y, name)) = c.hline {
        let (x0, x1) = (chart.x_range().start, chart.x_range().end);
        chart
            .draw_series(LineSeries::new(vec![(x0, y), (x1, y)], BLACK.stroke_width(1)))?
            .label(name)
            .legend(move |(x, yy)| PathElement::new(vec![(x, yy), (x + 16, yy)], BLACK));
    }
    let range = ((chart.x_range().start, chart.x_range().end), (chart.y_range().start, chart.y_range().end));
    chart
        .configure_series_labels()
        .position(legend_corner(series, c, range))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()?;
    root.present()?;
    Ok(())
}

/// A tick label: at most four decimals with trailing zeros cut (0.30000000000000004 is
/// "0.3"), and exponent form for very small or large magnitudes.
fn tick(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e7).contains(&a) {
        return format!("{v:.1e}");
    }
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// Draws `series` into a 900 x 560 PNG at `path`.
pub fn save(path: &Path, c: &Chart, series: &[Series]) -> Result<(), CliError> {
    register_font();
    let Some(((x0, x1), (y0, y1))) = bounds(series, c) else {
        return Err(io_err(path, "no finite points to chart"));
    };
    let r = match (c.log_x, c.log_y) {
        (false, false) => draw(path, c, series, x0..x1, y0..y1),
        (true, false) => draw(path, c, series, (x0..x1).log_scale(), y0..y1),
        (false, true) => draw(path, c, series, x0..x1, (y0..y1).log_scale()),
        (true, true) => draw(path, c, series, (x0..x1).log_scale(), (y0..y1).log_scale()),
    };
    r.map_err(|e| io_err(path, e))
}

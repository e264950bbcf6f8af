//! SVG plots: the only module that knows plotters.

use crate::error::{Error, Result};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// One series of a line chart: `(x, estimate, low, high)` points.
pub struct Series {
    /// The legend label.
    pub name: String,
    /// The points, in x order.
    pub points: Vec<(f64, f64, f64, f64)>,
}

const SIZE: (u32, u32) = (760, 460);
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

fn plot_error(name: &Path, error: impl std::fmt::Display) -> Error {
    Error::Plot {
        name: name.display().to_string(),
        message: error.to_string(),
    }
}

/// How a line chart's axes are drawn.
#[derive(Debug, Clone, Default)]
pub struct Axes {
    /// x on a log scale (bit error rates).
    pub log_x: bool,
    /// A tick at each of these x values (e.g. every BER a campaign has) instead of the
    /// plotting library's choice.
    pub x_ticks: Option<Vec<f64>>,
    /// A fixed y range (rates: 0 to 1) instead of the data's.
    pub y_range: Option<(f64, f64)>,
}

/// Text sizes: legible at the report's 760 px width (plotters writes 0.8 of these, so axis
/// text comes out at least 12 px).
const TICK_FONT: u32 = 15;
const AXIS_FONT: u32 = 17;
const LEGEND_FONT: u32 = 15;

/// Estimates with interval bars (and, with `band`, a shaded band) against x, one line per
/// series, on `axes`.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    axes: &Axes,
    band: bool,
) -> Result<()> {
    let log_x = axes.log_x;
    let all = series.iter().flat_map(|s| s.points.iter());
    let (mut x_min, mut x_max, mut y_min, mut y_max) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y, low, high) in all {
        x_min = x_min.min(x);
        x_max = x_max.max(x);
        for v in [y, low, high] {
            if v.is_finite() {
                y_min = y_min.min(v);
                y_max = y_max.max(v);
            }
        }
    }
    if !x_min.is_finite() {
        return Ok(());
    }
    if x_max <= x_min {
        x_max = if log_x { x_min * 10.0 } else { x_min + 1.0 };
    }
    if log_x {
        x_min /= 1.5;
        x_max *= 1.5;
    }
    // Headroom above for the legend, unless the range is fixed.
    let span = (y_max - y_min).max(1e-3);
    let (y_min, y_max) = axes.y_range.unwrap_or((
        y_min - span * 0.05,
        y_max + span * 0.05 + span * 0.08 * series.len().min(6) as f64,
    ));
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    let mut builder = ChartBuilder::on(&root);
    builder
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60);
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(x_label)
                .y_desc(y_label)
                .label_style(("sans-serif", TICK_FONT))
                .axis_desc_style(("sans-serif", AXIS_FONT))
                .x_labels(8)
                .x_label_formatter(&|v| compact(*v))
                .light_line_style(WHITE.mix(0.0))
                .draw()
                .map_err(|e| plot_error(path, e))?;
            for (i, s) in series.iter().enumerate() {
                let colour = PALETTE[i % PALETTE.len()];
                if band && s.points.len() > 1 {
                    let mut outline: Vec<(f64, f64)> =
                        s.points.iter().map(|p| (p.0, p.3)).collect();
                    outline.extend(s.points.iter().rev().map(|p| (p.0, p.2)));
                    chart
                        .draw_series(std::iter::once(Polygon::new(
                            outline,
                            colour.mix(0.2).filled(),
                        )))
                        .map_err(|e| plot_error(path, e))?;
                } else {
                    chart
                        .draw_series(s.points.iter().map(|&(x, y, low, high)| {
                            ErrorBar::new_vertical(x, low, y, high, colour.stroke_width(1), 6)
                        }))
                        .map_err(|e| plot_error(path, e))?;
                }
                chart
                    .draw_series(LineSeries::new(
                        s.points.iter().map(|p| (p.0, p.1)),
                        colour.stroke_width(2),
                    ))
                    .map_err(|e| plot_error(path, e))?
                    .label(s.name.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                    });
                if !band {
                    chart
                        .draw_series(
                            s.points
                                .iter()
                                .map(|&(x, y, _, _)| Circle::new((x, y), 3, colour.filled())),
                        )
                        .map_err(|e| plot_error(path, e))?;
                }
            }
            chart
                .configure_series_labels()
                .label_font(("sans-serif", LEGEND_FONT))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|e| plot_error(path, e))?;
        }};
    }
    if let (true, Some(ticks)) = (log_x, &axes.x_ticks) {
        draw!(
            builder
                .build_cartesian_2d(
                    (x_min..x_max).log_scale().with_key_points(ticks.clone()),
                    y_min..y_max
                )
                .map_err(|e| plot_error(path, e))?
        );
    } else if log_x {
        draw!(
            builder
                .build_cartesian_2d((x_min..x_max).log_scale(), y_min..y_max)
                .map_err(|e| plot_error(path, e))?
        );
    } else {
        draw!(
            builder
                .build_cartesian_2d(x_min..x_max, y_min..y_max)
                .map_err(|e| plot_error(path, e))?
        );
    }
    root.present().map_err(|e| plot_error(path, e))
}

/// A number in at most 3 significant digits, without float noise (0.007, 1e-5, 900): the
/// one notation of bit error rates in figures.
pub fn compact(value: f64) -> String {
    if value == 0.0 || !value.is_finite() {
        return format!("{value}");
    }
    let magnitude = value.abs().log10().floor() as i32;
    if !(-4..6).contains(&magnitude) {
        return format!("{value:.1e}");
    }
    let decimals = (2 - magnitude).max(0) as usize;
    let text = format!("{value:.decimals$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        text
    }
}

/// A grid of cells coloured by value (dark = low, over the data's range, with a colour
/// bar), rows top to bottom, with the value printed in each cell and `tips[row][column]`
/// as the cell's tooltip (an SVG `<title>`: its interval, say).
#[allow(clippy::too_many_arguments)]
pub fn heatmap(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    columns: &[String],
    rows: &[String],
    values: &[Vec<Option<f64>>],
    tips: &[Vec<Option<String>>],
) -> Result<()> {
    let mut corners = Vec::new();
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    // Colours span the data's range, so 0.95 and 1.00 differ where the data sit there; the
    // bar on the right says which values the colours mean.
    let present = values
        .iter()
        .flatten()
        .flatten()
        .copied()
        .filter(|v| v.is_finite());
    let (low, high) = present.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let (low, high) = if low.is_finite() && high > low {
        (low, high)
    } else if low.is_finite() {
        (low - 0.5, low + 0.5)
    } else {
        (0.0, 1.0)
    };
    let scaled = |v: f64| (v - low) / (high - low);
    let (plot_area, bar_area) = root.split_horizontally(SIZE.0 - 110);
    colour_bar(&bar_area, low, high, path)?;
    let root = plot_area;
    let (width, height) = (columns.len() as i32, rows.len() as i32);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(80)
        // A segmented range a..b has a segment for every value from a to b inclusive.
        .build_cartesian_2d(
            (0..width - 1).into_segmented(),
            (0..height - 1).into_segmented(),
        )
        .map_err(|e| plot_error(path, e))?;
    // Row 0 of `values` is drawn at the top.
    let label = |names: &[String], flip: bool, value: &SegmentValue<i32>| match value {
        SegmentValue::CenterOf(i) => {
            let index = if flip { height - 1 - *i } else { *i };
            names.get(index as usize).cloned().unwrap_or_default()
        }
        _ => String::new(),
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", TICK_FONT))
        .axis_desc_style(("sans-serif", AXIS_FONT))
        .x_labels(columns.len() + 1)
        .y_labels(rows.len() + 1)
        .x_label_formatter(&|v| label(columns, false, v))
        .y_label_formatter(&|v| label(rows, true, v))
        .draw()
        .map_err(|e| plot_error(path, e))?;
    for (r, row) in values.iter().enumerate() {
        for (c, value) in row.iter().enumerate() {
            let (x, y) = (c as i32, height - 1 - r as i32);
            let (fill, text) = match value {
                Some(v) => (colour_of(scaled(*v)), format!("{v:.2}")),
                None => (RGBColor(230, 230, 230), "-".to_string()),
            };
            let corner =
                |dx: i32, dy: i32| (SegmentValue::Exact(x + dx), SegmentValue::Exact(y + dy));
            if let Some(tip) = tips.get(r).and_then(|row| row.get(c)).cloned().flatten() {
                let (a, b) = (
                    chart.backend_coord(&corner(0, 0)),
                    chart.backend_coord(&corner(1, 1)),
                );
                corners.push(((a.0.min(b.0), a.1.min(b.1)), tip));
            }
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [corner(0, 0), corner(1, 1)],
                    fill.filled(),
                )))
                .map_err(|e| plot_error(path, e))?;
            let ink = if value.is_some_and(|v| scaled(v) < 0.5) {
                WHITE
            } else {
                BLACK
            };
            let style = ("sans-serif", 14)
                .into_font()
                .color(&ink)
                .pos(Pos::new(HPos::Center, VPos::Center));
            chart
                .draw_series(std::iter::once(Text::new(
                    text,
                    (SegmentValue::CenterOf(x), SegmentValue::CenterOf(y)),
                    style,
                )))
                .map_err(|e| plot_error(path, e))?;
        }
    }
    root.present().map_err(|e| plot_error(path, e))?;
    drop(chart);
    drop(root);
    add_titles(path, &corners)
}

/// Gives the SVG's rectangles whose top-left corner is one of `tips`' a `<title>` (a
/// tooltip): plotters draws no titles, so they are added to the written file.
fn add_titles(path: &Path, tips: &[((i32, i32), String)]) -> Result<()> {
    if tips.is_empty() {
        return Ok(());
    }
    let mut svg = std::fs::read_to_string(path).map_err(|e| plot_error(path, e))?;
    for ((x, y), tip) in tips {
        let start = format!("<rect x=\"{x}\" y=\"{y}\" ");
        let Some(at) = svg.find(&start) else { continue };
        let Some(end) = svg[at..].find("/>").map(|e| at + e) else {
            continue;
        };
        let escaped = tip
            .replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;");
        svg.replace_range(end..end + 2, &format!("><title>{escaped}</title></rect>"));
    }
    std::fs::write(path, svg).map_err(|e| plot_error(path, e))
}

/// A vertical colour bar from `low` (bottom) to `high` (top) with its scale.
fn colour_bar(
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    low: f64,
    high: f64,
    path: &Path,
) -> Result<()> {
    let (top, bottom, left, right) = (60, SIZE.1 as i32 - 70, 10, 34);
    let steps = 40;
    for k in 0..steps {
        let (y0, y1) = (
            bottom - (bottom - top) * (k + 1) / steps,
            bottom - (bottom - top) * k / steps,
        );
        let colour = colour_of((k as f64 + 0.5) / steps as f64);
        area.draw(&Rectangle::new([(left, y0), (right, y1)], colour.filled()))
            .map_err(|e| plot_error(path, e))?;
    }
    let style = ("sans-serif", TICK_FONT)
        .into_font()
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for k in 0..=4 {
        let value = low + (high - low) * k as f64 / 4.0;
        let y = bottom - (bottom - top) * k / 4;
        area.draw(&Text::new(
            format!("{value:.2}"),
            (right + 6, y),
            style.clone(),
        ))
        .map_err(|e| plot_error(path, e))?;
    }
    let note = ("sans-serif", LEGEND_FONT)
        .into_font()
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Top));
    for (line, text) in ["colours span", "the data's range"].iter().enumerate() {
        area.draw(&Text::new(
            text.to_string(),
            (left - 4, bottom + 12 + 16 * line as i32),
            note.clone(),
        ))
        .map_err(|e| plot_error(path, e))?;
    }
    Ok(())
}

/// Dark purple (0) through teal to yellow (1), like viridis.
fn colour_of(value: f64) -> RGBColor {
    const STOPS: [(f64, (f64, f64, f64)); 5] = [
        (0.0, (68.0, 1.0, 84.0)),
        (0.25, (59.0, 82.0, 139.0)),
        (0.5, (33.0, 145.0, 140.0)),
        (0.75, (94.0, 201.0, 98.0)),
        (1.0, (253.0, 231.0, 37.0)),
    ];
    let v = value.clamp(0.0, 1.0);
    let i = STOPS
        .iter()
        .rposition(|(at, _)| *at <= v)
        .unwrap_or(0)
        .min(STOPS.len() - 2);
    let (a, (r0, g0, b0)) = STOPS[i];
    let (b, (r1, g1, b1)) = STOPS[i + 1];
    let t = (v - a) / (b - a);
    let mix = |x: f64, y: f64| (x + (y - x) * t).round() as u8;
    RGBColor(mix(r0, r1), mix(g0, g1), mix(b0, b1))
}

/// Bars of counts over equal bins from `low` to `high`, one colour per series, side by side.
pub fn histogram(
    path: &Path,
    title: &str,
    x_label: &str,
    low: f64,
    high: f64,
    series: &[(String, Vec<u64>)],
) -> Result<()> {
    let Some(bins) = series.first().map(|s| s.1.len()) else {
        return Ok(());
    };
    let fractions: Vec<Vec<f64>> = series
        .iter()
        .map(|(_, counts)| {
            let total = counts.iter().sum::<u64>().max(1) as f64;
            counts.iter().map(|&c| c as f64 / total).collect()
        })
        .collect();
    let top = fractions
        .iter()
        .flatten()
        .copied()
        .fold(0.0, f64::max)
        .max(1e-3)
        * 1.1;
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(low..high, 0.0..top)
        .map_err(|e| plot_error(path, e))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc("fraction of values")
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(|e| plot_error(path, e))?;
    let width = (high - low) / bins as f64;
    let share = width / series.len() as f64;
    for (s, ((name, _), values)) in series.iter().zip(&fractions).enumerate() {
        let colour = PALETTE[s % PALETTE.len()];
        chart
            .draw_series(values.iter().enumerate().map(|(i, &v)| {
                let x0 = low + width * i as f64 + share * s as f64;
                Rectangle::new([(x0, 0.0), (x0 + share, v)], colour.filled())
            }))
            .map_err(|e| plot_error(path, e))?
            .label(name.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| plot_error(path, e))?;
    root.present().map_err(|e| plot_error(path, e))
}

#[cfg(test)]
mod tests {
    use super::compact;

    #[test]
    fn labels_are_short() {
        assert_eq!(compact(0.007000000000000001), "0.007");
        assert_eq!(compact(0.0125), "0.0125");
        assert_eq!(compact(900.0), "900");
        assert_eq!(compact(0.5), "0.5");
        assert_eq!(compact(1e-6), "1.0e-6");
        assert_eq!(compact(0.0), "0");
    }
}

//! SVG plots: the only module that knows plotters.

use crate::error::{Error, Result};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;
use std::sync::LazyLock;

/// One series of a line chart: `(x, estimate, low, high)` points.
pub struct Series {
    /// The legend label.
    pub name: String,
    /// The points, in x order.
    pub points: Vec<(f64, f64, f64, f64)>,
}

const SIZE: (u32, u32) = (760, 460);

/// Paul Tol's "muted" colour-blind-safe qualitative palette (indigo, rose, teal, sand, wine,
/// cyan, green, purple, olive), in the order series take them: no chart gives two series
/// one colour (a chart of more series is drawn as small multiples), and none is black, the
/// colour of axes and text.
pub const PALETTE: [RGBColor; 9] = [
    RGBColor(51, 34, 136),
    RGBColor(204, 102, 119),
    RGBColor(68, 170, 153),
    RGBColor(221, 204, 119),
    RGBColor(136, 34, 85),
    RGBColor(136, 204, 238),
    RGBColor(17, 119, 51),
    RGBColor(170, 68, 153),
    RGBColor(153, 153, 51),
];

fn plot_error(name: &Path, error: impl std::fmt::Display) -> Error {
    Error::Plot {
        name: name.display().to_string(),
        message: error.to_string(),
    }
}

/// Pixels of a figure's PNG a pixel of its SVG: 300 dpi for the SVG's 96, print
/// resolution (a 760 px wide figure is 2,375 px, 7.9 inches).
pub const PNG_SCALE: f32 = 300.0 / 96.0;

/// The font every PNG's text is set in (DejaVu Sans, embedded: the same pixels on a machine
/// without fonts); plotters' "sans-serif" resolves to it.
static FONTS: LazyLock<resvg::usvg::FontdbResolver> = LazyLock::new(|| {
    resvg::usvg::FontdbResolver::new(|| {
        let mut fonts = resvg::usvg::fontdb::Database::new();
        fonts.load_font_data(dejavu::sans::regular().to_vec());
        fonts.set_sans_serif_family("DejaVu Sans");
        fonts
    })
});

/// The pixels of an SVG figure at `scale` pixels a pixel (white where it draws nothing).
pub fn render_svg(svg: &str, scale: f32) -> std::result::Result<resvg::tiny_skia::Pixmap, String> {
    let resolvers = resvg::usvg::Resolvers {
        font: &*FONTS,
        ..resvg::usvg::Resolvers::default()
    };
    let tree = resvg::usvg::Tree::from_str(svg, &resvg::usvg::Options::default(), &resolvers)
        .map_err(|e| e.to_string())?;
    let size = tree
        .size()
        .to_int_size()
        .scale_by(scale)
        .ok_or("an empty figure")?;
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height())
        .ok_or("a figure too large to render")?;
    pixmap.fill(resvg::tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::from_scale(scale, scale),
        &mut pixmap.as_mut(),
    );
    Ok(pixmap)
}

/// An SVG figure as a PNG at print resolution ([`PNG_SCALE`]).
pub fn png_of_svg(svg: &str) -> std::result::Result<Vec<u8>, String> {
    render_svg(svg, PNG_SCALE)?
        .encode_png()
        .map_err(|e| e.to_string())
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

/// Pixels a legend entry's text takes a character (at `LEGEND_FONT`, generously).
const LEGEND_CHAR: u32 = 7;

/// Estimates with interval bars (and, with `band`, a shaded band) against x, one line per
/// series, on `axes`; the legend beside the plot, never over it; more series than
/// [`PALETTE`] has colours are drawn as small multiples (panels of the same axes, stacked).
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    axes: &Axes,
    band: bool,
) -> Result<()> {
    let svg = line_chart_svg(title, x_label, y_label, series, axes, band, true)
        .map_err(|e| plot_error(path, e))?;
    if svg.is_empty() {
        return Ok(());
    }
    std::fs::write(path, svg).map_err(|e| plot_error(path, e))
}

/// The series of each panel: all in one, or in balanced panels of at most
/// [`PALETTE`]'s length.
fn panels(count: usize) -> Vec<std::ops::Range<usize>> {
    let panels = count.div_ceil(PALETTE.len()).max(1);
    let per = count.div_ceil(panels).max(1);
    (0..panels)
        .map(|k| k * per..((k + 1) * per).min(count))
        .filter(|r| !r.is_empty())
        .collect()
}

/// [`line_chart`]'s SVG text (empty without points); `legend: false` leaves the legend
/// out, so a test can check that it covers nothing.
#[allow(clippy::too_many_arguments)]
pub(crate) fn line_chart_svg(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    axes: &Axes,
    band: bool,
    legend: bool,
) -> std::result::Result<String, String> {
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
        return Ok(String::new());
    }
    // One x value (a single BER) sits in the middle of its axis.
    if x_max <= x_min {
        let x = x_min;
        (x_min, x_max) = if log_x {
            (x / 3.0, x * 3.0)
        } else {
            (x - 0.5, x + 0.5)
        };
    } else if log_x {
        x_min /= 1.5;
        x_max *= 1.5;
    }
    let span = (y_max - y_min).max(1e-3);
    let (y_min, y_max) = axes
        .y_range
        .unwrap_or((y_min - span * 0.05, y_max + span * 0.05));
    // One notation for every tick of an axis.
    let x_ticks: Vec<f64> = match (&axes.x_ticks, log_x) {
        (Some(ticks), _) => ticks.clone(),
        (None, true) => {
            let (from, to) = (x_min.log10().floor() as i32, x_max.log10().ceil() as i32);
            (from..=to).map(|k| 10f64.powi(k)).collect()
        }
        (None, false) => (0..=8)
            .map(|k| x_min + (x_max - x_min) * k as f64 / 8.0)
            .collect(),
    };
    let x_scientific = x_ticks.iter().any(|&t| needs_scientific(t));
    // plotters steps its y ticks by 1, 2 or 5 times a power of ten near a tenth of the span.
    let y_decimals = (-((y_max - y_min) / 10.0).log10().floor()).clamp(0.0, 6.0) as usize;
    let groups = panels(series.len());
    let longest = series
        .iter()
        .map(|s| s.name.chars().count())
        .max()
        .unwrap_or(0) as u32;
    // The same layout with or without the legend drawn.
    let legend_width = (50 + LEGEND_CHAR * longest).min(520);
    let panel_height = if groups.len() > 1 { 380 } else { SIZE.1 };
    let size = (SIZE.0 + legend_width, panel_height * groups.len() as u32);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let rows = root.split_evenly((groups.len(), 1));
        for (panel, (area, range)) in rows.iter().zip(&groups).enumerate() {
            let (plot_area, legend_area) = area.split_horizontally(SIZE.0);
            let caption = if groups.len() > 1 {
                format!("{title} ({} of {})", panel + 1, groups.len())
            } else {
                title.to_string()
            };
            let mut builder = ChartBuilder::on(&plot_area);
            builder
                .caption(&caption, ("sans-serif", title_font(&caption, SIZE.0)))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(60);
            let shown = &series[range.clone()];
            macro_rules! draw {
                ($chart:expr) => {{
                    let mut chart = $chart;
                    chart
                        .configure_mesh()
                        .x_desc(x_label)
                        .y_desc(y_label)
                        .label_style(("sans-serif", TICK_FONT))
                        .axis_desc_style(("sans-serif", AXIS_FONT))
                        .x_labels(9)
                        .x_label_formatter(&|v| tick(*v, x_scientific))
                        .y_label_formatter(&|v| format!("{v:.y_decimals$}"))
                        .light_line_style(WHITE.mix(0.0))
                        .draw()
                        .map_err(|e| e.to_string())?;
                    for (i, s) in shown.iter().enumerate() {
                        let colour = PALETTE[i];
                        if band && s.points.len() > 1 {
                            let mut outline: Vec<(f64, f64)> =
                                s.points.iter().map(|p| (p.0, p.3)).collect();
                            outline.extend(s.points.iter().rev().map(|p| (p.0, p.2)));
                            chart
                                .draw_series(std::iter::once(Polygon::new(
                                    outline,
                                    colour.mix(0.2).filled(),
                                )))
                                .map_err(|e| e.to_string())?;
                        } else {
                            chart
                                .draw_series(s.points.iter().map(|&(x, y, low, high)| {
                                    ErrorBar::new_vertical(
                                        x,
                                        low,
                                        y,
                                        high,
                                        colour.stroke_width(1),
                                        6,
                                    )
                                }))
                                .map_err(|e| e.to_string())?;
                        }
                        chart
                            .draw_series(LineSeries::new(
                                s.points.iter().map(|p| (p.0, p.1)),
                                colour.stroke_width(2),
                            ))
                            .map_err(|e| e.to_string())?;
                        if !band {
                            chart
                                .draw_series(
                                    s.points.iter().map(|&(x, y, _, _)| {
                                        Circle::new((x, y), 3, colour.filled())
                                    }),
                                )
                                .map_err(|e| e.to_string())?;
                        }
                    }
                }};
            }
            if let (true, Some(ticks)) = (log_x, &axes.x_ticks) {
                draw!(
                    builder
                        .build_cartesian_2d(
                            (x_min..x_max).log_scale().with_key_points(ticks.clone()),
                            y_min..y_max
                        )
                        .map_err(|e| e.to_string())?
                );
            } else if log_x {
                draw!(
                    builder
                        .build_cartesian_2d((x_min..x_max).log_scale(), y_min..y_max)
                        .map_err(|e| e.to_string())?
                );
            } else {
                draw!(
                    builder
                        .build_cartesian_2d(x_min..x_max, y_min..y_max)
                        .map_err(|e| e.to_string())?
                );
            }
            if legend {
                draw_legend(&legend_area, shown)?;
            }
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

/// The legend in its own area beside the plot: a line and a dot of each series' colour,
/// then its name.
fn draw_legend(
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    series: &[Series],
) -> std::result::Result<(), String> {
    let text = ("sans-serif", LEGEND_FONT)
        .into_font()
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for (i, s) in series.iter().enumerate() {
        let (colour, y) = (PALETTE[i], 60 + 24 * i as i32);
        area.draw(&PathElement::new(
            vec![(6, y), (30, y)],
            colour.stroke_width(2),
        ))
        .map_err(|e| e.to_string())?;
        area.draw(&Circle::new((18, y), 3, colour.filled()))
            .map_err(|e| e.to_string())?;
        area.draw(&Text::new(s.name.clone(), (38, y), text.clone()))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// The title's font size: 20, or smaller (down to 12) so a long title fits `width` pixels
/// (a character of sans-serif text is about half its size wide; plotters writes 0.8 of it).
fn title_font(title: &str, width: u32) -> u32 {
    let room = width.saturating_sub(30) as f64;
    let per_point = 0.8 * 0.55 * title.chars().count() as f64;
    ((room / per_point.max(1.0)).floor() as u32).clamp(12, 20)
}

/// The smallest of 1, 2, 4, 5 and 10 times a power of ten at or above `value`: a colour
/// bar's top whose quarters are short numbers.
fn nice_ceiling(value: f64) -> f64 {
    if !(value > 0.0 && value.is_finite()) {
        return 1.0;
    }
    let power = 10f64.powi(value.log10().floor() as i32);
    [1.0, 2.0, 4.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * power)
        .find(|&top| top >= value * (1.0 - 1e-12))
        .unwrap_or(10.0 * power)
}

/// Whether `value` is written in scientific notation (outside 1e-4 ..< 1e6).
fn needs_scientific(value: f64) -> bool {
    value != 0.0 && value.is_finite() && !(-4..6).contains(&(value.abs().log10().floor() as i32))
}

/// A tick: [`compact`], or with `scientific` every tick of the axis as `2.5e-3`, `1e-6`.
pub fn tick(value: f64, scientific: bool) -> String {
    if !scientific || value == 0.0 || !value.is_finite() {
        return compact(value);
    }
    let exponent = value.abs().log10().floor() as i32;
    let mantissa = value / 10f64.powi(exponent);
    let mantissa = format!("{mantissa:.2}");
    let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
    format!("{mantissa}e{exponent}")
}

/// Labels for `values` on one axis, all in one notation (scientific when any needs it).
pub fn tick_labels(values: &[f64]) -> Vec<String> {
    let scientific = values.iter().any(|&v| needs_scientific(v));
    values.iter().map(|&v| tick(v, scientific)).collect()
}

/// The fewest decimals (at most 6) that write every multiple of `step` exactly: 0.25 takes
/// 2, 0.5 one, 50 none (integers without ".0").
fn decimals_for_step(step: f64) -> usize {
    (0..6)
        .find(|&d| {
            let scaled = step * 10f64.powi(d as i32);
            (scaled - scaled.round()).abs() < 1e-9 * scaled.abs().max(1.0)
        })
        .unwrap_or(6)
}

/// A number in at most 3 significant digits, without float noise (0.007, 1e-5, 900): the
/// one notation of bit error rates in figures.
pub fn compact(value: f64) -> String {
    if value == 0.0 || !value.is_finite() {
        return format!("{value}");
    }
    let magnitude = value.abs().log10().floor() as i32;
    if needs_scientific(value) {
        return tick(value, true);
    }
    let decimals = (2 - magnitude).max(0) as usize;
    let text = format!("{value:.decimals$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        text
    }
}

/// The values a heatmap's colours span.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ColourDomain {
    /// A rate's whole domain, 0 to 1, whatever the data.
    Rate,
    /// From 0 to a round number at or just past the largest value (a distance, a count).
    FromZero,
}

/// A grid of cells coloured by value (dark = low, over `domain`, with a colour bar), rows
/// top to bottom, with the value printed in each cell and `tips[row][column]` as the
/// cell's tooltip (an SVG `<title>`: its interval, say).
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
    domain: ColourDomain,
) -> Result<()> {
    let mut corners = Vec::new();
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    // A rate's colours span 0 to 1, so a cell of 1.00 is the colour of success whatever
    // the other cells hold; a distance's from 0 to its largest value.
    let largest = values
        .iter()
        .flatten()
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    let (low, high) = match domain {
        ColourDomain::Rate => (0.0, 1.0),
        ColourDomain::FromZero => (0.0, nice_ceiling(largest)),
    };
    let scaled = |v: f64| (v - low) / (high - low);
    let (plot_area, bar_area) = root.split_horizontally(SIZE.0 - 110);
    colour_bar(&bar_area, low, high, domain, path)?;
    let root = plot_area;
    let (width, height) = (columns.len() as i32, rows.len() as i32);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", title_font(title, SIZE.0 - 110)))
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
    domain: ColourDomain,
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
    let decimals = decimals_for_step((high - low) / 4.0);
    for k in 0..=4 {
        let value = low + (high - low) * k as f64 / 4.0;
        let y = bottom - (bottom - top) * k / 4;
        area.draw(&Text::new(
            format!("{value:.decimals$}"),
            (right + 6, y),
            style.clone(),
        ))
        .map_err(|e| plot_error(path, e))?;
    }
    let note = ("sans-serif", LEGEND_FONT)
        .into_font()
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Top));
    let lines = match domain {
        ColourDomain::Rate => ["a rate's", "range, 0 to 1"],
        ColourDomain::FromZero => ["from 0 to just", "past the largest"],
    };
    for (line, text) in lines.iter().enumerate() {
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

/// Bars of counts over equal bins from `low` to `high`, one colour per series, side by side,
/// the legend beside the plot. At most [`PALETTE`]'s length of series (one colour each).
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
    let series = &series[..series.len().min(PALETTE.len())];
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
    let longest = series
        .iter()
        .map(|s| s.0.chars().count())
        .max()
        .unwrap_or(0) as u32;
    let legend_width = (50 + LEGEND_CHAR * longest).min(520);
    let root = SVGBackend::new(path, (SIZE.0 + legend_width, SIZE.1)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    let (plot_area, legend_area) = root.split_horizontally(SIZE.0);
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(title, ("sans-serif", title_font(title, SIZE.0)))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(low..high, 0.0..top)
        .map_err(|e| plot_error(path, e))?;
    let y_decimals = (-(top / 10.0).log10().floor()).clamp(0.0, 6.0) as usize;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc("fraction of values")
        .label_style(("sans-serif", TICK_FONT))
        .axis_desc_style(("sans-serif", AXIS_FONT))
        .y_label_formatter(&|v| format!("{v:.y_decimals$}"))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(|e| plot_error(path, e))?;
    let width = (high - low) / bins as f64;
    let share = width / series.len() as f64;
    for (s, values) in fractions.iter().enumerate() {
        let colour = PALETTE[s];
        chart
            .draw_series(values.iter().enumerate().map(|(i, &v)| {
                let x0 = low + width * i as f64 + share * s as f64;
                Rectangle::new([(x0, 0.0), (x0 + share, v)], colour.filled())
            }))
            .map_err(|e| plot_error(path, e))?;
    }
    let text = ("sans-serif", LEGEND_FONT)
        .into_font()
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for (i, (name, _)) in series.iter().enumerate() {
        let y = 60 + 24 * i as i32;
        legend_area
            .draw(&Rectangle::new(
                [(8, y - 6), (28, y + 6)],
                PALETTE[i].filled(),
            ))
            .map_err(|e| plot_error(path, e))?;
        legend_area
            .draw(&Text::new(name.clone(), (38, y), text.clone()))
            .map_err(|e| plot_error(path, e))?;
    }
    root.present().map_err(|e| plot_error(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(name: &str, points: &[(f64, f64)]) -> Series {
        Series {
            name: name.into(),
            points: points
                .iter()
                .map(|&(x, y)| (x, y, y - 0.02, y + 0.02))
                .collect(),
        }
    }

    fn pixels(svg: &str) -> resvg::tiny_skia::Pixmap {
        render_svg(svg, 2.0).unwrap()
    }

    /// Pixels of exactly each palette colour, in rows `rows` of the picture.
    fn colours_in(pixmap: &resvg::tiny_skia::Pixmap, rows: std::ops::Range<u32>) -> Vec<usize> {
        let width = pixmap.width();
        PALETTE
            .iter()
            .map(|c| {
                pixmap
                    .pixels()
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| rows.contains(&(*i as u32 / width)))
                    .filter(|(_, p)| (p.red(), p.green(), p.blue()) == (c.0, c.1, c.2))
                    .count()
            })
            .collect()
    }

    /// Rendered to pixels with and without its legend, a chart whose points sit in every
    /// corner (where legends used to go) differs only where the chart without a legend is
    /// blank: the legend covers no data point, line, axis or label.
    #[test]
    fn a_legend_covers_no_data_point() {
        let lines = [
            series("fault-free", &[(1e-4, 1.0), (1e-2, 1.0)]),
            series("stuck1 permanent", &[(1e-4, 0.0), (1e-2, 1.0)]),
            series(
                "flip transient-m at episode 900",
                &[(1e-4, 0.5), (1e-2, 0.0)],
            ),
        ];
        let axes = Axes {
            log_x: true,
            x_ticks: Some(vec![1e-4, 1e-3, 1e-2]),
            y_range: Some((0.0, 1.04)),
        };
        let draw = |legend| line_chart_svg("t", "x", "y", &lines, &axes, false, legend).unwrap();
        let (with, without) = (pixels(&draw(true)), pixels(&draw(false)));
        assert_eq!(
            (with.width(), with.height()),
            (without.width(), without.height())
        );
        let mut legend_pixels = 0;
        for (a, b) in with.pixels().iter().zip(without.pixels()) {
            if a != b {
                legend_pixels += 1;
                let blank = (b.red(), b.green(), b.blue()) == (255, 255, 255);
                assert!(blank, "the legend drew over the chart");
            }
        }
        assert!(
            legend_pixels > 500,
            "no legend drawn ({legend_pixels} pixels)"
        );
        // Each series in its own colour, every colour its own series'.
        let counts = colours_in(&with, 0..with.height());
        assert_eq!(counts.iter().filter(|&&n| n > 20).count(), 3, "{counts:?}");
    }

    /// Eleven series are more than the palette's nine colours: two panels of six and five,
    /// each series a colour of its own within its panel.
    #[test]
    fn more_series_than_colours_become_small_multiples() {
        let lines: Vec<Series> = (0..11)
            .map(|k| {
                series(
                    &format!("episode {}", 100 * k),
                    &[(0.0, k as f64), (1.0, k as f64 + 0.5)],
                )
            })
            .collect();
        assert_eq!(panels(11), [0..6, 6..11]);
        assert_eq!((panels(9).len(), panels(9)[0].clone()), (1, 0..9));
        let svg = line_chart_svg("t", "x", "y", &lines, &Axes::default(), false, true).unwrap();
        let image = pixels(&svg);
        let half = image.height() / 2;
        for (rows, expected) in [(0..half, 6), (half..image.height(), 5)] {
            let counts = colours_in(&image, rows);
            assert_eq!(
                counts.iter().filter(|&&n| n > 20).count(),
                expected,
                "{counts:?}"
            );
        }
    }

    /// A rate's colour bar spans 0 to 1: cells of 1.00 are the top colour, not the middle
    /// of a bar fitted to the data.
    #[test]
    fn a_rate_heatmap_colours_over_zero_to_one() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.svg");
        let values = vec![vec![Some(1.0), Some(1.0)], vec![Some(1.0), Some(1.0)]];
        let tips = vec![vec![None, None], vec![None, None]];
        let names = |n: &[&str]| n.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        heatmap(
            &path,
            "t",
            "x",
            "y",
            &names(&["a", "b"]),
            &names(&["1e-4", "1e-3"]),
            &values,
            &tips,
            ColourDomain::Rate,
        )
        .unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        assert!(
            svg.contains("\n1.00\n") && svg.contains("\n0.00\n") && svg.contains("\n0.25\n"),
            "{svg}"
        );
        let top = colour_of(1.0);
        let counts = pixels(&svg)
            .pixels()
            .iter()
            .filter(|p| (p.red(), p.green(), p.blue()) == (top.0, top.1, top.2))
            .count();
        assert!(counts > 10_000, "{counts} pixels of the top colour");
    }

    #[test]
    fn a_figure_renders_to_a_print_resolution_png() {
        let lines = [series("a", &[(0.0, 0.0), (1.0, 1.0)])];
        let svg = line_chart_svg("t", "x", "y", &lines, &Axes::default(), false, true).unwrap();
        let png = png_of_svg(&svg).unwrap();
        let decoded = resvg::tiny_skia::Pixmap::decode_png(&png).unwrap();
        let (width, _) = (decoded.width(), decoded.height());
        assert!(width >= (SIZE.0 as f32 * PNG_SCALE) as u32 - 1, "{width}");
    }

    #[test]
    fn labels_are_short() {
        assert_eq!(compact(0.007000000000000001), "0.007");
        assert_eq!(compact(0.0125), "0.0125");
        assert_eq!(compact(900.0), "900");
        assert_eq!(compact(0.5), "0.5");
        assert_eq!(compact(1e-6), "1e-6");
        assert_eq!(tick(1e-4, true), "1e-4");
        assert_eq!(tick(2.5e-3, true), "2.5e-3");
        assert_eq!(tick(0.0, true), "0");
        assert_eq!(tick_labels(&[1e-5, 1e-4, 1e-3]), ["1e-5", "1e-4", "1e-3"]);
        assert_eq!(tick_labels(&[0.001, 0.01]), ["0.001", "0.01"]);
        assert_eq!(decimals_for_step(0.25), 2);
        assert_eq!(decimals_for_step(0.5), 1);
        assert_eq!(decimals_for_step(50.0), 0);
        assert_eq!(nice_ceiling(44.32), 50.0);
        assert_eq!(nice_ceiling(0.9), 1.0);
        assert_eq!(nice_ceiling(3.1), 4.0);
        assert_eq!(nice_ceiling(200.0), 200.0);
        assert_eq!(title_font("short", 760), 20);
        assert!(title_font(&"x".repeat(90), 650) < 20);
        assert_eq!(compact(0.0), "0");
    }
}

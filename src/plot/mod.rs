//! PNG plots of a completed table, drawn with `plotters` on an RGB buffer, labelled with the
//! DejaVu Sans font shipped in `assets/fonts` (so no system font is needed) and encoded with
//! the `png` crate:
//!
//! - per lighting angle θi, the raw points and the completed surface: on the left log10 q over
//!   the projected viewing hemisphere (x = θr cos φr, y = θr sin φr; the retro side φr = 0 on
//!   the right, the specular side on the left, as in the lighting-plane panel) with the
//!   measured directions as dots and a colour bar in q; on the right the cut in the lighting
//!   plane, θr signed (negative on the specular side), completed curve and measured values;
//! - ρ(θi), the hemispherical reflectance of every incidence;
//! - the CIE r-table, r(tan γ) for several β.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;

pub mod hemisphere;

use crate::raw::Sample;
use crate::road::RTable;
use crate::table::BrdfTable;

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

/// Size of a θi slice plot.
pub const SLICE_SIZE: (u32, u32) = (1080, 450);
/// Width of the hemisphere map with its colour bar (the left part of a slice plot).
const MAP_WIDTH: u32 = 620;
/// Width of the colour bar, at the right of the map.
const BAR_WIDTH: u32 = 80;
/// Size of the ρ(θi) and r-table plots.
pub const CHART_SIZE: (u32, u32) = (700, 450);

/// What `plotters` says when it cannot draw on the RGB canvas.
pub type DrawError = DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>;

/// A plot that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlotError {
    /// `plotters` could not draw it.
    #[error("{what}: {source}")]
    Draw {
        /// Which plot.
        what: String,
        /// Why.
        source: DrawError,
    },
    /// The PNG encoder refused it.
    #[error("{what}: {source}")]
    Encode {
        /// Which plot.
        what: String,
        /// Why.
        source: png::EncodingError,
    },
    /// The output directory or a file could not be written.
    #[error("{}: {source}", path.display())]
    Write {
        /// The directory or file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, FONT)
            .unwrap_or_else(|_| panic!("the shipped font is a valid TrueType file"));
    });
}

/// Draws with `draw` on a `size` RGB canvas and returns the PNG bytes.
fn render(
    what: &str,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<(), DrawError>,
) -> Result<Vec<u8>, PlotError> {
    register_font();
    let drawn = |source| PlotError::Draw {
        what: what.to_string(),
        source,
    };
    let encoded = |source| PlotError::Encode {
        what: what.to_string(),
        source,
    };
    let mut rgb = vec![0u8; (size.0 * size.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        root.fill(&WHITE).map_err(drawn)?;
        draw(&root).map_err(drawn)?;
        root.present().map_err(drawn)?;
    }
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, size.0, size.1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(encoded)?;
        w.write_image_data(&rgb).map_err(encoded)?;
    }
    Ok(out)
}

/// The legend of a chart's labelled series, in the charts' common style.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font((FAMILY, 12))
        .draw()
}

/// A perceptually ordered colour ramp (dark blue → green → yellow) for t ∈ [0, 1].
fn ramp(t: f64) -> RGBColor {
    const STOPS: [(f64, [f64; 3]); 5] = [
        (0.0, [68.0, 1.0, 84.0]),
        (0.25, [59.0, 82.0, 139.0]),
        (0.5, [33.0, 145.0, 140.0]),
        (0.75, [94.0, 201.0, 98.0]),
        (1.0, [253.0, 231.0, 37.0]),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let k = STOPS.iter().position(|s| s.0 >= t).unwrap_or(4).max(1);
    let (a, b) = (STOPS[k - 1], STOPS[k]);
    let u = (t - a.0) / (b.0 - a.0);
    let c = |i: usize| (a.1[i] + u * (b.1[i] - a.1[i])).round() as u8;
    RGBColor(c(0), c(1), c(2))
}

/// [`ramp`] as RGB bytes, for pages that shade with the plots' colours.
pub fn ramp_rgb(t: f64) -> (u8, u8, u8) {
    let c = ramp(t);
    (c.0, c.1, c.2)
}

/// Tick positions (log10 q) for a log axis spanning `lo..hi` (log10 units): decades when it
/// spans several, 1-2-5 over one to three, every digit below — so that even a narrow range
/// gets at least three labelled ticks (plotters' own log axis gives one or none there).
pub fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = hi - lo;
    let mantissas: &[f64] = if span > 3.0 {
        &[1.0]
    } else if span > 1.0 {
        &[1.0, 2.0, 5.0]
    } else {
        &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]
    };
    let mut ticks = Vec::new();
    for decade in (lo.floor() as i32 - 1)..=(hi.ceil() as i32) {
        for m in mantissas {
            let t = (m * 10f64.powi(decade)).log10();
            if t >= lo - 1e-12 && t <= hi + 1e-12 {
                ticks.push(t);
            }
        }
    }
    if span > 3.0 && ticks.len() > 8 {
        // Many decades: every other one.
        let keep = ticks.len().div_ceil(8);
        ticks = ticks.into_iter().step_by(keep).collect();
    }
    if ticks.len() < 3 {
        // Narrower than a digit step: three ticks evenly placed, labelled to their precision.
        ticks = (0..3).map(|i| lo + span * (0.1 + 0.4 * i as f64)).collect();
    }
    ticks
}

/// A log10-q axis: linear in log10 q, with [`log_ticks`] as its key points (plotters' own
/// key-point wrapper cannot take a label formatter on f64 axes).
#[derive(Clone)]
struct LogAxis {
    inner: plotters::coord::types::RangedCoordf64,
    ticks: Vec<f64>,
}

impl LogAxis {
    fn new(lo: f64, hi: f64) -> LogAxis {
        LogAxis {
            inner: (lo..hi).into(),
            ticks: log_ticks(lo, hi),
        }
    }
}

impl Ranged for LogAxis {
    type FormatOption = plotters::coord::ranged1d::DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: plotters::coord::ranged1d::KeyPointHint>(&self, _: Hint) -> Vec<f64> {
        self.ticks.clone()
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }
}

/// The label of a log-axis tick at log10 value `t`: q to three significant digits, in its
/// shortest decimal form (`0.3`, not `0.30000000000000004`).
pub fn tick_label(t: f64) -> String {
    let q = 10f64.powf(t);
    let rounded: f64 = format!("{q:.2e}").parse().unwrap_or(q);
    if (1e-4..1e5).contains(&rounded) {
        format!("{rounded}")
    } else {
        format!("{rounded:e}")
    }
}

/// The corner for a legend box of `w` × `h` (fractions of the plot) that covers the fewest of
/// `points` (fractions of the plot, 0..1 from the lower left): the legend must not hide data.
pub fn legend_corner(points: &[(f64, f64)], w: f64, h: f64) -> SeriesLabelPosition {
    let corners = [
        (SeriesLabelPosition::UpperRight, 1.0 - w, 1.0 - h),
        (SeriesLabelPosition::UpperLeft, 0.0, 1.0 - h),
        (SeriesLabelPosition::LowerRight, 1.0 - w, 0.0),
        (SeriesLabelPosition::LowerLeft, 0.0, 0.0),
    ];
    let hidden = |x0: f64, y0: f64| {
        points
            .iter()
            .filter(|(x, y)| *x >= x0 && *x <= x0 + w && *y >= y0 && *y <= y0 + h)
            .count()
    };
    corners
        .into_iter()
        .min_by_key(|&(_, x0, y0)| hidden(x0, y0))
        .map(|c| c.0)
        .expect("four corners")
}

/// Line colours told apart at a glance (and by most colour-blind readers): blue, orange,
/// green, red, pink, black.
const LINE_COLOURS: [RGBColor; 6] = [
    RGBColor(0, 114, 178),
    RGBColor(230, 159, 0),
    RGBColor(0, 158, 115),
    RGBColor(200, 30, 30),
    RGBColor(204, 121, 167),
    RGBColor(0, 0, 0),
];

/// Positive range of `v` for a log axis, widened a little.
fn log_range(v: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = v
        .filter(|x| x.is_finite() && *x > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
    if !lo.is_finite() {
        return 1e-3..1.0;
    }
    let lo = lo.max(hi * 1e-6);
    (lo / 1.5)..(hi * 1.5)
}

/// Where a viewing direction lies on the hemisphere map: x = θr·cos φr, y = θr·sin φr, so
/// the retro side (φr = 0) has x > 0 and is drawn on the right, the specular side on the left,
/// as in the lighting-plane panel.
pub fn map_xy(phr: f64, tr: f64) -> (f64, f64) {
    let p = phr.to_radians();
    (tr * p.cos(), tr * p.sin())
}

/// The colour scale of a run's slice plots: log10 q from the lowest to the highest positive
/// value over every slice drawn (one scale, so the slices compare at a glance).
pub fn common_scale(table: &BrdfTable, tis: &[f64]) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for &ti in tis {
        for k in 0..=90 {
            for j in 0..=90 {
                let q = table.lookup(ti, j as f64 * 2.0, k as f64);
                if q > 0.0 && q.is_finite() {
                    lo = lo.min(q.log10());
                    hi = hi.max(q.log10());
                }
            }
        }
    }
    if !lo.is_finite() {
        return (-3.0, 0.0);
    }
    if hi - lo < 1e-6 {
        return (lo - 0.05, hi + 0.05);
    }
    (lo, hi)
}

/// How a slice is drawn: the log10-q colour scale (None: the slice's own) and the table's u
/// (for the contours).
#[derive(Default, Clone, Copy)]
pub struct SliceStyle<'a> {
    /// log10 q at the bottom and the top of the colour bar.
    pub scale: Option<(f64, f64)>,
    /// The table's u (ln q, k = 1).
    pub u: Option<&'a BrdfTable>,
}

/// The half-width of the retro cone the instrument cannot reach (the lab's limits).
const RETRO_MIN: f64 = 2.5;

/// The raw points and completed surface at lighting angle `ti` (PNG bytes), on the slice's own
/// colour scale.
pub fn slice_png(table: &BrdfTable, raw: &[Sample], ti: f64) -> Result<Vec<u8>, PlotError> {
    slice_png_with(table, raw, ti, SliceStyle::default())
}

/// The raw samples measured at lighting angle `ti`.
fn at_ti(raw: &[Sample], ti: f64) -> Vec<Sample> {
    raw.iter()
        .filter(|p| (p.ti - ti).abs() < 1e-6)
        .copied()
        .collect()
}

/// [`slice_png`] with a given colour scale and u contours.
pub fn slice_png_with(
    table: &BrdfTable,
    raw: &[Sample],
    ti: f64,
    style: SliceStyle,
) -> Result<Vec<u8>, PlotError> {
    let measured = at_ti(raw, ti);
    let (lo, hi) = style.scale.unwrap_or_else(|| common_scale(table, &[ti]));
    render(&format!("slice θi = {ti}"), SLICE_SIZE, |root| {
        let (left, right) = root.split_horizontally(MAP_WIDTH);
        let (map, bar) = left.split_horizontally(MAP_WIDTH - BAR_WIDTH);
        let span = (hi - lo).max(1e-12);
        let value = |phr: f64, tr: f64| table.lookup(ti, phr, tr);
        let scale = |q: f64| {
            if q > 0.0 {
                (q.log10() - lo) / span
            } else {
                0.0
            }
        };
        hemisphere::draw_map(
            root,
            &map,
            &hemisphere::MapSpec {
                caption: format!("θi = {ti}°: q over the viewing hemisphere"),
                ti,
                value: &value,
                scale: &scale,
                measured: &measured,
                u: style.u,
                retro_min: RETRO_MIN,
            },
        )?;
        hemisphere::draw_bar(
            &bar,
            "q (sr⁻¹)\nlog scale",
            (lo, hi),
            &log_ticks(lo, hi),
            &tick_label,
        )?;
        // Right: the lighting plane, θr negative on the specular side (φr = 180), log10 q on
        // a linear axis with our own ticks.
        let signed = |phr: f64, tr: f64| if phr > 90.0 { -tr } else { tr };
        let curve: Vec<(f64, f64)> = (-180..=180)
            .map(|i| {
                let t = i as f64 * 0.5;
                let phr = if t < 0.0 { 180.0 } else { 0.0 };
                (t, table.lookup(ti, phr, t.abs()))
            })
            .collect();
        let in_plane: Vec<(f64, f64)> = measured
            .iter()
            .filter(|p| p.phr == 0.0 || p.phr == 180.0)
            .map(|p| (signed(p.phr, p.tr), p.q))
            .collect();
        let yr = log_range(curve.iter().chain(&in_plane).map(|c| c.1));
        let (ylo, yhi) = (yr.start.log10(), yr.end.log10());
        let log_pts = |v: &[(f64, f64)]| -> Vec<(f64, f64)> {
            v.iter()
                .filter(|c| c.1 > 0.0)
                .map(|&(x, q)| (x, q.log10()))
                .collect()
        };
        let (curve, in_plane) = (log_pts(&curve), log_pts(&in_plane));
        let mut chart = ChartBuilder::on(&right)
            .caption(format!("θi = {ti}°: lighting plane"), (FAMILY, 18))
            .margin(12)
            .x_label_area_size(34)
            .y_label_area_size(60)
            .build_cartesian_2d(-90f64..90f64, LogAxis::new(ylo, yhi))?;
        chart
            .configure_mesh()
            .light_line_style(RGBColor(238, 238, 238))
            .x_desc("θr (°), specular side negative")
            .y_desc("q (sr⁻¹), log scale")
            .y_label_formatter(&|t| tick_label(*t))
            .label_style((FAMILY, 12))
            .draw()?;
        chart
            .draw_series(LineSeries::new(curve.iter().copied(), &BLUE))?
            .label("completed")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], BLUE));
        chart
            .draw_series(in_plane.iter().map(|&c| Circle::new(c, 3, RED.filled())))?
            .label("measured")
            .legend(|(x, y)| Circle::new((x + 8, y), 3, RED.filled()));
        let frac: Vec<(f64, f64)> = curve
            .iter()
            .chain(&in_plane)
            .map(|&(x, y)| ((x + 90.0) / 180.0, (y - ylo) / (yhi - ylo).max(1e-12)))
            .collect();
        draw_legend(&mut chart, legend_corner(&frac, 0.3, 0.2))?;
        Ok(())
    })
}

/// ρ(θi) of the table (PNG bytes).
pub fn rho_png(table: &BrdfTable) -> Result<Vec<u8>, PlotError> {
    let rho: Vec<(f64, f64)> = table.ti.iter().copied().zip(table.rho_all()).collect();
    let top = rho.iter().map(|r| r.1).fold(0.0, f64::max).max(1e-6) * 1.15;
    render("ρ(θi)", CHART_SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption("Hemispherical reflectance ρ(θi)", (FAMILY, 20))
            .margin(14)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0f64..90f64, 0f64..top)?;
        chart
            .configure_mesh()
            .x_desc("θi (°)")
            .y_desc("ρ")
            .label_style((FAMILY, 12))
            .draw()?;
        chart.draw_series(LineSeries::new(rho.iter().copied(), &BLUE))?;
        chart.draw_series(rho.iter().map(|&p| Circle::new(p, 2, BLUE.filled())))?;
        Ok(())
    })
}

/// One labelled line of a [`log_lines_png`] chart: points (x, log10 y), its colour, and
/// whether each point is marked too.
struct LogLine {
    label: String,
    colour: RGBColor,
    points: Vec<(f64, f64)>,
    dots: bool,
}

/// The frame of a [`log_lines_png`] chart: its name in errors, caption, x range (from 0) and
/// axis titles, the range of log10 y, and the share of the plot (width, height) its legend
/// needs.
struct LogChart<'a> {
    name: &'a str,
    caption: &'a str,
    x_top: f64,
    x_desc: &'a str,
    y_desc: &'a str,
    log_y: (f64, f64),
    legend: (f64, f64),
}

/// Labelled lines against a log y axis, the legend where the lines leave room (PNG bytes):
/// the r-table's and the active rounds' charts.
fn log_lines_png(c: &LogChart, lines: Vec<LogLine>) -> Result<Vec<u8>, PlotError> {
    let (ylo, yhi) = c.log_y;
    render(c.name, CHART_SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(c.caption, (FAMILY, 20))
            .margin(14)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..c.x_top, LogAxis::new(ylo, yhi))?;
        chart
            .configure_mesh()
            .light_line_style(RGBColor(238, 238, 238))
            .x_desc(c.x_desc)
            .y_desc(c.y_desc)
            .y_label_formatter(&|t| tick_label(*t))
            .label_style((FAMILY, 12))
            .draw()?;
        let mut all = Vec::new();
        for line in lines {
            let colour = line.colour;
            all.extend(
                line.points
                    .iter()
                    .map(|&(x, y)| (x / c.x_top, (y - ylo) / (yhi - ylo).max(1e-12))),
            );
            if line.dots {
                chart.draw_series(
                    line.points
                        .iter()
                        .map(|&p| Circle::new(p, 3, colour.filled())),
                )?;
            }
            chart
                .draw_series(LineSeries::new(line.points, colour))?
                .label(line.label)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], colour));
        }
        draw_legend(&mut chart, legend_corner(&all, c.legend.0, c.legend.1))?;
        Ok(())
    })
}

/// The r-table: r·10⁴ against tan γ for several β (PNG bytes).
pub fn rtable_png(t: &RTable) -> Result<Vec<u8>, PlotError> {
    let shown = [0.0, 10.0, 20.0, 45.0, 90.0, 180.0];
    let yr = log_range(t.r.iter().flatten().copied());
    let mut lines = Vec::new();
    for (n, &beta) in shown.iter().enumerate() {
        let Some(col) = t.beta.iter().position(|&b| b == beta) else {
            continue;
        };
        lines.push(LogLine {
            label: format!("β = {beta}°"),
            colour: LINE_COLOURS[n % LINE_COLOURS.len()],
            points: t
                .tan_gamma
                .iter()
                .zip(&t.r)
                .map(|(&x, row)| (x, row[col]))
                .filter(|p| p.1 > 0.0)
                .map(|(x, r)| (x, r.log10()))
                .collect(),
            dots: false,
        });
    }
    let chart = LogChart {
        name: "r-table",
        caption: "CIE r-table (observer at 1°)",
        x_top: 12.0,
        x_desc: "tan γ",
        y_desc: "r × 10⁴, log scale",
        log_y: (yr.start.log10(), yr.end.log10()),
        legend: (0.22, 0.4),
    };
    log_lines_png(&chart, lines)
}

/// An active run's targeted uncertainties (relative, k = 1, log scale) against the instrument
/// time spent, one series per quantity (its own colour, marker and width, the widest drawn
/// first so that a series on top of another leaves it showing as an outline), one point per
/// round; each quantity's target as a dashed line in its colour, the budget as a vertical line
/// (PNG bytes).
pub fn rounds_png(a: &crate::active::ActiveState) -> Result<Vec<u8>, PlotError> {
    use crate::active::Quantity;
    let rounds = &a.rounds;
    let x_top = rounds
        .iter()
        .map(|r| r.instrument_secs / 3600.0)
        .fold(a.hours, f64::max)
        .max(1e-3)
        * 1.08;
    let targets: Vec<(usize, f64)> = Quantity::ALL
        .iter()
        .enumerate()
        .filter_map(|(n, &q)| a.targets.of(q).map(|t| (n, 100.0 * t)))
        .collect();
    let values = rounds
        .iter()
        .flat_map(|r| Quantity::ALL.map(|q| 100.0 * r.u.get(q)))
        .chain(targets.iter().map(|t| t.1))
        .filter(|v| v.is_finite() && *v > 0.0);
    let yr = log_range(values);
    let (ylo, yhi) = (yr.start.log10(), yr.end.log10());
    let n = Quantity::ALL.len();
    render("rounds", CHART_SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption("Targeted uncertainties after each round", (FAMILY, 20))
            .margin(14)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..x_top, LogAxis::new(ylo, yhi))?;
        chart
            .configure_mesh()
            .light_line_style(RGBColor(238, 238, 238))
            .x_desc("instrument time (h)")
            .y_desc("relative standard uncertainty (%), log scale")
            .y_label_formatter(&|t| tick_label(*t))
            .label_style((FAMILY, 12))
            .draw()?;
        let mut all = Vec::new();
        for (k, q) in Quantity::ALL.into_iter().enumerate() {
            let colour = LINE_COLOURS[k % LINE_COLOURS.len()];
            let width = (2 * (n - k)) as u32; // widest first
            let pts: Vec<(f64, f64)> = rounds
                .iter()
                .map(|r| (r.instrument_secs / 3600.0, 100.0 * r.u.get(q)))
                .filter(|p| p.1.is_finite() && p.1 > 0.0)
                .map(|(x, v)| (x, v.log10()))
                .collect();
            all.extend(
                pts.iter()
                    .map(|&(x, y)| (x / x_top, (y - ylo) / (yhi - ylo).max(1e-12))),
            );
            let style = ShapeStyle::from(&colour).stroke_width(width);
            chart
                .draw_series(LineSeries::new(pts.clone(), style))?
                .label(q.label())
                .legend(move |(x, y)| {
                    PathElement::new(
                        [(x, y), (x + 16, y)],
                        ShapeStyle::from(&colour).stroke_width(3),
                    )
                });
            let size = 3 + (n - k) as i32;
            match k % 4 {
                0 => {
                    chart.draw_series(pts.iter().map(|&p| Circle::new(p, size, colour.filled())))?
                }
                1 => chart.draw_series(
                    pts.iter()
                        .map(|&p| TriangleMarker::new(p, size + 1, colour.filled())),
                )?,
                2 => chart.draw_series(
                    pts.iter()
                        .map(|&p| Cross::new(p, size, colour.stroke_width(2))),
                )?,
                _ => chart.draw_series(
                    pts.iter()
                        .map(|&p| Circle::new(p, size, colour.stroke_width(2))),
                )?,
            };
        }
        for &(k, t) in &targets {
            let colour = LINE_COLOURS[k % LINE_COLOURS.len()];
            chart.draw_series(DashedLineSeries::new(
                [(0.0, t.log10()), (x_top, t.log10())],
                8,
                5,
                colour.stroke_width(2),
            ))?;
            chart.draw_series(std::iter::once(Text::new(
                format!("target {}", Quantity::ALL[k].label()),
                (x_top * 0.01, t.log10()),
                (FAMILY, 11).into_font().color(&colour),
            )))?;
        }
        chart.draw_series(std::iter::once(PathElement::new(
            [(a.hours, ylo), (a.hours, yhi)],
            BLACK.stroke_width(2),
        )))?;
        // Left of the line, which may stand at the right edge.
        chart.draw_series(std::iter::once(Text::new(
            format!("budget {} h ", a.hours),
            (a.hours, yhi),
            (FAMILY, 12)
                .into_font()
                .color(&BLACK)
                .pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Right,
                    plotters::style::text_anchor::VPos::Top,
                )),
        )))?;
        draw_legend(&mut chart, legend_corner(&all, 0.25, 0.3))?;
        Ok(())
    })
}

/// The relative uncertainty e^u − 1 of the table over the hemisphere at `ti`, linear from 0 to
/// `top` (a fraction; one top for all slices of a run), with the measured directions and the
/// retro hole (PNG bytes).
pub fn uncertainty_png(
    u: &BrdfTable,
    raw: &[Sample],
    ti: f64,
    top: f64,
) -> Result<Vec<u8>, PlotError> {
    let measured = at_ti(raw, ti);
    let top = top.max(1e-3);
    render(&format!("u θi = {ti}"), (MAP_WIDTH, SLICE_SIZE.1), |root| {
        let (map, bar) = root.split_horizontally(MAP_WIDTH - BAR_WIDTH);
        let value = |phr: f64, tr: f64| u.lookup(ti, phr, tr).exp_m1();
        let scale = |v: f64| v / top;
        hemisphere::draw_map(
            root,
            &map,
            &hemisphere::MapSpec {
                caption: format!("θi = {ti}°: relative u of q (k = 1)"),
                ti,
                value: &value,
                scale: &scale,
                measured: &measured,
                u: None,
                retro_min: RETRO_MIN,
            },
        )?;
        let step = [0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5]
            .into_iter()
            .find(|s| top / s <= 6.0)
            .unwrap_or(1.0);
        let ticks: Vec<f64> = (0..=((top / step) as usize))
            .map(|i| i as f64 * step)
            .collect();
        hemisphere::draw_bar(&bar, "u (%)\nlinear", (0.0, top), &ticks, &|v| {
            format!("{:.0}", 100.0 * v)
        })?;
        Ok(())
    })
}

/// The lighting angles worth a slice plot: the raw data's own θi, or every 10° without raw.
fn slice_angles(table: &BrdfTable, raw: &[Sample]) -> Vec<f64> {
    let mut v: Vec<f64> = if raw.is_empty() {
        table
            .ti
            .iter()
            .copied()
            .filter(|t| (t % 10.0).abs() < 1e-9)
            .collect()
    } else {
        raw.iter().map(|p| p.ti).collect()
    };
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// Writes every plot into `dir` (created if needed): `slice-ti-<θi>.png` per lighting angle,
/// `rho.png`, `rtable.png`. Returns the files written.
pub fn write_all(dir: &Path, table: &BrdfTable, raw: &[Sample]) -> Result<Vec<PathBuf>, PlotError> {
    write_all_with(dir, table, None, raw)
}

/// [`write_all`], the slices on one colour scale and, with the table's u, its contours on the
/// slices and a `u-ti-<θi>.png` map per lighting angle (one scale too).
pub fn write_all_with(
    dir: &Path,
    table: &BrdfTable,
    u: Option<&BrdfTable>,
    raw: &[Sample],
) -> Result<Vec<PathBuf>, PlotError> {
    std::fs::create_dir_all(dir).map_err(|source| PlotError::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    let tis = slice_angles(table, raw);
    let style = SliceStyle {
        scale: Some(common_scale(table, &tis)),
        u,
    };
    let mut jobs: Vec<(PathBuf, Vec<u8>)> = Vec::new();
    for &ti in &tis {
        jobs.push((
            dir.join(format!("slice-ti-{ti}.png")),
            slice_png_with(table, raw, ti, style)?,
        ));
    }
    if let Some(u) = u {
        // The top of the u scale: the 99th percentile of the slices' cells (a few extreme
        // cells at grazing would squash the rest into one colour), from 5 % to 100 %.
        let all: Vec<f64> = tis
            .iter()
            .flat_map(|&ti| {
                (0..=45).flat_map(move |k| {
                    (0..=45).map(move |j| u.lookup(ti, j as f64 * 4.0, k as f64 * 2.0).exp_m1())
                })
            })
            .filter(|v| v.is_finite())
            .collect();
        // The colour scale's top: the value at rank ⌊n·0.99⌋ of the sorted values.
        let top = if all.is_empty() {
            0.1
        } else {
            crate::quantile::values_at_ranks(&all, &[all.len() * 99 / 100])[0]
        }
        .clamp(0.05, 1.0);
        for &ti in &tis {
            jobs.push((
                dir.join(format!("u-ti-{ti}.png")),
                uncertainty_png(u, raw, ti, top)?,
            ));
        }
    }
    jobs.push((dir.join("rho.png"), rho_png(table)?));
    let rt = RTable::of(&|a, b, c| table.lookup(a, b, c));
    jobs.push((dir.join("rtable.png"), rtable_png(&rt)?));
    let mut written = Vec::new();
    for (path, bytes) in jobs {
        crate::atomic::write_fast(&path, &bytes).map_err(|source| PlotError::Write {
            path: path.clone(),
            source,
        })?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
        let d = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut r = d.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size().unwrap()];
        let info = r.next_frame(&mut buf).unwrap();
        (info.width, info.height, buf)
    }

    fn lambert_like() -> (BrdfTable, Vec<Sample>) {
        let axis = |n: usize, step: f64| (0..n).map(|i| i as f64 * step).collect::<Vec<_>>();
        let mut t = BrdfTable::zeros(axis(10, 10.0), axis(19, 10.0), axis(19, 5.0));
        for ((i, j, k), v) in t.q.indexed_iter_mut() {
            // A specular bump on a diffuse floor, so colours and curves vary.
            let _ = j;
            *v = 0.02 + 0.1 * (-((i as f64 * 10.0 - k as f64 * 5.0) / 15.0).powi(2)).exp();
        }
        let raw = (0..19)
            .map(|k| Sample {
                ti: 40.0,
                phr: 180.0,
                tr: k as f64 * 5.0,
                q: 0.05,
            })
            .collect();
        (t, raw)
    }

    #[test]
    fn every_plot_decodes_with_its_size_and_is_not_blank() {
        let (t, raw) = lambert_like();
        let rt = RTable::of(&|a, b, c| t.lookup(a, b, c));
        let rounds: Vec<crate::active::RoundRecord> = (1..=3)
            .map(|r| crate::active::RoundRecord {
                round: r,
                points: 100,
                measured: 100 * r,
                instrument_secs: 1000.0 * r as f64,
                compute_secs: 0.1,
                u: crate::active::Uncertainties {
                    rl30m: 0.3 / r as f64,
                    q0: 0.01,
                    s1: 0.02,
                    retro: 0.05,
                    table: 0.008,
                },
            })
            .collect();
        for (bytes, size) in [
            (slice_png(&t, &raw, 40.0).unwrap(), SLICE_SIZE),
            (rho_png(&t).unwrap(), CHART_SIZE),
            (rtable_png(&rt).unwrap(), CHART_SIZE),
            (
                rounds_png(&crate::active::ActiveState {
                    hours: 4.0,
                    targets: crate::active::Targets {
                        rl30m: Some(0.1),
                        ..Default::default()
                    },
                    round: 3,
                    planned_secs: 3000.0,
                    rounds,
                    stop: None,
                })
                .unwrap(),
                CHART_SIZE,
            ),
        ] {
            let (w, h, px) = decode(&bytes);
            assert_eq!((w, h), size);
            let distinct: std::collections::BTreeSet<&[u8]> = px.chunks(3).collect();
            assert!(distinct.len() > 20, "only {} colours", distinct.len());
        }
    }

    #[test]
    fn the_retro_side_is_drawn_on_the_right_of_the_map() {
        // Bright only near retroreflection at θi = 40 (φr ≤ 20, θr 35..55), dark elsewhere.
        let axis = |n: usize, step: f64| (0..n).map(|i| i as f64 * step).collect::<Vec<_>>();
        let mut t = BrdfTable::zeros(axis(10, 10.0), axis(19, 10.0), axis(19, 5.0));
        for ((_, j, k), v) in t.q.indexed_iter_mut() {
            *v = if j <= 2 && (7..=11).contains(&k) {
                1.0
            } else {
                0.01
            };
        }
        let (w, _, px) = decode(&slice_png(&t, &[], 40.0).unwrap());
        let colour = |c: RGBColor| [c.0, c.1, c.2];
        let (bright, dark) = (colour(ramp(1.0)), colour(ramp(0.0)));
        // Columns of the map (left of the colour bar) holding each colour.
        let columns = |want: [u8; 3]| -> Vec<u32> {
            px.chunks(3)
                .enumerate()
                .map(|(i, c)| (i as u32 % w, c))
                .filter(|(x, c)| *x < MAP_WIDTH - BAR_WIDTH && **c == want)
                .map(|(x, _)| x)
                .collect()
        };
        let (b, d) = (columns(bright), columns(dark));
        assert!(!b.is_empty() && !d.is_empty());
        let centre = (d.iter().min().unwrap() + d.iter().max().unwrap()) as f64 / 2.0;
        let mean = b.iter().map(|&x| x as f64).sum::<f64>() / b.len() as f64;
        assert!(
            mean > centre + 50.0,
            "retro spot at x = {mean}, map centre {centre}"
        );
        // And the coordinates say the same: φr = 0 at positive x, φr = 180 at negative x.
        assert!(map_xy(0.0, 45.0).0 > 0.0 && map_xy(180.0, 45.0).0 < 0.0);
    }

    #[test]
    fn the_hemisphere_is_drawn_to_equal_aspect_and_smoothly() {
        // The painted half disk (the ramp's colours, left of the bar) is twice as wide as high
        // — rings of constant θr are circles — and has many colours (no 2° cells).
        let (t, raw) = lambert_like();
        let (w, _, px) = decode(&slice_png(&t, &raw, 40.0).unwrap());
        let (mut x0, mut x1, mut y0, mut y1) = (u32::MAX, 0, u32::MAX, 0);
        let mut colours = std::collections::BTreeSet::new();
        for (i, c) in px.chunks(3).enumerate() {
            let (x, y) = (i as u32 % w, i as u32 / w);
            // The ramp's colours: blue above red, not grey (axes, text, white).
            let ramp_like = c[2] as i32 - c[0] as i32 > 20 || (c[1] > 150 && c[2] < 120);
            if x < MAP_WIDTH - BAR_WIDTH && ramp_like {
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
                colours.insert([c[0], c[1], c[2]]);
            }
        }
        let (dx, dy) = ((x1 - x0 + 1) as f64, (y1 - y0 + 1) as f64);
        assert!((dx / dy - 2.0).abs() < 0.04, "{dx} × {dy} px");
        assert!(colours.len() > 100, "{} colours", colours.len());
    }

    #[test]
    fn log_axes_get_at_least_three_short_labels() {
        // A flat dry-run slice, a fixture slice, several decades, a hair-thin range.
        for (lo, hi) in [
            (0.031f64, 0.075f64),
            (0.02, 0.15),
            (0.3, 0.45),
            (1e-4, 3e2),
            (0.0501, 0.0502),
        ] {
            let (a, b) = (lo.log10(), hi.log10());
            let ticks = log_ticks(a, b);
            assert!(ticks.len() >= 3, "{lo}..{hi}: {ticks:?}");
            assert!(ticks.iter().all(|t| *t >= a - 1e-9 && *t <= b + 1e-9));
            for t in &ticks {
                let l = tick_label(*t);
                let digits = l.chars().filter(|c| c.is_ascii_digit()).count();
                assert!(
                    digits <= 6 && !l.contains("0000000"),
                    "{lo}..{hi}: label {l}"
                );
                let v: f64 = l.parse().unwrap();
                assert!((v.log10() - t).abs() < 0.01, "label {l} for 10^{t}");
            }
        }
        assert_eq!(tick_label(0.3f64.log10()), "0.3");
    }

    #[test]
    fn the_legend_goes_where_the_data_is_not() {
        let upper_right: Vec<(f64, f64)> = (0..50).map(|i| (0.8 + i as f64 * 0.004, 0.9)).collect();
        assert_ne!(
            std::mem::discriminant(&legend_corner(&upper_right, 0.3, 0.2)),
            std::mem::discriminant(&SeriesLabelPosition::UpperRight)
        );
        // A peak in the middle and data along the top corners: a lower corner is free.
        let mut pts: Vec<(f64, f64)> = (0..=100).map(|i| (i as f64 / 100.0, 0.95)).collect();
        pts.push((0.5, 0.5));
        let c = legend_corner(&pts, 0.3, 0.2);
        assert!(matches!(
            c,
            SeriesLabelPosition::LowerLeft | SeriesLabelPosition::LowerRight
        ));
    }

    #[test]
    fn rtable_line_colours_are_far_apart() {
        let dist = |a: &RGBColor, b: &RGBColor| {
            [(a.0, b.0), (a.1, b.1), (a.2, b.2)]
                .iter()
                .map(|&(x, y)| (x as f64 - y as f64).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        for (a, ca) in LINE_COLOURS.iter().enumerate() {
            for cb in &LINE_COLOURS[a + 1..] {
                assert!(dist(ca, cb) > 70.0, "{ca:?} vs {cb:?}");
            }
        }
        // β = 0 and β = 180, the first and last curves, the most different of all.
        assert!(dist(&LINE_COLOURS[0], &LINE_COLOURS[5]) > 150.0);
    }

    #[test]
    fn write_all_writes_the_files() {
        let (t, raw) = lambert_like();
        let d = tempfile::tempdir().unwrap();
        let files = write_all(&d.path().join("plots"), &t, &raw).unwrap();
        let names: Vec<String> = files
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["slice-ti-40.png", "rho.png", "rtable.png"]);
        for f in files {
            decode(&std::fs::read(f).unwrap());
        }
    }
}

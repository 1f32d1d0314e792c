//! PNG plots of a completed table, drawn with `plotters` on an RGB buffer, labelled with the
//! DejaVu Sans font shipped in `assets/fonts` (so no system font is needed) and encoded with
//! the `png` crate:
//!
//! - per lighting angle θi, the raw points and the completed surface: on the left log10 q over
//!   the projected viewing hemisphere (x = θr cos φr, y = θr sin φr; the retro side φr = 0 on
//!   the right, the specular side on the left) with the measured directions as dots; on the
//!   right the cut in the lighting plane, θr signed (negative on the specular side), completed
//!   curve and measured values;
//! - ρ(θi), the hemispherical reflectance of every incidence;
//! - the CIE r-table, r(tan γ) for several β.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::raw::Sample;
use crate::road::RTable;
use crate::table::BrdfTable;

const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

/// Size of a θi slice plot.
pub const SLICE_SIZE: (u32, u32) = (1000, 450);
/// Size of the ρ(θi) and r-table plots.
pub const CHART_SIZE: (u32, u32) = (700, 450);

/// A plot that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("{what}: {message}")]
pub struct PlotError {
    /// Which plot or file.
    pub what: String,
    /// Why.
    pub message: String,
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
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>) -> Result<(), String>,
) -> Result<Vec<u8>, PlotError> {
    register_font();
    let err = |message: String| PlotError {
        what: what.to_string(),
        message,
    };
    let mut rgb = vec![0u8; (size.0 * size.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        draw(&root).map_err(&err)?;
        root.present().map_err(|e| err(e.to_string()))?;
    }
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, size.0, size.1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|e| err(e.to_string()))?;
        w.write_image_data(&rgb).map_err(|e| err(e.to_string()))?;
    }
    Ok(out)
}

fn s<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// The legend of a chart's labelled series, in the charts' common style.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font((FAMILY, 12))
        .draw()
        .map_err(s)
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

/// The raw points and completed surface at lighting angle `ti` (PNG bytes).
pub fn slice_png(table: &BrdfTable, raw: &[Sample], ti: f64) -> Result<Vec<u8>, PlotError> {
    let measured: Vec<&Sample> = raw.iter().filter(|p| (p.ti - ti).abs() < 1e-6).collect();
    render(&format!("slice θi = {ti}"), SLICE_SIZE, |root| {
        let (left, right) = root.split_horizontally(SLICE_SIZE.0 / 2);
        // Left: log10 q on the projected half disk.
        let step = 1.5;
        let n = (90.0 / step) as i32;
        let mut cells = Vec::new();
        for ix in -n..n {
            for iy in 0..n {
                let (x, y) = ((ix as f64 + 0.5) * step, (iy as f64 + 0.5) * step);
                let tr = x.hypot(y);
                if tr > 90.0 {
                    continue;
                }
                let phr = y.atan2(x).to_degrees();
                cells.push((x, y, table.lookup(ti, phr, tr)));
            }
        }
        let logs: Vec<f64> = cells
            .iter()
            .filter(|c| c.2 > 0.0)
            .map(|c| c.2.log10())
            .collect();
        let (lo, hi) = logs
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let span = (hi - lo).max(1e-9);
        let mut chart = ChartBuilder::on(&left)
            .caption(
                format!("θi = {ti}°: log10 q, {lo:.2} … {hi:.2}"),
                (FAMILY, 18),
            )
            .margin(12)
            .x_label_area_size(34)
            .y_label_area_size(40)
            .build_cartesian_2d(90f64..-90f64, 0f64..90f64)
            .map_err(s)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("θr·cos φr (°)   ← specular side | retro side →")
            .y_desc("θr·sin φr (°)")
            .label_style((FAMILY, 12))
            .draw()
            .map_err(s)?;
        let h = step / 2.0;
        chart
            .draw_series(cells.iter().map(|&(x, y, q)| {
                let t = if q > 0.0 {
                    (q.log10() - lo) / span
                } else {
                    0.0
                };
                Rectangle::new([(x - h, y - h), (x + h, y + h)], ramp(t).filled())
            }))
            .map_err(s)?;
        chart
            .draw_series(measured.iter().map(|p| {
                let (x, y) = (
                    p.tr * p.phr.to_radians().cos(),
                    p.tr * p.phr.to_radians().sin(),
                );
                Circle::new((x, y), 2, BLACK.filled())
            }))
            .map_err(s)?;
        // Right: the lighting plane, θr negative on the specular side (φr = 180).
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
        let mut chart = ChartBuilder::on(&right)
            .caption(format!("θi = {ti}°: lighting plane"), (FAMILY, 18))
            .margin(12)
            .x_label_area_size(34)
            .y_label_area_size(60)
            .build_cartesian_2d(-90f64..90f64, yr.log_scale())
            .map_err(s)?;
        chart
            .configure_mesh()
            .x_desc("θr (°), specular side negative")
            .y_desc("q (sr⁻¹)")
            .label_style((FAMILY, 12))
            .draw()
            .map_err(s)?;
        chart
            .draw_series(LineSeries::new(
                curve.into_iter().filter(|c| c.1 > 0.0),
                &BLUE,
            ))
            .map_err(s)?
            .label("completed")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], BLUE));
        chart
            .draw_series(
                in_plane
                    .iter()
                    .filter(|c| c.1 > 0.0)
                    .map(|&c| Circle::new(c, 3, RED.filled())),
            )
            .map_err(s)?
            .label("measured")
            .legend(|(x, y)| Circle::new((x + 8, y), 3, RED.filled()));
        draw_legend(&mut chart)?;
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
            .build_cartesian_2d(0f64..90f64, 0f64..top)
            .map_err(s)?;
        chart
            .configure_mesh()
            .x_desc("θi (°)")
            .y_desc("ρ")
            .label_style((FAMILY, 12))
            .draw()
            .map_err(s)?;
        chart
            .draw_series(LineSeries::new(rho.iter().copied(), &BLUE))
            .map_err(s)?;
        chart
            .draw_series(rho.iter().map(|&p| Circle::new(p, 2, BLUE.filled())))
            .map_err(s)?;
        Ok(())
    })
}

/// The r-table: r·10⁴ against tan γ for several β (PNG bytes).
pub fn rtable_png(t: &RTable) -> Result<Vec<u8>, PlotError> {
    let shown = [0.0, 10.0, 20.0, 45.0, 90.0, 180.0];
    let yr = log_range(t.r.iter().flatten().copied());
    render("r-table", CHART_SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption("CIE r-table (observer at 1°)", (FAMILY, 20))
            .margin(14)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..12f64, yr.log_scale())
            .map_err(s)?;
        chart
            .configure_mesh()
            .x_desc("tan γ")
            .y_desc("r × 10⁴")
            .label_style((FAMILY, 12))
            .draw()
            .map_err(s)?;
        for (n, &beta) in shown.iter().enumerate() {
            let Some(col) = t.beta.iter().position(|&b| b == beta) else {
                continue;
            };
            let colour = Palette99::pick(n).to_rgba();
            let pts: Vec<(f64, f64)> = t
                .tan_gamma
                .iter()
                .zip(&t.r)
                .map(|(&x, row)| (x, row[col]))
                .filter(|p| p.1 > 0.0)
                .collect();
            chart
                .draw_series(LineSeries::new(pts, colour))
                .map_err(s)?
                .label(format!("β = {beta}°"))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], colour));
        }
        draw_legend(&mut chart)?;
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
    std::fs::create_dir_all(dir).map_err(|e| PlotError {
        what: dir.display().to_string(),
        message: e.to_string(),
    })?;
    let mut jobs: Vec<(PathBuf, Vec<u8>)> = Vec::new();
    for ti in slice_angles(table, raw) {
        jobs.push((
            dir.join(format!("slice-ti-{ti}.png")),
            slice_png(table, raw, ti)?,
        ));
    }
    jobs.push((dir.join("rho.png"), rho_png(table)?));
    let rt = RTable::of(&|a, b, c| table.lookup(a, b, c));
    jobs.push((dir.join("rtable.png"), rtable_png(&rt)?));
    let mut written = Vec::new();
    for (path, bytes) in jobs {
        crate::atomic::write_fast(&path, &bytes).map_err(|e| PlotError {
            what: path.display().to_string(),
            message: e.to_string(),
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
        for (bytes, size) in [
            (slice_png(&t, &raw, 40.0).unwrap(), SLICE_SIZE),
            (rho_png(&t).unwrap(), CHART_SIZE),
            (rtable_png(&rt).unwrap(), CHART_SIZE),
        ] {
            let (w, h, px) = decode(&bytes);
            assert_eq!((w, h), size);
            let distinct: std::collections::BTreeSet<&[u8]> = px.chunks(3).collect();
            assert!(distinct.len() > 20, "only {} colours", distinct.len());
        }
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

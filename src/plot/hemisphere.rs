//! The projected viewing hemisphere of one lighting angle, drawn pixel by pixel from the table.
//!
//! Projection: x = θr·cos φr, y = θr·sin φr (degrees; azimuthal equidistant about the normal),
//! the retro side φr = 0 on the right. The plot area is made exactly twice as wide as high in
//! pixels, so one degree is as long across as up and the rings of constant θr (drawn at 30°,
//! 60°, 90°) are circles. Every pixel's colour is the table's trilinear lookup at the pixel
//! centre's direction — no cells — on a colour scale given by the caller (one scale for all the
//! slices of a run). Overlays:
//! - the retro hole: the cone of `retro_min` degrees about retroreflection (θr = θi, φr = 0)
//!   that the instrument cannot reach, a red outline;
//! - extrapolated zones: pixels farther than [`FAR_DEG`] from every measured direction of the
//!   slice (on the map), stippled white — there the values are the completion's, not data's;
//! - u: contour lines where the relative standard uncertainty e^u − 1 crosses 10 % and 30 %.
//!
//! Limits: "far from data" is measured on the map (degrees of θr·(cos, sin) φr), not as an
//! angle on the sphere; near the normal the two agree, at grazing the map stretches φr.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{ramp, DrawError, FAMILY};
use crate::raw::Sample;
use crate::table::BrdfTable;

/// A pixel farther than this from every measured direction (map degrees) is "extrapolated".
pub const FAR_DEG: f64 = 10.0;
/// Relative u levels drawn as contours.
pub const U_LEVELS: [f64; 2] = [0.10, 0.30];

/// What a map shows.
pub struct MapSpec<'a> {
    /// Caption.
    pub caption: String,
    /// The lighting angle.
    pub ti: f64,
    /// The value at (φr, θr), and its position on the colour scale (0..1).
    pub value: &'a dyn Fn(f64, f64) -> f64,
    /// Maps a value to 0..1 on the colour ramp.
    pub scale: &'a dyn Fn(f64) -> f64,
    /// Measured directions of this slice (drawn as dots; the extrapolated zones from them).
    pub measured: &'a [Sample],
    /// The table's u, for the contours (none: not drawn).
    pub u: Option<&'a BrdfTable>,
    /// Half-width of the retro hole (degrees), 0 for none.
    pub retro_min: f64,
}

/// Draws the map of `spec` into `area` (on the canvas `root`, whose pixels it paints).
pub fn draw_map<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    area: &DrawingArea<DB, Shift>,
    spec: &MapSpec,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let sub = area.titled(&spec.caption, (FAMILY, 17))?;
    let (w, h) = sub.dim_in_pixel();
    let (xl, yl, m) = (34i32, 40i32, 8i32);
    let avail_w = w as i32 - yl - 2 * m;
    let avail_h = h as i32 - xl - 2 * m - 28; // 28: the overlays' key below the axis
    let plot_w = avail_w.min(2 * avail_h).max(20);
    let plot_h = plot_w / 2;
    let plot_w = 2 * plot_h;
    let (ex, ey) = (avail_w - plot_w, avail_h - plot_h);
    let mut chart = ChartBuilder::on(&sub)
        .margin_left((m + ex / 2) as u32)
        .margin_right((m + ex - ex / 2) as u32)
        .margin_top((m + ey / 2) as u32)
        .margin_bottom((m + ey - ey / 2 + 28) as u32)
        .x_label_area_size(xl as u32)
        .y_label_area_size(yl as u32)
        .build_cartesian_2d(-90f64..90f64, 0f64..90f64)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("θr·cos φr (°)   ← specular | retro →")
        .y_desc("θr·sin φr (°)")
        .label_style((FAMILY, 11))
        .draw()?;
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    let (pw, ph) = ((xr.end - xr.start) as f64, (yr.end - yr.start) as f64);
    let at = |px: i32, py: i32| {
        let x = -90.0 + (px - xr.start) as f64 / pw * 180.0 + 90.0 / pw;
        let y = 90.0 - (py - yr.start) as f64 / ph * 90.0 - 45.0 / ph;
        (x, y)
    };
    let dirs: Vec<(f64, f64)> = spec
        .measured
        .iter()
        .map(|p| super::map_xy(p.phr, p.tr))
        .collect();
    let band = |phr: f64, tr: f64| {
        spec.u.map(|u| {
            let rel = u.lookup(spec.ti, phr, tr).exp_m1();
            U_LEVELS.iter().filter(|&&l| rel >= l).count()
        })
    };
    // "Far from data" on a 1° grid of the map (then looked up per pixel): the test against
    // every measured direction per pixel cost seconds per run in unoptimised builds.
    let far_grid: Vec<bool> = (0..=90)
        .flat_map(|iy| (-90..=90).map(move |ix| (ix as f64, iy as f64)))
        .map(|(gx, gy)| {
            !dirs.is_empty()
                && dirs
                    .iter()
                    .all(|&(dx, dy)| (dx - gx).hypot(dy - gy) > FAR_DEG)
        })
        .collect();
    let far_at = |x: f64, y: f64| {
        let (ix, iy) = ((x.round() + 90.0) as usize, y.round() as usize);
        far_grid[iy.min(90) * 181 + ix.min(180)]
    };
    // Row by row, keeping the previous row's u bands for the contours.
    let width = (xr.end - xr.start) as usize;
    let mut above: Vec<Option<usize>> = vec![None; width];
    for py in yr.clone() {
        let mut left: Option<usize> = None;
        for (i, px) in xr.clone().enumerate() {
            let (x, y) = at(px, py);
            let tr = x.hypot(y);
            if tr > 90.0 {
                above[i] = None;
                left = None;
                continue;
            }
            let phr = y.atan2(x).to_degrees().clamp(0.0, 180.0);
            let mut c = ramp((spec.scale)((spec.value)(phr, tr)));
            let b = band(phr, tr);
            let far = far_at(x, y);
            if far && (px + py) % 5 == 0 {
                c = WHITE;
            }
            if b.is_some()
                && ((left.is_some() && left != b) || (above[i].is_some() && above[i] != b))
            {
                c = WHITE;
            }
            root.draw_pixel((px, py), &c)?;
            above[i] = b;
            left = b;
        }
    }
    let ring = |r: f64| {
        (0..=90).map(move |k| {
            let a = (k as f64 * 2.0).to_radians();
            (r * a.cos(), r * a.sin())
        })
    };
    for r in [30.0, 60.0, 90.0] {
        chart.draw_series(std::iter::once(PathElement::new(
            ring(r).collect::<Vec<_>>(),
            BLACK.mix(0.35),
        )))?;
    }
    chart.draw_series(dirs.iter().map(|&p| Circle::new(p, 2, BLACK.filled())))?;
    if spec.retro_min > 0.0 {
        let r = spec.retro_min;
        let hole: Vec<(f64, f64)> = (0..=36)
            .map(|k| {
                let a = (k as f64 * 5.0).to_radians();
                (spec.ti + r * a.cos(), r * a.sin())
            })
            .collect();
        chart.draw_series(std::iter::once(PathElement::new(
            hole,
            ShapeStyle::from(&RED).stroke_width(2),
        )))?;
    }
    // The key to the overlays, under the axis.
    let mut key = vec![format!("red: retro hole ({}°)", spec.retro_min)];
    if !dirs.is_empty() {
        key.push(format!("stippled: > {FAR_DEG}° from data"));
    }
    if spec.u.is_some() {
        key.push("white lines: u = 10 %, 30 %".into());
    }
    let (_, ah) = area.dim_in_pixel();
    area.draw_text(
        &key.join(" · "),
        &(FAMILY, 11).into_text_style(area),
        (m + yl / 2, ah as i32 - 18),
    )?;
    Ok(())
}

/// A vertical colour bar: the ramp from `lo` (bottom) to `hi` (top), its ticks drawn as
/// lines into the bar and labelled by `label` clear of it, under `title`.
pub fn draw_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    (lo, hi): (f64, f64),
    ticks: &[f64],
    label: &dyn Fn(f64) -> String,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, h) = area.dim_in_pixel();
    let (top, bottom) = (48i32, h as i32 - 64);
    let (x0, x1) = (8i32, 26i32);
    let span = (hi - lo).max(1e-12);
    let y_of = |v: f64| bottom - ((v - lo) / span * (bottom - top) as f64).round() as i32;
    for py in top..=bottom {
        let t = (bottom - py) as f64 / (bottom - top).max(1) as f64;
        area.draw(&PathElement::new([(x0, py), (x1, py)], ramp(t)))?;
    }
    area.draw(&Rectangle::new([(x0, top), (x1, bottom)], BLACK))?;
    let style = (FAMILY, 11).into_text_style(area);
    for &t in ticks {
        let y = y_of(t);
        area.draw(&PathElement::new([(x1 - 5, y), (x1, y)], BLACK))?;
        area.draw_text(&label(t), &style, (x1 + 6, y - 6))?;
    }
    let _ = w;
    for (i, line) in title.split('\n').enumerate() {
        area.draw_text(line, &style, (2, 10 + 13 * i as i32))?;
    }
    Ok(())
}

/// The error type of [`draw_map`] on the plots' canvas.
pub type MapError = DrawError;

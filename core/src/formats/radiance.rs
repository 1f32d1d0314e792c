//! Radiance's measured material: the completed table as an LBNL "WINDOW" XML BSDF holding an
//! isotropic tensor tree, which Radiance's `BSDF` material loads as it is
//! (`void BSDF road 6 0 road.xml 0 1 0 . 0 0`, the file found on `RAYPATH`).
//!
//! Written from the format as Radiance's BSDF library reads it (`bsdf.c`, `bsdf_t.c`), its
//! notes (`doc/notes/BSDFdirections.txt`) and the files its own tools write (`wrapBSDF`,
//! `bsdf2ttree`, `rttree_reduce`); no file goes through `pabopto2bsdf`'s fit.
//!
//! **The XML.** `WindowElement` › `FileType` BSDF › `Optical` › `Layer`: a `Material` (its
//! `Name` the sample's), a `DataDefinition` whose `IncidentDataStructure` is `TensorTree3`
//! (isotropic: a 3-D tree), and one `WavelengthData` of `Visible` (photopic Y: q is a photometric
//! quantity) with one `WavelengthDataBlock`: its direction, `AngleBasis` `LBNL/Shirley-Chiu`,
//! and the tree as the text of `ScatteringData`.
//!
//! **Sides and vectors.** Radiance's "front" is the side its surface normal points to (+Z) and
//! both the incident and the exiting vector point away from the surface. WINDOW names the
//! sides the other way round (its front is a window's exterior), so reflection toward +Z — a
//! road lit and seen from above, the plane's normal up — is the block `Reflection Back`, which
//! Radiance loads as its front reflection (`checkBSDF` lists it as "Interior Refl"; a plane
//! seen from below shows no reflection).
//!
//! **The tree's coordinates** (`SDqueryTre` in `bsdf_t.c`): the unit cube [0, 1)³.
//! Coordinate 0 is the incident direction, x₀ = ½ − ½ sin θ_in: only [0, ½) is used (θ_in from
//! 90° at x₀ = 0 to 0° at ½), Radiance never reads the other half. Coordinates 1 and 2 are the
//! exiting direction's Shirley–Chiu square: the concentric map of the unit disk of its
//! projection (sin θ cos ψ, sin θ sin ψ) onto the square, area preserving, so equal areas of
//! the square are equal projected solid angles (π for the whole square). ψ is measured in a
//! frame turned about the normal so that the incident direction has azimuth 180°: ψ = 0 is the
//! specular side, ψ = ±180° the incident side. In gonio's angles the incident direction is the
//! light (θi), the exiting one the viewer (θr) and **φr = 180° − |ψ|**: φr = 0, the retro side,
//! at ψ = 180°. Radiance's renderer traces from the eye, so it asks the tree with the view as
//! the incident vector and the light as the exiting one; the table is reciprocal
//! (q(θi, φr, θr) = q(θr, φr, θi)), so that is the same value.
//!
//! **The tree's text.** A node is `{ … }` holding either 8 nodes (a branch: child n covers, in
//! each dimension d, the lower half when bit d of n is 0 and the upper half when it is 1,
//! dimension 0 the low bit) or 2^(3k) values (a grid of 2^k per dimension, dimension 2 the
//! fastest, dimension 0 the slowest). A value is the BSDF in sr⁻¹ — gonio's q — and holds over
//! its whole cell: Radiance does not interpolate between cells.
//!
//! **Method and resolution** ([`Options`]). Radiance reads the value of the cell a direction
//! falls in, so the file is piecewise constant and its resolution is what it keeps of a peak.
//! Every cell of the base level, 2^−8 of the cube per dimension (128 incident rows × 256 × 256
//! exiting cells, 8.4 million), is given the table's trilinear lookup (what a reader of the table
//! assumes) at its centre: the midpoint rule, the cell's average to second order in its size.
//! Then, bottom-up, eight sibling cells whose values spread more than [`Options::refine`] (4 %)
//! of their least are each split into eight, sampled the same way, down to 2^−10 (a cell of
//! 1/1024 of the square: 0.11° across at the normal, 0.2° at 60° and 0.6° at 80° from it,
//! the projected disk's radius sin θ crowding the horizon; the incident rows likewise): the
//! retro and specular peaks and the grazing lobes get those cells, nothing else does. Eight
//! siblings whose values lie within [`Options::tolerance`] (3 %) of their least become one leaf
//! holding their mean (so the merging keeps the cells' mean, hence ρ), and so on up the tree;
//! eight that neither merge nor split are written as a grid of 8 values. A value Radiance reads
//! is thus within about half the spread between neighbouring cells (≤ 2 %) or the merging
//! tolerance of the table at that direction. Values are written to [`VALUE_DIGITS`]
//! significant digits. Measured: the paper fixture's default table gives a 25 MB file (a dry
//! run's marking 4 MB), and Radiance's `rtrace` reads it back within 1.8 % of the table at 22
//! named geometries (near specular, the retro cone's rim, grazing, interior) and within 2.3 %
//! at 600 random ones (median 0.4 %); a base of 2^−7 made 23 MB but missed a 3.6 % wiggle of
//! the marking's table at grazing between two cells' centres. README.md ("Radiance") and
//! `tests/it/lighting_exports.rs` have the numbers.
//!
//! q < 0 (the paper's method can swing below zero at grazing) is written as 0, as Radiance's
//! loader would clamp it; a value that is not finite is an error (`InvalidData`).

use std::io::Write as _;
use std::path::Path;

use rayon::prelude::*;

use crate::table::BrdfTable;

/// How the tree is built: its resolutions and the merging and refining thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// log₂ of the base cells per dimension of the unit cube (2 to 10): every one of them is
    /// sampled.
    pub depth: u32,
    /// log₂ of the finest cells a base cell may be refined into (at least `depth`, at most 12).
    pub max_depth: u32,
    /// Eight sibling cells merge into one leaf when their values lie within this fraction of
    /// their least.
    pub tolerance: f64,
    /// Eight sibling cells whose values spread more than this fraction of their least are
    /// each refined into eight, down to `max_depth`.
    pub refine: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            depth: 8,
            max_depth: 10,
            tolerance: 0.03,
            refine: 0.04,
        }
    }
}

/// Significant digits of the leaf values: 5 hold a value to 5·10⁻⁵, far inside the leaves'
/// merging tolerance (Radiance stores them as 32-bit floats, 7 digits).
pub const VALUE_DIGITS: i32 = 5;

/// Spreads below this (sr⁻¹) count as uniform whatever the relative spread: values that small
/// (a million times below a dark asphalt's) are no light.
const ABSOLUTE_FLOOR: f64 = 1e-7;

/// The concentric (Shirley–Chiu) map from the unit square to the unit disk: (x, y) ∈ [0, 1]²
/// to the disk point (u, v). The square's concentric square rings go to circles, radius the
/// ring's half side; along each ring the angle grows linearly, π/4 per half side of a ring's
/// edge, from the +u axis counter-clockwise.
pub fn square_to_disk(x: f64, y: f64) -> (f64, f64) {
    let (a, b) = (2.0 * x - 1.0, 2.0 * y - 1.0);
    let quarter = std::f64::consts::FRAC_PI_4;
    let (r, phi) = if a > -b {
        if a > b {
            (a, quarter * (b / a))
        } else {
            (b, quarter * (2.0 - a / b))
        }
    } else if a < b {
        (-a, quarter * (4.0 + b / a))
    } else if b != 0.0 {
        (-b, quarter * (6.0 - a / b))
    } else {
        (0.0, 0.0)
    };
    (r * phi.cos(), r * phi.sin())
}

/// The inverse of [`square_to_disk`]: the square point of the disk point (u, v).
pub fn disk_to_square(u: f64, v: f64) -> (f64, f64) {
    let r = u.hypot(v);
    let quarter = std::f64::consts::FRAC_PI_4;
    let mut phi = v.atan2(u);
    if phi < -quarter {
        phi += 2.0 * std::f64::consts::PI;
    }
    let (a, b) = if phi < quarter {
        (r, phi * r / quarter)
    } else if phi < 3.0 * quarter {
        (-(phi - 2.0 * quarter) * r / quarter, r)
    } else if phi < 5.0 * quarter {
        (-r, -(phi - 4.0 * quarter) * r / quarter)
    } else {
        ((phi - 6.0 * quarter) * r / quarter, -r)
    };
    (0.5 * a + 0.5, 0.5 * b + 0.5)
}

/// θ (degrees) of the incident coordinate x₀ ∈ [0, ½].
pub fn incident_angle(x0: f64) -> f64 {
    (1.0 - 2.0 * x0).clamp(0.0, 1.0).asin().to_degrees()
}

/// gonio's (φr, θr) of the exiting direction at square point (x₁, x₂).
pub fn exiting_angles(x1: f64, x2: f64) -> (f64, f64) {
    let (u, v) = square_to_disk(x1, x2);
    let r = u.hypot(v).min(1.0);
    let tr = r.asin().to_degrees();
    let psi = if r < 1e-15 {
        0.0
    } else {
        v.atan2(u).to_degrees()
    };
    (180.0 - psi.abs(), tr)
}

/// The tree's coordinates (x₀, x₁, x₂) of gonio's (θi, φr, θr): the inverse of
/// [`incident_angle`] and [`exiting_angles`], the exiting point taken on the ψ ≥ 0 side.
pub fn tree_coordinates(ti: f64, phr: f64, tr: f64) -> (f64, f64, f64) {
    let x0 = 0.5 - 0.5 * ti.to_radians().sin();
    let r = tr.to_radians().sin();
    let psi = (180.0 - phr).to_radians();
    let (x1, x2) = disk_to_square(r * psi.cos(), r * psi.sin());
    (x0, x1, x2)
}

/// The file's bytes for table `t`, the material named `name` (any text: it is escaped).
pub fn to_bytes(t: &BrdfTable, name: &str) -> std::io::Result<Vec<u8>> {
    to_bytes_with(t, name, &Options::default())
}

/// [`to_bytes`] with the tree built as `options` say.
///
/// # Panics
/// If `options.depth` is not within 2..=10.
pub fn to_bytes_with(t: &BrdfTable, name: &str, options: &Options) -> std::io::Result<Vec<u8>> {
    assert!(
        (2..=10).contains(&options.depth) && options.max_depth <= 12,
        "tensor tree depths {}, {} outside 2..=10, ..=12",
        options.depth,
        options.max_depth
    );
    let (tree, stats) = Tree::new(t, options)?.text();
    let mut out = Vec::with_capacity(tree.len() + 4096);
    head(&mut out, t, name, options, &stats);
    out.extend_from_slice(&tree);
    out.extend_from_slice(TAIL.as_bytes());
    Ok(out)
}

/// Writes the file atomically (see [`to_bytes`]).
pub fn write(path: &Path, t: &BrdfTable, name: &str) -> std::io::Result<()> {
    crate::atomic::write(path, &to_bytes(t, name)?)
}

/// Bracketing nodes and linear weight of `v` on an increasing axis, clamped at the ends
/// (as [`BrdfTable::lookup`] brackets).
fn bracket(axis: &[f64], v: f64) -> (usize, usize, f64) {
    let n = axis.len();
    if n == 1 || v <= axis[0] {
        return (0, 0, 0.0);
    }
    if v >= axis[n - 1] {
        return (n - 1, n - 1, 0.0);
    }
    let hi = axis.partition_point(|&a| a <= v).min(n - 1);
    (hi - 1, hi, (v - axis[hi - 1]) / (axis[hi] - axis[hi - 1]))
}

/// The tree under construction: the table, the base level's cells sampled once, and the
/// rules for merging and refining.
struct Tree<'a> {
    t: &'a BrdfTable,
    /// Base level: every cell of it is sampled (2^base per dimension).
    base: u32,
    /// Deepest level a refined cell may reach.
    max: u32,
    tolerance: f64,
    refine: f64,
    /// Cells per dimension at the base level.
    n: usize,
    /// The base cells' centre values, live half only: `[x₀ row][x₁][x₂]`, x₂ fastest.
    centres: Vec<f32>,
}

impl<'a> Tree<'a> {
    /// The table's value at every base cell's centre and corner.
    fn new(t: &'a BrdfTable, options: &Options) -> std::io::Result<Tree<'a>> {
        let n = 1usize << options.depth;
        let h = 1.0 / n as f64;
        // The exiting directions do not depend on the incident row: their brackets on the φr
        // and θr axes once, then per row a bracket in θi and the 8 corners of each cell
        // (the table's trilinear lookup, without its searches).
        let fill = |rows: usize, m: usize, offset: f64| -> Vec<f32> {
            let out: Vec<[(usize, f64); 4]> = (0..m * m)
                .map(|k| {
                    let (phr, tr) = exiting_angles(
                        ((k / m) as f64 + offset) * h,
                        ((k % m) as f64 + offset) * h,
                    );
                    let (j0, j1, wj) = bracket(&t.phr, phr);
                    let (k0, k1, wk) = bracket(&t.tr, tr);
                    let nt = t.tr.len();
                    [
                        (j0 * nt + k0, (1.0 - wj) * (1.0 - wk)),
                        (j0 * nt + k1, (1.0 - wj) * wk),
                        (j1 * nt + k0, wj * (1.0 - wk)),
                        (j1 * nt + k1, wj * wk),
                    ]
                })
                .collect();
            let q = t.q.as_slice();
            let slice = t.phr.len() * t.tr.len();
            let mut v = vec![0f32; rows * m * m];
            v.par_chunks_mut(m * m).enumerate().for_each(|(row, v)| {
                let ti = incident_angle((row as f64 + offset) * h);
                let (i0, i1, wi) = bracket(&t.ti, ti);
                for (k, (v, corners)) in v.iter_mut().zip(&out).enumerate() {
                    let value = match q {
                        Some(q) => {
                            let (a, b) = (&q[i0 * slice..], &q[i1 * slice..]);
                            corners
                                .iter()
                                .fold(0.0, |s, &(c, w)| s + w * ((1.0 - wi) * a[c] + wi * b[c]))
                        }
                        None => {
                            let (phr, tr) = exiting_angles(
                                ((k / m) as f64 + offset) * h,
                                ((k % m) as f64 + offset) * h,
                            );
                            t.lookup(ti, phr, tr)
                        }
                    };
                    *v = value.max(0.0) as f32;
                }
            });
            v
        };
        let centres = fill(n / 2, n, 0.5);
        if let Some(bad) = centres.iter().position(|v| !v.is_finite()) {
            let (m, offset, k) = (n, 0.5, bad);
            let (phr, tr) = exiting_angles(
                ((k / m % m) as f64 + offset) * h,
                ((k % m) as f64 + offset) * h,
            );
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "the table is not finite at θi {:.2}°, φr {phr:.2}°, θr {tr:.2}°: no BSDF \
                     can be written from it",
                    incident_angle(((k / (m * m)) as f64 + offset) * h)
                ),
            ));
        }
        Ok(Tree {
            t,
            base: options.depth,
            max: options.max_depth.max(options.depth),
            tolerance: options.tolerance,
            n,
            refine: options.refine,
            centres,
        })
    }

    /// The table's value at the point `x` of the cube (clamped at 0; 0 if not finite).
    fn value_at(&self, x: [f64; 3]) -> f64 {
        let (phr, tr) = exiting_angles(x[1], x[2]);
        let v = self.t.lookup(incident_angle(x[0]), phr, tr).max(0.0);
        if v.is_finite() {
            v
        } else {
            0.0
        }
    }

    /// The cell at `pos` of `level` (≥ the base): its centre's value, and the extremes of the
    /// table over its centre and corners (the spread a reader of the cell meets).
    fn cell(&self, level: u32, pos: [usize; 3]) -> (f64, Block) {
        let volume = 1.0 / (1u64 << (3 * level)) as f64;
        let centre = if level == self.base {
            f64::from(self.centres[(pos[0] * self.n + pos[1]) * self.n + pos[2]])
        } else {
            let h = 1.0 / (1u64 << level) as f64;
            self.value_at([
                (pos[0] as f64 + 0.5) * h,
                (pos[1] as f64 + 0.5) * h,
                (pos[2] as f64 + 0.5) * h,
            ])
        };
        let b = Block {
            min: centre,
            max: centre,
            integral: centre * volume,
            volume,
        };
        (centre, b)
    }

    /// The tree's text (from the root's `{` to its `}`) and its counts.
    fn text(&self) -> (Vec<u8>, TreeStats) {
        // The root's 8 children: the 4 with the upper half of dimension 0 (odd n) are the
        // unused half, one zero leaf each; the other 4 are built in parallel.
        let live: Vec<(Vec<u8>, TreeStats)> = [0usize, 2, 4, 6]
            .into_par_iter()
            .map(|c| {
                let mut text = Vec::new();
                let mut stats = TreeStats::default();
                self.node(&mut text, &mut stats, 1, [0, c >> 1 & 1, c >> 2 & 1]);
                (text, stats)
            })
            .collect();
        let mut text = b"{\n".to_vec();
        let mut stats = TreeStats::default();
        for (t, s) in &live {
            text.extend_from_slice(t);
            text.extend_from_slice(b"{ 0 }\n");
            stats.add(s);
        }
        stats.leaves += 4;
        stats.values += 4;
        text.extend_from_slice(b"}\n");
        (text, stats)
    }

    /// Appends the node at `pos` of `level` (its cube is pos·2^−level, side 2^−level) to
    /// `out`, merged where its values allow and refined where they vary; returns the
    /// extremes of its samples and its integral.
    fn node(&self, out: &mut Vec<u8>, stats: &mut TreeStats, level: u32, pos: [usize; 3]) -> Block {
        let start = out.len();
        let before = *stats;
        let child = |c: usize| {
            [
                2 * pos[0] + (c & 1),
                2 * pos[1] + (c >> 1 & 1),
                2 * pos[2] + (c >> 2 & 1),
            ]
        };
        // A branch: the 8 children as nodes of their own, one level finer.
        let branch = |out: &mut Vec<u8>, stats: &mut TreeStats| {
            out.extend_from_slice(b"{\n");
            let mut block = Block::EMPTY;
            for c in 0..8 {
                block = block.join(&self.node(out, stats, level + 1, child(c)));
            }
            out.extend_from_slice(b"}\n");
            stats.branches += 1;
            block
        };
        let block = if level + 1 < self.base {
            branch(out, stats)
        } else {
            // The children are cells, in branch order.
            let cells: [(f64, Block); 8] = std::array::from_fn(|c| self.cell(level + 1, child(c)));
            let block = cells.iter().fold(Block::EMPTY, |b, c| b.join(&c.1));
            if block.uniform(self.tolerance) {
                block
            } else if level + 1 < self.max && block.max - block.min > self.refine * block.min {
                // Varying fast: each cell refined into eight.
                branch(out, stats)
            } else {
                // A grid of the 8 cells' centres, in a grid's order (dimension 2 fastest).
                out.extend_from_slice(b"{");
                for k in 0..8 {
                    out.push(b' ');
                    push_leaf_value(out, cells[(k >> 2 & 1) | (k & 2) | (k & 1) << 2].0);
                }
                out.extend_from_slice(b" }\n");
                stats.grids += 1;
                stats.values += 8;
                stats.deepest = stats.deepest.max(level + 1);
                block
            }
        };
        if block.uniform(self.tolerance) {
            out.truncate(start);
            *stats = before;
            out.extend_from_slice(b"{ ");
            push_leaf_value(out, block.mean());
            out.extend_from_slice(b" }\n");
            stats.leaves += 1;
            stats.values += 1;
        }
        block
    }
}

/// Extremes and integral of the cells of a node.
#[derive(Debug, Clone, Copy)]
struct Block {
    min: f64,
    max: f64,
    /// Σ value × volume (the cube's volume is 1).
    integral: f64,
    volume: f64,
}

impl Block {
    const EMPTY: Block = Block {
        min: f64::INFINITY,
        max: f64::NEG_INFINITY,
        integral: 0.0,
        volume: 0.0,
    };

    fn join(&self, o: &Block) -> Block {
        Block {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
            integral: self.integral + o.integral,
            volume: self.volume + o.volume,
        }
    }

    /// Whether one value stands for all within `tolerance` of the least.
    fn uniform(&self, tolerance: f64) -> bool {
        self.max - self.min <= tolerance * self.min + ABSOLUTE_FLOOR
    }

    fn mean(&self) -> f64 {
        self.integral / self.volume
    }
}

/// What a tree is made of, for the file's comment.
#[derive(Debug, Clone, Copy, Default)]
struct TreeStats {
    /// Single-value leaves.
    leaves: usize,
    /// 2 × 2 × 2 grids.
    grids: usize,
    /// Branch nodes below the root's children.
    branches: usize,
    /// Values written.
    values: usize,
    /// The deepest level with a leaf.
    deepest: u32,
}

impl TreeStats {
    fn add(&mut self, o: &TreeStats) {
        self.leaves += o.leaves;
        self.grids += o.grids;
        self.branches += o.branches;
        self.values += o.values;
        self.deepest = self.deepest.max(o.deepest);
    }
}

/// Appends `v` rounded to [`VALUE_DIGITS`] significant digits, in the shortest text.
fn push_leaf_value(out: &mut Vec<u8>, v: f64) {
    let v = if v > 0.0 {
        let e = v.log10().floor() as i32;
        let scale = 10f64.powi(VALUE_DIGITS - 1 - e);
        (v * scale).round() / scale
    } else {
        0.0
    };
    super::push_value(out, v);
}

/// `s` with XML's special characters as entities and everything outside printable ASCII as
/// a numeric character reference: the file stays ASCII whatever the sample's name (HTML reads
/// it the same; gonio's report page uses it too).
pub fn xml_text(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            ' '..='~' => o.push(c),
            c => o.push_str(&format!("&#{};", u32::from(c))),
        }
    }
    o
}

/// Everything before the tree.
fn head(out: &mut Vec<u8>, t: &BrdfTable, name: &str, options: &Options, stats: &TreeStats) {
    let n = 1u32 << options.depth;
    let ti_max = t.ti.iter().copied().fold(0.0, f64::max);
    let _ = write!(
        out,
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n\
<!-- gonio: a completed luminance-coefficient table q(thetai, phir, thetar) as an isotropic\n\
     tensor tree (TensorTree3, LBNL/Shirley-Chiu basis) for Radiance's BSDF material:\n\
     void BSDF road 6 0 this.xml 0 1 0 . 0 0\n\
     Values: the BRDF in 1/sr (= q in cd/m2/lx), photometric (Visible).\n\
     Reflection toward the surface normal (Radiance's front side, +Z) is the block named\n\
     'Reflection Back' (WINDOW names the sides the other way round).\n\
     Finest cells: 1/{n} of the unit cube per dimension (the midpoint value of gonio's\n\
     trilinear table there), merged where they agree within {tol} % of their least.\n\
     Table: {nti} x {nphr} x {ntr} nodes, thetai 0..{ti_max} deg. Tree: {leaves} leaves,\n\
     {grids} grids of 8, {values} values. -->\n\
<WindowElement xmlns=\"http://windows.lbl.gov\" \
xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" \
xsi:schemaLocation=\"http://windows.lbl.gov/BSDF-v1.4.xsd\">\n\
<WindowElementType>System</WindowElementType>\n\
<FileType>BSDF</FileType>\n\
<Optical>\n\
<Layer>\n\
\t<Material>\n\
\t\t<Name>{name}</Name>\n\
\t\t<Manufacturer>gonio</Manufacturer>\n\
\t\t<DeviceType>Other</DeviceType>\n\
\t</Material>\n\
\t<DataDefinition>\n\
\t\t<IncidentDataStructure>TensorTree3</IncidentDataStructure>\n\
\t</DataDefinition>\n\
\t<WavelengthData>\n\
\t\t<LayerNumber>System</LayerNumber>\n\
\t\t<Wavelength unit=\"Integral\">Visible</Wavelength>\n\
\t\t<DetectorSpectrum>ASTM E308 1931 Y.dsp</DetectorSpectrum>\n\
\t\t<WavelengthDataBlock>\n\
\t\t\t<WavelengthDataDirection>Reflection Back</WavelengthDataDirection>\n\
\t\t\t<AngleBasis>LBNL/Shirley-Chiu</AngleBasis>\n\
\t\t\t<ScatteringDataType>BTDF</ScatteringDataType>\n\
\t\t\t<ScatteringData>\n",
        tol = options.tolerance * 100.0,
        nti = t.ti.len(),
        nphr = t.phr.len(),
        ntr = t.tr.len(),
        leaves = stats.leaves,
        grids = stats.grids,
        values = stats.values,
        name = xml_text(name.trim()),
    );
}

/// Everything after the tree. (`ScatteringDataType` above is `BTDF` as Radiance's own
/// writers put it in every block, reflection included; its loader does not read it.)
const TAIL: &str = "\t\t\t</ScatteringData>\n\t\t</WavelengthDataBlock>\n\t</WavelengthData>\n\
</Layer>\n</Optical>\n</WindowElement>\n";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn concentric_map_round_trips_and_keeps_areas() {
        for i in 0..=20 {
            for j in 0..=20 {
                let (x, y) = (i as f64 / 20.0, j as f64 / 20.0);
                let (u, v) = square_to_disk(x, y);
                assert!(u.hypot(v) <= 1.0 + 1e-12);
                if (x - 0.5).abs() + (y - 0.5).abs() > 1e-9 {
                    let (x2, y2) = disk_to_square(u, v);
                    assert!((x2 - x).abs() < 1e-9 && (y2 - y).abs() < 1e-9, "{x} {y}");
                }
            }
        }
        // The square's right edge is the +u half of the unit circle's rim, its centre the
        // disk's: the ring of half side r is the circle of radius r.
        let (u, v) = square_to_disk(1.0, 0.5);
        assert!((u - 1.0).abs() < 1e-12 && v.abs() < 1e-12);
        let (u, v) = square_to_disk(0.75, 0.75);
        assert!((u.hypot(v) - 0.5).abs() < 1e-12 && (u - v).abs() < 1e-12);
    }

    #[test]
    fn tree_coordinates_put_the_peaks_where_radiance_looks() {
        // Incident: θ = 0 at x₀ = ½, grazing at 0.
        assert!((incident_angle(0.5)).abs() < 1e-9);
        assert!((incident_angle(0.0) - 90.0).abs() < 1e-9);
        // Specular (φr = 180): ψ = 0, the +u axis, x₁ > ½ = x₂. Retro (φr = 0): ψ = 180°, x₁ < ½.
        let (_, x1, x2) = tree_coordinates(30.0, 180.0, 30.0);
        assert!(x1 > 0.5 && (x2 - 0.5).abs() < 1e-12);
        let (_, x1, x2) = tree_coordinates(30.0, 0.0, 30.0);
        assert!(x1 < 0.5 && (x2 - 0.5).abs() < 1e-9);
        for (phr, tr) in [(0.0, 10.0), (45.0, 60.0), (90.0, 85.0), (179.0, 1.0)] {
            let (_, x1, x2) = tree_coordinates(0.0, phr, tr);
            let (p, t) = exiting_angles(x1, x2);
            assert!(
                (p - phr).abs() < 1e-9 && (t - tr).abs() < 1e-9,
                "{phr} {tr}"
            );
        }
    }

    /// The text between `<ScatteringData>` and its end tag.
    fn scattering_data(text: &str) -> &str {
        let from = text.find("<ScatteringData>").unwrap() + "<ScatteringData>".len();
        &text[from..text.find("</ScatteringData>").unwrap()]
    }

    fn parse_tree(s: &str) -> (usize, usize) {
        // (nodes, values) of a tree's text, checking its braces balance.
        let (mut depth, mut nodes, mut values) = (0i32, 0, 0);
        for tok in s.split_whitespace() {
            match tok {
                "{" => {
                    depth += 1;
                    nodes += 1;
                }
                "}" => depth -= 1,
                v => {
                    let v: f64 = v.parse().unwrap();
                    assert!(v >= 0.0);
                    values += 1;
                }
            }
            assert!(depth >= 0);
        }
        assert_eq!(depth, 0);
        (nodes, values)
    }

    #[test]
    fn a_lambertian_table_is_one_value_per_live_child() {
        let phr: Vec<f64> = (0..=18).map(|i| i as f64 * 10.0).collect();
        let tr: Vec<f64> = (0..=9).map(|i| i as f64 * 10.0).collect();
        let mut t = BrdfTable::zeros(vec![0.0, 45.0, 90.0], phr, tr);
        t.q.fill(0.1 / std::f64::consts::PI);
        let bytes = to_bytes(&t, "grey <0.1> & caf\u{e9}").unwrap();
        assert!(bytes.is_ascii());
        let text = String::from_utf8(bytes).unwrap();
        assert!(text.contains("<Name>grey &lt;0.1&gt; &amp; caf&#233;</Name>"));
        let data = scattering_data(&text);
        // The root, 4 uniform live children and the 4 unused ones.
        assert_eq!(parse_tree(data), (9, 8));
        assert!(
            data.contains("{ 0.0318310 }") || data.contains("{ 0.031831 }"),
            "{data}"
        );
    }

    #[test]
    fn a_peak_is_refined_on_its_own_side() {
        // q with a narrow bump at the specular direction of every θi.
        let ti: Vec<f64> = (0..=90).map(f64::from).collect();
        let phr: Vec<f64> = (0..=180).map(f64::from).collect();
        let tr: Vec<f64> = (0..=90).map(f64::from).collect();
        let mut t = BrdfTable::zeros(ti.clone(), phr.clone(), tr.clone());
        for ((i, j, k), v) in t.q.indexed_iter_mut() {
            let s = crate::angles::specular_angle(ti[i], phr[j], tr[k]);
            *v = 0.03 + 0.5 * (-(s / 4.0).powi(2)).exp();
        }
        let options = Options {
            depth: 6,
            max_depth: 7,
            ..Options::default()
        };
        let tree = Tree::new(&t, &options).unwrap();
        // The specular cell of θi ≈ 45° holds the peak, the retro one the base.
        let n = tree.n as f64;
        let cell = |ti: f64, phr: f64, tr: f64| {
            let (x0, x1, x2) = tree_coordinates(ti, phr, tr);
            tree.cell(
                tree.base,
                [
                    (x0 * n) as usize,
                    (x1 * n) as usize,
                    ((x2 * n) as usize).min(tree.n - 1),
                ],
            )
            .0
        };
        assert!(cell(45.0, 180.0, 45.0) > 0.4, "{}", cell(45.0, 180.0, 45.0));
        assert!((cell(45.0, 0.0, 45.0) - 0.03).abs() < 1e-3);
        let text = String::from_utf8(to_bytes_with(&t, "bump", &options).unwrap()).unwrap();
        let data = scattering_data(&text);
        let (nodes, values) = parse_tree(data);
        // Far fewer values than the 2^(3·6)/2 cells, and more than a few leaves.
        assert!(values < (1 << 17) / 2 && nodes > 100, "{nodes} {values}");
    }
}

//! Scenes: the directions a lighting computation will query, so that completion can compute
//! only the cells those lookups read.
//!
//! A scene file (TOML) lists any number of elements:
//!
//! ```toml
//! name = "motorway"
//!
//! [[range]]                      # a box of directions (degrees)
//! ti = [0, 85.3]
//! phr = [0, 180]
//! tr = [89, 89]
//!
//! [[geometry]]                   # one direction
//! ti = 88.76
//! phr = 0
//! tr = 87.71
//!
//! [[road]]                       # luminaires and an observer over a grid of road points
//! observer = [-60, 1.5, 1.5]     # x (along the road), y (across), z (height), metres
//! luminaires = [[0, -1, 10], [35, -1, 10]]
//! x = [0, 100]                   # road points: x from 0 to 100 m …
//! y = [0, 7]                     # … and y from 0 to 7 m …
//! step = [5, 1]                  # … every 5 m along and 1 m across (z = 0)
//! ```
//!
//! At a road point P, the light comes from luminaire L and the observer looks from O:
//! θi = angle of L − P from the vertical, θr that of O − P, φr the angle between their
//! horizontal directions (0 when both are on the same side: the retro side).
//!
//! Built-in scenes: `rtable` — the CIE r-table observer (θr = 89°) for every lighting
//! direction up to tan γ = 12 (θi ≤ 85.24°) and every β, which also covers Q0; `rl30m` — the
//! road-marking RL 30 m geometry and the Qd observer (θr = 87.71°, every lighting direction).
//!
//! [`Scene::subset`] turns a scene into the cells of a grid that trilinear lookups at its
//! directions read: per element and axis, every node inside its range and the nodes that
//! bracket its ends; the union over elements, per axis.

use std::path::Path;

use serde::Deserialize;

use crate::angles::{RL30_PHR, RL30_TI, RL30_TR};
use crate::table::{Axes, Subset};

/// The built-in scenes, by name: what the road numbers read. One type for the scene a
/// completion is limited to and the plan made for it ([`crate::plan::for_scene`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// The CIE r-table's lookups (observer at θr = 89°, tan γ ≤ 12).
    RTable,
    /// The RL 30 m geometry and the Qd observer's row.
    Rl30m,
}

impl Preset {
    /// Every preset.
    pub const ALL: [Preset; 2] = [Preset::RTable, Preset::Rl30m];

    /// Its name (`--scene NAME`).
    pub const fn name(self) -> &'static str {
        match self {
            Preset::RTable => "rtable",
            Preset::Rl30m => "rl30m",
        }
    }
}

impl std::fmt::Display for Preset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Preset {
    type Err = crate::ParseNameError;
    fn from_str(s: &str) -> Result<Preset, Self::Err> {
        Preset::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| crate::ParseNameError {
                what: "scene",
                value: s.to_string(),
                expected: "rtable or rl30m",
            })
    }
}

/// The built-in scenes' names.
pub const PRESETS: [&str; 2] = [Preset::RTable.name(), Preset::Rl30m.name()];

/// A box of directions.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Range {
    /// θi from, to.
    pub ti: [f64; 2],
    /// φr from, to.
    pub phr: [f64; 2],
    /// θr from, to.
    pub tr: [f64; 2],
}

/// One direction.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geometry {
    /// θi.
    pub ti: f64,
    /// φr.
    pub phr: f64,
    /// θr.
    pub tr: f64,
}

/// Luminaires and an observer over a grid of road points.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Road {
    /// The observer's eye (x, y, z), metres.
    pub observer: [f64; 3],
    /// Luminaire positions (x, y, z), metres.
    pub luminaires: Vec<[f64; 3]>,
    /// Road points' x range.
    pub x: [f64; 2],
    /// Road points' y range.
    pub y: [f64; 2],
    /// Grid steps along x and y.
    pub step: [f64; 2],
}

/// A scene.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Name, for messages.
    #[serde(default)]
    pub name: String,
    /// Boxes.
    #[serde(default, rename = "range")]
    pub ranges: Vec<Range>,
    /// Single directions.
    #[serde(default, rename = "geometry")]
    pub geometries: Vec<Geometry>,
    /// Road layouts.
    #[serde(default, rename = "road")]
    pub roads: Vec<Road>,
}

/// A scene that cannot be used: the message names the file (or preset) and the key.
#[derive(Debug, thiserror::Error)]
#[error("{source_name}: {kind}")]
pub struct SceneError {
    /// File or preset.
    pub source_name: String,
    /// What is wrong.
    pub kind: SceneErrorKind,
}

/// What is wrong with a scene.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneErrorKind {
    /// Neither a preset nor a readable file.
    #[error(
        "not a built-in scene ({presets}) and cannot be read as a file: {0}",
        presets = PRESETS.join(", ")
    )]
    Unreadable(std::io::Error),
    /// Not a scene in TOML.
    #[error("{}", .0.to_string().trim_end())]
    Syntax(toml::de::Error),
    /// Read, but asks for what cannot be computed.
    #[error(transparent)]
    Invalid(#[from] InvalidScene),
}

/// A scene whose contents cannot be used ([`Scene::validate`]); the text names the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum InvalidScene {
    /// No range, geometry or road.
    #[error("no [[range]], [[geometry]] or [[road]]: the scene asks for nothing")]
    Empty,
    /// An angle out of its span.
    #[error("{key}: {value} is outside 0…{max}°")]
    Angle {
        /// The key, e.g. `range[0].ti`.
        key: String,
        /// The angle given.
        value: f64,
        /// Its span's end (degrees).
        max: f64,
    },
    /// A range whose start is above its end.
    #[error("{key}: from {from} is above to {to}")]
    Reversed {
        /// The key, e.g. `range[0].ti`.
        key: String,
        /// The start given.
        from: f64,
        /// The end given.
        to: f64,
    },
    /// A road position that is no finite number.
    #[error("{key}: positions must be finite numbers")]
    NotFinite {
        /// The road, e.g. `road[0]`.
        key: String,
    },
    /// An observer at or below the road.
    #[error("{key}.observer: the eye must be above the road (z > 0)")]
    ObserverBelow {
        /// The road.
        key: String,
    },
    /// No luminaire, or one at or below the road.
    #[error("{key}.luminaires: at least one, each above the road (z > 0)")]
    Luminaires {
        /// The road.
        key: String,
    },
    /// A road area that is not [from, to] with a positive step.
    #[error("{key}: x and y are [from, to] with from ≤ to, step positive")]
    Area {
        /// The road.
        key: String,
    },
    /// A road that expands to too many directions.
    #[error("{key}: {directions:.0} directions; at most {MAX_ROAD_DIRECTIONS} (coarser steps)")]
    TooManyDirections {
        /// The road.
        key: String,
        /// Road points × luminaires.
        directions: f64,
    },
}

/// Largest number of road points × luminaires a scene may expand to.
const MAX_ROAD_DIRECTIONS: usize = 10_000_000;

/// (θi, φr, θr) at road point `p` lit by `lum`, seen from `eye`; `None` if either is at or
/// below the road.
pub fn road_direction(p: [f64; 3], lum: [f64; 3], eye: [f64; 3]) -> Option<(f64, f64, f64)> {
    let l = [lum[0] - p[0], lum[1] - p[1], lum[2] - p[2]];
    let v = [eye[0] - p[0], eye[1] - p[1], eye[2] - p[2]];
    if l[2] <= 0.0 || v[2] <= 0.0 {
        return None;
    }
    let polar = |d: [f64; 3]| d[0].hypot(d[1]).atan2(d[2]).to_degrees();
    let (lh, vh) = (l[0].hypot(l[1]), v[0].hypot(v[1]));
    let phr = if lh == 0.0 || vh == 0.0 {
        0.0
    } else {
        ((l[0] * v[0] + l[1] * v[1]) / (lh * vh))
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees()
    };
    Some((polar(l), phr, polar(v)))
}

impl Scene {
    /// A built-in scene by name.
    pub fn preset(name: &str) -> Option<Scene> {
        name.parse().ok().map(Scene::of_preset)
    }

    /// A built-in scene.
    pub fn of_preset(preset: Preset) -> Scene {
        let tan12 = 12f64.atan().to_degrees();
        let name = preset.name();
        match preset {
            Preset::RTable => Scene {
                name: name.into(),
                ranges: vec![Range {
                    ti: [0.0, tan12],
                    phr: [0.0, 180.0],
                    tr: [crate::road::OBSERVER_TR; 2],
                }],
                ..Scene::default()
            },
            Preset::Rl30m => Scene {
                name: name.into(),
                geometries: vec![Geometry {
                    ti: RL30_TI,
                    phr: RL30_PHR,
                    tr: RL30_TR,
                }],
                ranges: vec![Range {
                    ti: [0.0, 90.0],
                    phr: [0.0, 180.0],
                    tr: [crate::road::QD_TR; 2],
                }],
                ..Scene::default()
            },
        }
    }

    /// A preset name or a scene file.
    pub fn load(spec: &str) -> Result<Scene, SceneError> {
        if let Some(s) = Scene::preset(spec) {
            return Ok(s);
        }
        let path = Path::new(spec);
        let err = |kind: SceneErrorKind| SceneError {
            source_name: spec.to_string(),
            kind,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(SceneErrorKind::Unreadable(e)))?;
        let mut scene: Scene = toml::from_str(crate::raw::strip_bom(&text))
            .map_err(|e| err(SceneErrorKind::Syntax(e)))?;
        if scene.name.is_empty() {
            scene.name = spec.to_string();
        }
        scene.validate().map_err(|e| err(e.into()))?;
        Ok(scene)
    }

    /// Checks ranges, angles and road layouts; the message names the key.
    pub fn validate(&self) -> Result<(), InvalidScene> {
        if self.ranges.is_empty() && self.geometries.is_empty() && self.roads.is_empty() {
            return Err(InvalidScene::Empty);
        }
        let angle = |key: String, value: f64, max: f64| {
            if value.is_finite() && (0.0..=max).contains(&value) {
                Ok(())
            } else {
                Err(InvalidScene::Angle { key, value, max })
            }
        };
        for (n, r) in self.ranges.iter().enumerate() {
            for (name, pair, max) in [
                ("ti", r.ti, 90.0),
                ("phr", r.phr, 180.0),
                ("tr", r.tr, 90.0),
            ] {
                for v in pair {
                    angle(format!("range[{n}].{name}"), v, max)?;
                }
                if pair[0] > pair[1] {
                    return Err(InvalidScene::Reversed {
                        key: format!("range[{n}].{name}"),
                        from: pair[0],
                        to: pair[1],
                    });
                }
            }
        }
        for (n, g) in self.geometries.iter().enumerate() {
            angle(format!("geometry[{n}].ti"), g.ti, 90.0)?;
            angle(format!("geometry[{n}].phr"), g.phr, 180.0)?;
            angle(format!("geometry[{n}].tr"), g.tr, 90.0)?;
        }
        for (n, r) in self.roads.iter().enumerate() {
            let key = format!("road[{n}]");
            let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
            if !(finite(&r.observer)
                && r.luminaires.iter().all(|l| finite(l))
                && finite(&r.x)
                && finite(&r.y))
            {
                return Err(InvalidScene::NotFinite { key });
            }
            if r.observer[2] <= 0.0 {
                return Err(InvalidScene::ObserverBelow { key });
            }
            if r.luminaires.is_empty() || r.luminaires.iter().any(|l| l[2] <= 0.0) {
                return Err(InvalidScene::Luminaires { key });
            }
            if !(r.step.iter().all(|s| s.is_finite() && *s > 0.0))
                || r.x[0] > r.x[1]
                || r.y[0] > r.y[1]
            {
                return Err(InvalidScene::Area { key });
            }
            let count = |a: [f64; 2], s: f64| ((a[1] - a[0]) / s).floor() + 1.0;
            let n_dir = count(r.x, r.step[0]) * count(r.y, r.step[1]) * r.luminaires.len() as f64;
            if n_dir > MAX_ROAD_DIRECTIONS as f64 {
                return Err(InvalidScene::TooManyDirections {
                    key,
                    directions: n_dir,
                });
            }
        }
        Ok(())
    }

    /// Every explicit direction: the geometries and the roads' expanded points.
    pub fn directions(&self) -> Vec<(f64, f64, f64)> {
        let mut v: Vec<(f64, f64, f64)> = self
            .geometries
            .iter()
            .map(|g| (g.ti, g.phr, g.tr))
            .collect();
        for r in &self.roads {
            let n = |a: [f64; 2], s: f64| ((a[1] - a[0]) / s + 1e-9).floor() as usize + 1;
            for ix in 0..n(r.x, r.step[0]) {
                for iy in 0..n(r.y, r.step[1]) {
                    let p = [
                        r.x[0] + ix as f64 * r.step[0],
                        r.y[0] + iy as f64 * r.step[1],
                        0.0,
                    ];
                    for &l in &r.luminaires {
                        v.extend(road_direction(p, l, r.observer));
                    }
                }
            }
        }
        v
    }

    /// The cells of the grid `axes` that trilinear lookups at this scene's directions read.
    pub fn subset(&self, axes: &Axes) -> Subset {
        let mut marks = [
            vec![false; axes.ti.len()],
            vec![false; axes.phr.len()],
            vec![false; axes.tr.len()],
        ];
        let axis = [&axes.ti, &axes.phr, &axes.tr];
        let mut mark_range = |d: usize, lo: f64, hi: f64| {
            let a = axis[d];
            // The bracketing nodes of each end, and every node between.
            let first = a.partition_point(|&v| v <= lo).saturating_sub(1);
            let last = a.partition_point(|&v| v < hi).min(a.len() - 1);
            for m in &mut marks[d][first..=last.max(first)] {
                *m = true;
            }
        };
        for r in &self.ranges {
            mark_range(0, r.ti[0], r.ti[1]);
            mark_range(1, r.phr[0], r.phr[1]);
            mark_range(2, r.tr[0], r.tr[1]);
        }
        for (ti, phr, tr) in self.directions() {
            mark_range(0, ti, ti);
            mark_range(1, phr, phr);
            mark_range(2, tr, tr);
        }
        let pick = |m: &[bool]| (0..m.len()).filter(|&i| m[i]).collect::<Vec<usize>>();
        Subset {
            ti: pick(&marks[0]),
            phr: pick(&marks[1]),
            tr: pick(&marks[2]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axes() -> Axes {
        let a = |n: usize, s: f64| (0..n).map(|i| i as f64 * s).collect::<Vec<f64>>();
        Axes {
            ti: a(91, 1.0),
            phr: a(37, 5.0),
            tr: a(91, 1.0),
        }
    }

    #[test]
    fn subsets_bracket_every_lookup() {
        let ax = axes();
        let s = Scene::preset("rtable").unwrap().subset(&ax);
        assert_eq!(s.tr, [89]);
        assert_eq!(
            s.ti,
            (0..=86).collect::<Vec<_>>(),
            "up to the node above 85.24"
        );
        assert_eq!(s.phr.len(), 37);
        let s = Scene::preset("rl30m").unwrap().subset(&ax);
        assert_eq!(s.tr, [87, 88]);
        assert_eq!(s.ti.len(), 91);
        let one = Scene {
            geometries: vec![Geometry {
                ti: 40.5,
                phr: 12.0,
                tr: 30.0,
            }],
            ..Scene::default()
        };
        let s = one.subset(&ax);
        assert_eq!((s.ti, s.phr, s.tr), (vec![40, 41], vec![2, 3], vec![30]));
    }

    #[test]
    fn road_directions() {
        // Light straight above the point, eye far away at 1.5 m: θi = 0, θr near 89°.
        let (ti, _, tr) =
            road_direction([0.0, 0.0, 0.0], [0.0, 0.0, 10.0], [-86.0, 0.0, 1.5]).unwrap();
        assert!(ti.abs() < 1e-12 && (tr - 89.0).abs() < 0.01, "{ti} {tr}");
        // Luminaire beyond the point, facing the observer: φr = 180 (specular side).
        let (_, phr, _) =
            road_direction([0.0, 0.0, 0.0], [20.0, 0.0, 10.0], [-60.0, 0.0, 1.5]).unwrap();
        assert!((phr - 180.0).abs() < 1e-9);
        // Luminaire behind the observer: φr = 0 (retro side).
        let (_, phr, _) =
            road_direction([0.0, 0.0, 0.0], [-80.0, 0.0, 10.0], [-60.0, 0.0, 1.5]).unwrap();
        assert!(phr.abs() < 1e-9);
        assert!(road_direction([0.0; 3], [1.0, 0.0, 0.0], [-60.0, 0.0, 1.5]).is_none());
    }

    #[test]
    fn files_and_their_errors() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("s.toml");
        std::fs::write(
            &p,
            "name = \"m\"\n[[road]]\nobserver = [-60, 1.5, 1.5]\nluminaires = [[0, -1, 10]]\nx = [0, 40]\ny = [0, 7]\nstep = [10, 3.5]\n",
        )
        .unwrap();
        let s = Scene::load(p.to_str().unwrap()).unwrap();
        assert_eq!(s.directions().len(), 5 * 3);
        for (text, key) in [
            ("[[range]]\nti = [0, 95]\nphr = [0, 180]\ntr = [0, 10]\n", "range[0].ti"),
            ("[[range]]\nti = [10, 5]\nphr = [0, 180]\ntr = [0, 10]\n", "above"),
            ("[[geometry]]\nti = 1\nphr = 2\ntr = 3\ncolour = 4\n", "colour"),
            ("name = \"x\"\n", "asks for nothing"),
            (
                "[[road]]\nobserver = [0, 0, -1]\nluminaires = [[0, 0, 5]]\nx = [0, 1]\ny = [0, 1]\nstep = [1, 1]\n",
                "road[0].observer",
            ),
        ] {
            std::fs::write(&p, text).unwrap();
            let e = Scene::load(p.to_str().unwrap()).unwrap_err().to_string();
            assert!(e.contains(key) && e.contains("s.toml"), "{key}: {e}");
        }
        let e = Scene::load("nowhere").unwrap_err().to_string();
        assert!(e.contains("rtable") && e.contains("nowhere"), "{e}");
    }
}

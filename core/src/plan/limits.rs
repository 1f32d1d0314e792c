//! The instrument's reach: the largest lighting and viewing angles and the smallest angle
//! between the two directions (the retroreflection cone it cannot enter). Data only: the driver
//! reads them from the device, the planner plans within them.

/// The instrument's geometric limits, as its `GONI:LIM?` reports them (docs/protocol.md).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Limits {
    /// Largest θi.
    pub ti_max: f64,
    /// Largest θr.
    pub tr_max: f64,
    /// Smallest angle between lighting and viewing.
    pub retro_min: f64,
}

impl Limits {
    /// The lab instrument's limits (85, 89, 2.5).
    pub const LAB: Limits = Limits {
        ti_max: 85.0,
        tr_max: 89.0,
        retro_min: 2.5,
    };

    /// Whether the instrument can reach `(ti, phr, tr)`.
    pub fn reachable(&self, ti: f64, phr: f64, tr: f64) -> bool {
        (0.0..=self.ti_max).contains(&ti)
            && (0.0..=180.0).contains(&phr)
            && (0.0..=self.tr_max).contains(&tr)
            && crate::angles::retro_angle(ti, phr, tr) >= self.retro_min
    }
}

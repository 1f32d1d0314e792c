//! What the host knows of the instrument's pace: each axis' speed and acceleration, the settling
//! time, the homing time. The driver uses it to expect how long a move takes, so that a lost
//! `*OPC?` reply costs that move's duration plus a bounded margin rather than a fixed ceiling.
//!
//! The model is docs/protocol.md's ("Timing"): each axis on a trapezoidal velocity profile,
//! axes simultaneous, a settling time after any motion. It is the host's own description of the
//! lab instrument (`[instruments.NAME.profile]` in a config), not the simulator's code: the two
//! share no code, and an instrument with other figures is described in its config.

use serde::{Deserialize, Serialize};

use crate::setting::SettingError;

/// One axis' kinematics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisProfile {
    /// Top speed, degrees per second.
    pub speed: f64,
    /// Acceleration (and deceleration), degrees per second².
    pub accel: f64,
}

impl AxisProfile {
    /// Time (s) to travel `distance` degrees from rest to rest: a triangle velocity profile
    /// below the ramp distance v²/a, a trapezoid above it.
    pub fn move_time(&self, distance: f64) -> f64 {
        let d = distance.abs();
        if d == 0.0 {
            return 0.0;
        }
        let ramp = self.speed * self.speed / self.accel;
        if d < ramp {
            2.0 * (d / self.accel).sqrt()
        } else {
            d / self.speed + self.speed / self.accel
        }
    }
}

/// The instrument's pace, as the host expects it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionProfile {
    /// θi axis (light arm).
    pub ti: AxisProfile,
    /// φr axis (detector azimuth).
    pub phr: AxisProfile,
    /// θr axis (detector arm).
    pub tr: AxisProfile,
    /// Settling after any motion (s).
    pub settle_secs: f64,
    /// Homing after a reset, from an unknown position (s).
    pub home_secs: f64,
    /// Where `*RST` parks the axes (θi, φr, θr): where a plan's first move starts.
    pub home: [f64; 3],
}

impl Default for MotionProfile {
    /// The lab instrument (docs/protocol.md, "Timing"): θi 8°/s, 16°/s²; φr 20°/s, 40°/s²;
    /// θr 12°/s, 24°/s²; settle 0.5 s; homing 12 s; home at (0, 90, 45), outside the retro cone.
    fn default() -> Self {
        MotionProfile {
            ti: AxisProfile {
                speed: 8.0,
                accel: 16.0,
            },
            phr: AxisProfile {
                speed: 20.0,
                accel: 40.0,
            },
            tr: AxisProfile {
                speed: 12.0,
                accel: 24.0,
            },
            settle_secs: 0.5,
            home_secs: 12.0,
            home: [0.0, 90.0, 45.0],
        }
    }
}

impl MotionProfile {
    /// Time (s) from `from` to `to` (θi, φr, θr), settling included; 0 when no axis moves.
    pub fn move_time(&self, from: [f64; 3], to: [f64; 3]) -> f64 {
        let t = self
            .ti
            .move_time(to[0] - from[0])
            .max(self.phr.move_time(to[1] - from[1]))
            .max(self.tr.move_time(to[2] - from[2]));
        if t > 0.0 {
            t + self.settle_secs
        } else {
            0.0
        }
    }

    /// Checks every figure; the error names the key.
    pub fn validate(&self) -> Result<(), SettingError> {
        for (name, a) in [("ti", self.ti), ("phr", self.phr), ("tr", self.tr)] {
            for (k, v) in [("speed", a.speed), ("accel", a.accel)] {
                if !(v.is_finite() && (1e-3..=1e4).contains(&v)) {
                    return Err(SettingError::new(
                        format!("{name}.{k}"),
                        format!(
                            "must be between 0.001 and 10000 (degrees per second{}), got {v}",
                            if k == "accel" { "²" } else { "" }
                        ),
                    ));
                }
            }
        }
        for (k, v) in [
            ("settle_secs", self.settle_secs),
            ("home_secs", self.home_secs),
        ] {
            if !(v.is_finite() && (0.0..=3600.0).contains(&v)) {
                return Err(SettingError::new(
                    k,
                    format!("must be between 0 and 3600 seconds, got {v}"),
                ));
            }
        }
        let [ti, phr, tr] = self.home;
        if !((0.0..=90.0).contains(&ti)
            && (0.0..=180.0).contains(&phr)
            && (0.0..=90.0).contains(&tr))
        {
            return Err(SettingError::new(
                "home",
                format!(
                    "must be [θi, φr, θr] within 0–90, 0–180, 0–90 degrees, got {:?}",
                    self.home
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangle_trapezoid_and_settle() {
        let a = AxisProfile {
            speed: 10.0,
            accel: 20.0,
        };
        // Ramp distance v²/a = 5°: 2° is a triangle 2·√(2/20); 25° a trapezoid 25/10 + 10/20.
        assert!((a.move_time(2.0) - 2.0 * 0.1f64.sqrt()).abs() < 1e-12);
        assert!((a.move_time(-25.0) - 3.0).abs() < 1e-12);
        let p = MotionProfile::default();
        // θi 40° is the slowest axis: 40/8 + 8/16, then settling.
        let t = p.move_time([0.0, 0.0, 10.0], [40.0, 10.0, 10.0]);
        assert!((t - (5.0 + 0.5 + 0.5)).abs() < 1e-12);
        assert_eq!(p.move_time([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]), 0.0);
    }

    #[test]
    fn validation_names_the_key() {
        let mut p = MotionProfile::default();
        p.phr.accel = 0.0;
        assert_eq!(p.validate().unwrap_err().key, "phr.accel");
        let p = MotionProfile {
            home_secs: 1e300,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().key, "home_secs");
        assert!(MotionProfile::default().validate().is_ok());
    }
}

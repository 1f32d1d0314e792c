//! Motor timing: each axis follows a trapezoidal velocity profile (constant acceleration to
//! its top speed, cruise, symmetric deceleration), the three axes move simultaneously, then
//! the mechanics settle, then the detector integrates.

/// One axis' kinematics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    /// Top speed, degrees per second.
    pub speed: f64,
    /// Acceleration (and deceleration), degrees per second².
    pub accel: f64,
}

impl Axis {
    /// Time (s) to travel `distance` degrees from rest to rest: a triangle profile when the
    /// axis cannot reach top speed (distance < v²/a), a trapezoid otherwise.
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

/// The instrument's timing model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorModel {
    /// θi axis (light arm).
    pub ti: Axis,
    /// φr axis (detector azimuth).
    pub phr: Axis,
    /// θr axis (detector arm).
    pub tr: Axis,
    /// Settling time after any motion, seconds.
    pub settle: f64,
    /// Time to home all axes after a reset, seconds.
    pub home: f64,
}

impl Default for MotorModel {
    /// The lab instrument's figures: heavy light arm, lighter detector arms; a point costs
    /// 1.5 s (settle 0.5 s + integration 1 s) plus the move.
    fn default() -> Self {
        MotorModel {
            ti: Axis {
                speed: 8.0,
                accel: 16.0,
            },
            phr: Axis {
                speed: 20.0,
                accel: 40.0,
            },
            tr: Axis {
                speed: 12.0,
                accel: 24.0,
            },
            settle: 0.5,
            home: 12.0,
        }
    }
}

impl MotorModel {
    /// Time (s) to move from `from` to `to` (θi, φr, θr), settling included; 0 if no axis
    /// moves.
    pub fn move_time(&self, from: [f64; 3], to: [f64; 3]) -> f64 {
        let t = self
            .ti
            .move_time(to[0] - from[0])
            .max(self.phr.move_time(to[1] - from[1]))
            .max(self.tr.move_time(to[2] - from[2]));
        if t > 0.0 {
            t + self.settle
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangle_and_trapezoid() {
        let a = Axis {
            speed: 10.0,
            accel: 20.0,
        };
        // Ramp distance v²/a = 5°: 2° is a triangle, 2·sqrt(2/20).
        assert!((a.move_time(2.0) - 2.0 * 0.1f64.sqrt()).abs() < 1e-12);
        // 25°: 25/10 + 10/20 = 3 s.
        assert!((a.move_time(-25.0) - 3.0).abs() < 1e-12);
        // Continuous at the ramp distance: 2·sqrt(5/20) = 1 = 5/10 + 0.5.
        assert!((a.move_time(5.0) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn slowest_axis_wins_and_settle_is_added() {
        let m = MotorModel::default();
        let t = m.move_time([0.0, 0.0, 10.0], [40.0, 10.0, 10.0]);
        assert!((t - (40.0 / 8.0 + 8.0 / 16.0 + 0.5)).abs() < 1e-12);
        assert_eq!(m.move_time([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]), 0.0);
    }
}

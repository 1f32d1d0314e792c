//! Injectable faults, seeded and reproducible.
//!
//! Spec: comma-separated `kind=rate` pairs, rates as probabilities in [0, 1]:
//! - `drop`: a query's reply is never sent (per reply);
//! - `garble`: a reply's bytes are corrupted (per reply);
//! - `flip`: one bit of one digit of a reply is flipped so that it is still a digit (per
//!   reply): the line stays well-formed, `3.085873E-02` may read `3.085873E-03`, which only a
//!   second reading (`FETC?`) or parity can reveal;
//! - `stall`: a reply is delayed by `stall-secs` of real time (per reply);
//! - `reset`: the device resets spontaneously after a command: motors lose their position,
//!   the error queue and settings are lost (per received line);
//! - `disconnect`: the link closes after a line, and a new one opens after `reconnect-secs`
//!   (per received line);
//! - `exposure`: a measurement fails as over- or under-exposed (per measurement).
//!
//! Plus `stall-secs=S` (default 1.5) and `reconnect-secs=S` (default 0.3), each from 1 ms to an
//! hour. Each kind at most once: a second `drop=` would silently override the first.

use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Fault rates.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FaultSpec {
    /// Probability that a reply is dropped.
    pub drop: f64,
    /// Probability that a reply is garbled.
    pub garble: f64,
    /// Probability that a digit of a reply has a bit flipped.
    pub flip: f64,
    /// Probability that a reply stalls.
    pub stall: f64,
    /// Probability of a spontaneous reset after a line.
    pub reset: f64,
    /// Probability of a disconnect after a line.
    pub disconnect: f64,
    /// Probability that a measurement fails on exposure.
    pub exposure: f64,
    /// How long a stall lasts.
    pub stall_time: Duration,
    /// How long the link stays down after a disconnect.
    pub reconnect_time: Duration,
}

/// A malformed fault spec.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("fault spec '{spec}': {why}")]
pub struct FaultSpecError {
    /// The spec as written.
    pub spec: String,
    /// What is wrong with it.
    pub why: FaultSpecErrorKind,
}

/// What is wrong with a fault spec.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FaultSpecErrorKind {
    /// An item without `=`.
    #[error("'{item}' is not kind=value")]
    NotKindValue {
        /// The item.
        item: String,
    },
    /// A value that is no non-negative number.
    #[error("'{value}' is not a non-negative number")]
    NotANumber {
        /// The value as written.
        value: String,
    },
    /// A rate above 1.
    #[error("rate {rate} of '{kind}' is above 1")]
    RateAboveOne {
        /// The kind.
        kind: String,
        /// The rate.
        rate: f64,
    },
    /// A kind given twice.
    #[error("'{kind}' is given twice (each kind at most once)")]
    Duplicate {
        /// The kind.
        kind: String,
    },
    /// A stall or outage shorter than [`MIN_FAULT_SECS`].
    #[error("'{kind}' of {value} s is below {MIN_FAULT_SECS} s (1 ms)")]
    TooShort {
        /// The kind (`stall-secs`, `reconnect-secs`).
        kind: String,
        /// The duration asked for, as written.
        value: String,
    },
    /// A stall or outage longer than [`MAX_FAULT_SECS`].
    #[error("'{kind}' of {secs} s is above {MAX_FAULT_SECS} s (an hour)")]
    TooLong {
        /// The kind (`stall-secs`, `reconnect-secs`).
        kind: String,
        /// The duration asked for.
        secs: f64,
    },
    /// No such kind.
    #[error(
        "unknown kind '{kind}' (drop, garble, flip, stall, reset, disconnect, exposure, \
         stall-secs, reconnect-secs)"
    )]
    UnknownKind {
        /// The kind as written.
        kind: String,
    },
}

impl FaultSpec {
    /// No faults.
    pub fn none() -> Self {
        FaultSpec {
            stall_time: Duration::from_millis(1500),
            reconnect_time: Duration::from_millis(300),
            ..Default::default()
        }
    }

    /// Parses a spec such as `drop=0.05,garble=0.01,reset=0.001`.
    pub fn parse(spec: &str) -> Result<Self, FaultSpecError> {
        let fail = |why: FaultSpecErrorKind| FaultSpecError {
            spec: spec.to_string(),
            why,
        };
        let mut f = FaultSpec::none();
        let mut seen = std::collections::BTreeSet::new();
        for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (k, v) = item.split_once('=').ok_or_else(|| {
                fail(FaultSpecErrorKind::NotKindValue {
                    item: item.to_string(),
                })
            })?;
            let k = k.trim();
            if !seen.insert(k) {
                return Err(fail(FaultSpecErrorKind::Duplicate {
                    kind: k.to_string(),
                }));
            }
            let text = v.trim();
            let v: f64 = text
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite() && *v >= 0.0)
                .ok_or_else(|| {
                    fail(FaultSpecErrorKind::NotANumber {
                        value: v.to_string(),
                    })
                })?;
            let rate = |v: f64| {
                if v <= 1.0 {
                    Ok(v)
                } else {
                    Err(fail(FaultSpecErrorKind::RateAboveOne {
                        kind: k.to_string(),
                        rate: v,
                    }))
                }
            };
            match k {
                "drop" => f.drop = rate(v)?,
                "garble" => f.garble = rate(v)?,
                "flip" => f.flip = rate(v)?,
                "stall" => f.stall = rate(v)?,
                "reset" => f.reset = rate(v)?,
                "disconnect" => f.disconnect = rate(v)?,
                "exposure" => f.exposure = rate(v)?,
                "stall-secs" => f.stall_time = duration(k, text, v).map_err(fail)?,
                "reconnect-secs" => f.reconnect_time = duration(k, text, v).map_err(fail)?,
                other => {
                    return Err(fail(FaultSpecErrorKind::UnknownKind {
                        kind: other.to_string(),
                    }))
                }
            }
        }
        Ok(f)
    }
}

/// Longest stall or link outage a spec may ask for (s): an hour is far past any host's
/// timeout, and keeps the figure inside what a `Duration` holds.
pub const MAX_FAULT_SECS: f64 = 3600.0;

/// Shortest stall or link outage a spec may ask for (s): below a millisecond it is no fault a
/// host could notice, and a value such as `1e-320` is a typo, not a test.
pub const MIN_FAULT_SECS: f64 = 1e-3;

/// `v` seconds, read from `text`.
fn duration(kind: &str, text: &str, v: f64) -> Result<Duration, FaultSpecErrorKind> {
    if v < MIN_FAULT_SECS {
        Err(FaultSpecErrorKind::TooShort {
            kind: kind.to_string(),
            value: text.to_string(),
        })
    } else if v <= MAX_FAULT_SECS {
        Ok(Duration::from_secs_f64(v))
    } else {
        Err(FaultSpecErrorKind::TooLong {
            kind: kind.to_string(),
            secs: v,
        })
    }
}

/// What happens to one reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplyFate {
    /// Sent as is.
    Deliver,
    /// Never sent.
    Drop,
    /// Sent with corrupted bytes.
    Garble,
    /// Sent with one digit changed (still a well-formed line).
    Flip,
    /// Sent after a stall.
    Stall,
}

/// Counts of faults injected, for tests and logs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaultCounts {
    /// Replies dropped.
    pub dropped: u64,
    /// Replies garbled.
    pub garbled: u64,
    /// Replies with a digit flipped.
    pub flipped: u64,
    /// Replies stalled.
    pub stalled: u64,
    /// Spontaneous resets.
    pub resets: u64,
    /// Disconnects.
    pub disconnects: u64,
    /// Exposure failures injected.
    pub exposure: u64,
}

/// The fault generator: its own RNG stream, so faults do not shift the measurement noise.
#[derive(Debug, Clone)]
pub struct Faults {
    /// The rates.
    pub spec: FaultSpec,
    rng: ChaCha8Rng,
    /// What was injected so far.
    pub counts: FaultCounts,
}

impl Faults {
    /// A generator seeded with `seed`.
    pub fn new(spec: FaultSpec, seed: u64) -> Self {
        Faults {
            spec,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0xfa17_5eed),
            counts: FaultCounts::default(),
        }
    }

    fn hit(&mut self, p: f64) -> bool {
        p > 0.0 && self.rng.gen::<f64>() < p
    }

    /// Decides the fate of one reply (at most one fault per reply).
    pub fn reply(&mut self) -> ReplyFate {
        let u: f64 = if self.spec.drop + self.spec.garble + self.spec.stall + self.spec.flip > 0.0 {
            self.rng.gen()
        } else {
            return ReplyFate::Deliver;
        };
        let s = &self.spec;
        if u < s.drop {
            self.counts.dropped += 1;
            ReplyFate::Drop
        } else if u < s.drop + s.garble {
            self.counts.garbled += 1;
            ReplyFate::Garble
        } else if u < s.drop + s.garble + s.stall {
            self.counts.stalled += 1;
            ReplyFate::Stall
        } else if u < s.drop + s.garble + s.stall + s.flip {
            self.counts.flipped += 1;
            ReplyFate::Flip
        } else {
            ReplyFate::Deliver
        }
    }

    /// Corrupts a reply: a few bytes replaced by random bytes (possibly not UTF-8), the line
    /// ending kept so the host sees one bad line.
    pub fn garble(&mut self, reply: &mut [u8]) {
        let n = reply.len().saturating_sub(1);
        if n == 0 {
            return;
        }
        for _ in 0..1 + n / 8 {
            let i = self.rng.gen_range(0..n);
            reply[i] = self.rng.gen_range(0x80..=0xff);
        }
    }

    /// Flips one bit of one digit of a reply, keeping it a digit (bit 0 always does: 0↔1, …,
    /// 8↔9; bits 1 and 2 do for 0…7). A reply without digits is left as it is.
    pub fn flip(&mut self, reply: &mut [u8]) {
        let digits: Vec<usize> = (0..reply.len())
            .filter(|&i| reply[i].is_ascii_digit())
            .collect();
        if digits.is_empty() {
            return;
        }
        let i = digits[self.rng.gen_range(0..digits.len())];
        let bits: &[u8] = if reply[i] < b'8' { &[1, 2, 4] } else { &[1] };
        reply[i] ^= bits[self.rng.gen_range(0..bits.len())];
    }

    /// Whether the device resets after this line.
    pub fn reset(&mut self) -> bool {
        let p = self.spec.reset;
        let hit = self.hit(p);
        self.counts.resets += hit as u64;
        hit
    }

    /// Whether the link drops after this line.
    pub fn disconnect(&mut self) -> bool {
        let p = self.spec.disconnect;
        let hit = self.hit(p);
        self.counts.disconnects += hit as u64;
        hit
    }

    /// Whether this measurement fails on exposure.
    pub fn exposure(&mut self) -> bool {
        let p = self.spec.exposure;
        let hit = self.hit(p);
        self.counts.exposure += hit as u64;
        hit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_rejects() {
        let f = FaultSpec::parse("drop=0.1, garble=0.2,stall-secs=2").unwrap();
        assert_eq!((f.drop, f.garble), (0.1, 0.2));
        assert_eq!(f.stall_time, Duration::from_secs(2));
        assert!(FaultSpec::parse("drop=2").is_err());
        let e = FaultSpec::parse("dorp=0.1").unwrap_err();
        assert_eq!(
            e.why,
            FaultSpecErrorKind::UnknownKind {
                kind: "dorp".into()
            }
        );
        assert!(e.to_string().contains("dorp"), "{e}");
        assert!(FaultSpec::parse("drop").is_err());
        assert!(FaultSpec::parse("drop=-1").is_err());
        for huge in ["stall-secs=1e20", "reconnect-secs=1e300", "stall-secs=3601"] {
            let e = FaultSpec::parse(huge).unwrap_err().to_string();
            assert!(e.contains("above 3600"), "{huge}: {e}");
        }
        for tiny in ["stall-secs=1e-320", "reconnect-secs=0", "stall-secs=0.0009"] {
            let e = FaultSpec::parse(tiny).unwrap_err().to_string();
            let key = tiny.split('=').next().unwrap();
            assert!(
                e.contains(key) && e.contains("below 0.001 s"),
                "{tiny}: {e}"
            );
        }
        assert_eq!(
            FaultSpec::parse("stall-secs=0.001").unwrap().stall_time,
            Duration::from_millis(1)
        );
        for twice in ["drop=0.1,drop=0.2", "stall-secs=1, stall-secs = 2"] {
            let e = FaultSpec::parse(twice).unwrap_err();
            assert!(
                matches!(e.why, FaultSpecErrorKind::Duplicate { .. }),
                "{twice}: {e}"
            );
            assert!(e.to_string().contains("given twice"), "{e}");
        }
        assert_eq!(
            FaultSpec::parse("reconnect-secs=3600")
                .unwrap()
                .reconnect_time,
            Duration::from_secs(3600)
        );
    }

    /// Each kind happens at its rate: within 4 standard deviations over 20 000 trials.
    #[test]
    fn rates_are_respected_and_reproducible() {
        let spec = FaultSpec::parse(
            "drop=0.05,garble=0.1,stall=0.02,reset=0.01,disconnect=0.03,exposure=0.2",
        )
        .unwrap();
        let n = 20_000u64;
        let run = |seed| {
            let mut f = Faults::new(spec.clone(), seed);
            for _ in 0..n {
                f.reply();
                f.reset();
                f.disconnect();
                f.exposure();
            }
            f.counts
        };
        let c = run(42);
        assert_eq!(c, run(42), "same seed, same faults");
        assert_ne!(c, run(43));
        for (count, p) in [
            (c.dropped, 0.05),
            (c.garbled, 0.1),
            (c.stalled, 0.02),
            (c.resets, 0.01),
            (c.disconnects, 0.03),
            (c.exposure, 0.2),
        ] {
            let mean = n as f64 * p;
            let sd = (n as f64 * p * (1.0 - p)).sqrt();
            assert!(
                (count as f64 - mean).abs() < 4.0 * sd,
                "{count} vs {mean} ± {sd}"
            );
        }
    }
}

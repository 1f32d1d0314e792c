//! Campaign schedules: a cron pattern in a time zone.
//!
//! Patterns have 5 fields (minute hour day-of-month month day-of-week) or 6 with a leading
//! seconds field, parsed by `croner` (Vixie-cron semantics: when both day fields are
//! restricted, either one matching is enough). Fire times are computed in the config's time
//! zone by `croner` on `jiff` zoned times, so daylight-saving changes follow the Open Cron
//! Pattern Specification: a fixed-time job whose local time falls in a spring-forward gap runs
//! at the first valid second after it, a fixed-time job in a fall-back overlap runs once, and
//! interval jobs (`*/15 * * * *`) keep their rhythm in absolute time.

use croner::parser::{CronParser, Seconds, Year};
use croner::Cron;
use jiff::tz::TimeZone;
use jiff::Timestamp;

/// A schedule or a time zone that cannot be used; the text names the pattern or the zone as
/// written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScheduleError {
    /// The pattern is not a cron pattern gonio accepts.
    #[error(
        "'{pattern}' is not a cron pattern ({why}); expected 5 fields (minute hour day month \
         weekday) or 6 with seconds first"
    )]
    NotCron {
        /// The pattern as written.
        pattern: String,
        /// What is wrong with it.
        why: CronFault,
    },
    /// No such time zone.
    #[error("unknown time zone '{name}' ({source})")]
    TimeZone {
        /// The name as written.
        name: String,
        /// Why the lookup failed.
        source: jiff::Error,
    },
}

/// What makes a pattern no cron pattern.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CronFault {
    /// A step larger than its field's span (`*/61` in the minutes) or zero.
    #[error("step '/{step}' of the {field} field must be 1 to {span}")]
    Step {
        /// The step as written.
        step: String,
        /// The field's name (`minute`, `day of week`…).
        field: &'static str,
        /// The field's span.
        span: u32,
    },
    /// The parser refused it.
    #[error("{0}")]
    Parser(croner::CronError),
}

/// A parsed schedule.
#[derive(Debug, Clone)]
pub struct Schedule {
    cron: Cron,
    tz: TimeZone,
    pattern: String,
}

impl Schedule {
    /// Parses `pattern` to fire in `tz`.
    pub fn parse(pattern: &str, tz: TimeZone) -> Result<Schedule, ScheduleError> {
        let not_cron = |why: CronFault| ScheduleError::NotCron {
            pattern: pattern.to_string(),
            why,
        };
        check_steps(pattern).map_err(not_cron)?;
        let cron = CronParser::builder()
            .seconds(Seconds::Optional)
            .year(Year::Disallowed)
            .build()
            .parse(pattern)
            .map_err(|e| not_cron(CronFault::Parser(e)))?;
        Ok(Schedule {
            cron,
            tz,
            pattern: pattern.to_string(),
        })
    }

    /// The pattern as written.
    pub fn pattern(&self) -> &str {
        &self.pattern
    }

    /// The time zone the pattern is read in.
    pub fn time_zone(&self) -> &TimeZone {
        &self.tz
    }

    /// The first fire time strictly after `t`, or `None` if the pattern never fires again.
    pub fn next_after(&self, t: Timestamp) -> Option<Timestamp> {
        let z = t.to_zoned_datetime(self.tz.clone());
        self.cron
            .find_next_occurrence(&z, false)
            .ok()
            .map(|n| n.timestamp())
    }

    /// The first fire time after `t` if it comes within [`HORIZON_DAYS`]: a pattern with none
    /// (`0 0 30 2 *`, a day no month has) would leave its campaign never run, which the config
    /// check refuses rather than the daemon only warning about it.
    pub fn next_within_horizon(&self, t: Timestamp) -> Option<Timestamp> {
        let horizon = t
            .checked_add(jiff::SignedDuration::from_hours(24 * HORIZON_DAYS))
            .unwrap_or(Timestamp::MAX);
        self.next_after(t).filter(|&n| n <= horizon)
    }

    /// The last fire time at or before `t`.
    pub fn last_at_or_before(&self, t: Timestamp) -> Option<Timestamp> {
        let z = t.to_zoned_datetime(self.tz.clone());
        self.cron
            .find_previous_occurrence(&z, true)
            .ok()
            .map(|n| n.timestamp())
    }

    /// A fire time shown in the schedule's zone, e.g. `2026-03-29T09:00:00+02:00[Europe/Paris]`.
    pub fn show(&self, t: Timestamp) -> String {
        show_in(&self.tz, t)
    }
}

/// How far ahead a schedule must have a fire time (days): five years, so that a yearly pattern
/// and a 29 February (every four years) pass.
pub const HORIZON_DAYS: i64 = 5 * 366;

/// Refuses a step larger than its field's span (`*/61` in the minutes), which `croner` takes
/// silently as "the first value only". Named weekdays and months have no step here; the parser
/// judges everything else.
fn check_steps(pattern: &str) -> Result<(), CronFault> {
    let fields: Vec<&str> = pattern.split_whitespace().collect();
    const FIVE: [(&str, u32); 5] = [
        ("minute", 60),
        ("hour", 24),
        ("day of month", 31),
        ("month", 12),
        ("day of week", 7),
    ];
    let spans: Vec<(&str, u32)> = match fields.len() {
        5 => FIVE.to_vec(),
        6 => std::iter::once(("second", 60)).chain(FIVE).collect(),
        _ => return Ok(()),
    };
    for (field, (name, span)) in fields.iter().zip(spans) {
        for part in field.split(',') {
            if let Some((_, step)) = part.split_once('/') {
                match step.parse::<u32>() {
                    Ok(n) if (1..=span).contains(&n) => {}
                    _ => {
                        return Err(CronFault::Step {
                            step: step.to_string(),
                            field: name,
                            span,
                        })
                    }
                }
            }
        }
    }
    Ok(())
}

/// Any time as messages show it: in the config's zone `tz`, to the second, e.g.
/// `2026-03-29T09:00:00+02:00[Europe/Paris]` — one form for fire times, run starts and ends.
pub fn show_in(tz: &TimeZone, t: Timestamp) -> String {
    let t = t.round(jiff::Unit::Second).unwrap_or(t);
    t.to_zoned_datetime(tz.clone()).to_string()
}

/// Looks a time-zone name up (IANA names such as `Europe/Paris`, or `UTC`).
pub fn time_zone(name: &str) -> Result<TimeZone, ScheduleError> {
    TimeZone::get(name).map_err(|source| ScheduleError::TimeZone {
        name: name.to_string(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ts(s: &str) -> Timestamp {
        s.parse().unwrap()
    }

    #[test]
    fn five_and_six_fields() {
        let s = Schedule::parse("30 22 * * 1-5", TimeZone::UTC).unwrap();
        // 2026-12-13 is a Sunday: the next weekday evening is Monday.
        assert_eq!(
            s.next_after(ts("2026-12-13T12:00:00Z")),
            Some(ts("2026-12-14T22:30:00Z"))
        );
        assert!(Schedule::parse("*/60 */24 */31 */12 */7", TimeZone::UTC).is_ok());
        let s = Schedule::parse("*/5 * * * * *", TimeZone::UTC).unwrap();
        assert_eq!(
            s.next_after(ts("2026-12-13T12:00:00Z")),
            Some(ts("2026-12-13T12:00:05Z"))
        );
        assert_eq!(
            s.last_at_or_before(ts("2026-12-13T12:00:07Z")),
            Some(ts("2026-12-13T12:00:05Z"))
        );
        for bad in [
            "",
            "* * *",
            "61 * * * *",
            "* * * * * * *",
            "every night",
            "*/61 * * * *",
            "0 */25 * * *",
            "*/0 * * * *",
            "*/61 * * * * *",
            "0 0 1-31/32 * *",
        ] {
            let e = Schedule::parse(bad, TimeZone::UTC).unwrap_err();
            assert!(matches!(e, ScheduleError::NotCron { .. }), "{bad}: {e}");
            assert!(e.to_string().contains("cron"), "{bad}: {e}");
        }
    }

    #[test]
    fn a_pattern_must_fire_within_five_years() {
        let now = ts("2026-12-13T12:00:00Z");
        for never in ["0 0 30 2 *", "0 0 31 4 *", "0 0 0 31 11 *"] {
            let s = Schedule::parse(never, TimeZone::UTC).unwrap();
            assert_eq!(s.next_within_horizon(now), None, "{never}");
        }
        let leap = Schedule::parse("0 0 29 2 *", TimeZone::UTC).unwrap();
        assert_eq!(
            leap.next_within_horizon(now),
            Some(ts("2028-02-29T00:00:00Z"))
        );
        let yearly = Schedule::parse("0 0 1 1 *", TimeZone::UTC).unwrap();
        assert!(yearly.next_within_horizon(now).is_some());
    }

    /// Paris moves to summer time on 2026-03-29 (02:00 → 03:00) and back on 2026-10-25
    /// (03:00 → 02:00): a 09:00 local job moves by an hour in UTC, a job inside the gap runs
    /// at its end, and a job inside the overlap runs once.
    #[test]
    fn next_fire_across_daylight_saving_changes() {
        let paris = time_zone("Europe/Paris").unwrap();
        let nine = Schedule::parse("0 9 * * *", paris.clone()).unwrap();
        assert_eq!(
            nine.next_after(ts("2026-03-28T12:00:00Z")),
            Some(ts("2026-03-29T07:00:00Z"))
        );
        assert_eq!(
            nine.next_after(ts("2026-03-27T12:00:00Z")),
            Some(ts("2026-03-28T08:00:00Z"))
        );
        assert_eq!(
            nine.show(ts("2026-03-29T07:00:00Z")),
            "2026-03-29T09:00:00+02:00[Europe/Paris]"
        );
        let in_gap = Schedule::parse("30 2 * * *", paris.clone()).unwrap();
        // 02:30 does not exist on 29 March: it runs at 03:00 CEST = 01:00 UTC.
        assert_eq!(
            in_gap.next_after(ts("2026-03-28T12:00:00Z")),
            Some(ts("2026-03-29T01:00:00Z"))
        );
        // 02:30 happens twice on 25 October; the job runs once, at the first.
        let first = in_gap.next_after(ts("2026-10-24T12:00:00Z")).unwrap();
        assert_eq!(first, ts("2026-10-25T00:30:00Z"));
        assert_eq!(
            in_gap.next_after(first),
            Some(ts("2026-10-26T01:30:00Z")),
            "no second run in the repeated hour"
        );
        // The same pattern in UTC does not move.
        let utc = Schedule::parse("30 2 * * *", TimeZone::UTC).unwrap();
        assert_eq!(
            utc.next_after(ts("2026-03-28T12:00:00Z")),
            Some(ts("2026-03-29T02:30:00Z"))
        );
        assert!(time_zone("Mars/Olympus").is_err());
    }
}

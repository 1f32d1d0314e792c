//! The driver against devices that misbehave in ways docs/protocol.md allows or a faulty
//! device shows: each test is the regression test of one hardening item (issue 20) and failed
//! on the driver before it.

use crate::support;

use std::time::Duration;

use crate::support::{truth, Script, ScriptedDevice};
use gonio::instrument::driver::{DriverError, DriverSettings, Instrument, PointOutcome};
use gonio::instrument::profile::MotionProfile;
use tokio_util::sync::CancellationToken;

fn driver(
    script: Script,
) -> (
    Instrument<ScriptedDevice>,
    std::sync::Arc<std::sync::Mutex<support::Seen>>,
) {
    let dev = ScriptedDevice::new(script);
    let seen = dev.seen.clone();
    let settings = DriverSettings {
        reconnect_initial_secs: 0.01,
        reconnect_max_secs: 0.02,
        ..Default::default()
    };
    (
        Instrument::new(dev, settings, CancellationToken::new()),
        seen,
    )
}

/// The device prints q with 7 significant digits.
fn assert_truth(q: f64, p: [f64; 3], what: &str) {
    assert!(
        (q / truth(p) - 1.0).abs() < 1e-6,
        "{what}: {q} against {}",
        truth(p)
    );
}

fn value(o: PointOutcome) -> f64 {
    match o {
        PointOutcome::Measured(q) => q,
        other => panic!("not a value: {other:?}"),
    }
}

/// Item 1: a plan angle such as 1e-308 is sent at the protocol's 3 decimals, so the command
/// fits a line; it used to print 300 digits, fail to encode, be taken for a disconnect and
/// loop forever.
#[tokio::test(start_paused = true)]
async fn a_tiny_angle_is_sent_at_fixed_precision() {
    let (mut inst, seen) = driver(Script::default());
    inst.connect().await.unwrap();
    let q = tokio::time::timeout(Duration::from_secs(60), inst.measure(60.0, 1e-308, 10.0))
        .await
        .expect("the point ends")
        .unwrap();
    assert_truth(value(q), [60.0, 0.0, 10.0], "tiny angle");
    assert!(seen
        .lock()
        .unwrap()
        .lines
        .iter()
        .any(|l| l == "GONI:ANGL 60.000,0.000,10.000"));
}

/// Item 1: a link that comes back after every reconnection only to drop again cannot hold a
/// point forever: the reconnections one point may cost are bounded, and so are the link losses
/// in a row without a point measured (issue 27: `losses_in_row`, 5 by default, ends such a
/// run within seconds).
#[tokio::test(start_paused = true)]
async fn reconnections_per_point_are_bounded() {
    for (losses_in_row, opens) in [(100, 11), (5, 6)] {
        let dev = ScriptedDevice::new(Script {
            hang_up_on_move: true,
            ..Default::default()
        });
        let seen = dev.seen.clone();
        let settings = DriverSettings {
            reconnect_initial_secs: 0.01,
            reconnect_max_secs: 0.02,
            losses_in_row,
            ..Default::default()
        };
        let mut inst = Instrument::new(dev, settings, CancellationToken::new());
        inst.connect().await.unwrap();
        let e = tokio::time::timeout(Duration::from_secs(3600), inst.measure(30.0, 90.0, 30.0))
            .await
            .expect("the point ends")
            .unwrap_err();
        if losses_in_row == 100 {
            assert!(
                matches!(e, DriverError::Unstable { attempts: 10, .. }),
                "{e}"
            );
        } else {
            assert!(matches!(e, DriverError::Failing { losses: 6, .. }), "{e}");
        }
        assert_eq!(
            seen.lock().unwrap().opens,
            opens,
            "the first link and its reconnections"
        );
    }
}

/// Item 2: a device that stops answering sends the driver into resynchronisation, which waits
/// up to the motion ceiling (120 s); a shutdown must end it at once.
#[tokio::test(start_paused = true)]
async fn cancellation_ends_a_resynchronisation_at_once() {
    let dev = ScriptedDevice::new(Script {
        silent_after: Some(1),
        ..Default::default()
    });
    let cancel = CancellationToken::new();
    let mut inst = Instrument::new(dev, DriverSettings::default(), cancel.clone());
    inst.connect().await.unwrap();
    value(inst.measure(10.0, 180.0, 10.0).await.unwrap());
    let t0 = tokio::time::Instant::now();
    // The measurement's reply never comes: timeout (integration + margin), then resync.
    let c = cancel.clone();
    tokio::spawn(async move {
        tokio::time::sleep(Duration::from_secs(5)).await;
        c.cancel();
    });
    let e = inst.measure(20.0, 180.0, 20.0).await.unwrap_err();
    assert!(matches!(e, DriverError::Cancelled), "{e}");
    let took = t0.elapsed();
    assert!(
        took < Duration::from_secs(5) + Duration::from_millis(10),
        "cancelled after {took:?}, not at once"
    );
}

/// Item 3: `*OPC?` answered twice. The second `1` used to be read as the measurement: 34 of 35
/// points journaled as q = 1.
#[tokio::test(start_paused = true)]
async fn a_doubled_reply_is_never_taken_for_a_value() {
    // At the instrument's pace the second `1` arrives while the measurement integrates, after
    // the host has drained the line and sent `MEAS:LUM?`: the dangerous order.
    let (mut inst, _) = driver(Script {
        opc_twice: true,
        paced: true,
        ..Default::default()
    });
    inst.connect().await.unwrap();
    for i in 0..20 {
        let p = [10.0 + i as f64, 180.0, 5.0 + 2.0 * i as f64];
        let q = value(inst.measure(p[0], p[1], p[2]).await.unwrap());
        assert_truth(q, p, &format!("point {i}"));
    }
}

/// Item 3: a burst of unasked lines that read as numbers. One used to be journaled.
#[tokio::test(start_paused = true)]
async fn a_flood_of_unasked_lines_is_never_journaled() {
    for text in ["0.777", "7.770000E-01"] {
        let (mut inst, _) = driver(Script {
            flood: Some((3, 4, text)),
            ..Default::default()
        });
        inst.connect().await.unwrap();
        for i in 0..12 {
            let p = [40.0, 10.0 * i as f64, 60.0];
            let q = value(inst.measure(p[0], p[1], p[2]).await.unwrap());
            assert_truth(q, p, &format!("{text}, point {i}"));
        }
        assert!(inst.recovery.retries > 0, "the flood was noticed");
    }
}

/// Item 3: a device that never stops flooding gets no value journaled: the point fails.
#[tokio::test(start_paused = true)]
async fn an_endless_flood_fails_the_point_rather_than_guessing() {
    let (mut inst, _) = driver(Script {
        flood: Some((1, 100_000, "7.770000E-01")),
        ..Default::default()
    });
    inst.connect().await.unwrap();
    let mut values = Vec::new();
    for i in 0..3 {
        match inst.measure(40.0, 30.0 * i as f64, 60.0).await {
            Ok(PointOutcome::Measured(q)) => values.push(q),
            Ok(other) => panic!("{other:?}"),
            Err(e) => {
                assert!(matches!(e, DriverError::NoResponse { .. }), "{e}");
                break;
            }
        }
    }
    assert!(values.iter().all(|&q| q != 0.777), "{values:?}");
}

/// Item 4: values no surface gives (a detector's 9.8E37, a denormal, zero) are implausible,
/// never measurements.
#[tokio::test(start_paused = true)]
async fn implausible_values_are_not_measurements() {
    for (text, q) in [
        ("9.800000E+37", 9.8e37),
        ("4.9E-324", 4.9e-324),
        ("0.000000E+00", 0.0),
    ] {
        let dev = ScriptedDevice::new(Script {
            lum: match text {
                "9.800000E+37" => |_| "9.800000E+37".into(),
                "4.9E-324" => |_| "4.9E-324".into(),
                _ => |_| "0.000000E+00".into(),
            },
            ..Default::default()
        });
        let mut inst = Instrument::new(dev, DriverSettings::default(), CancellationToken::new());
        inst.connect().await.unwrap();
        let o = inst.measure(30.0, 150.0, 40.0).await.unwrap();
        assert_eq!(o, PointOutcome::Implausible(q), "{text}");
    }
}

/// Item 10: at the instrument's pace, a lost `*OPC?` reply costs the move's expected duration
/// times (1 + slack) plus the quick-query timeout, not the 120 s ceiling.
#[tokio::test(start_paused = true)]
async fn a_lost_reply_costs_the_step_not_the_ceiling() {
    let profile = MotionProfile::default();
    let s = DriverSettings::default();
    let a = [10.0, 180.0, 10.0];
    let b = [50.0, 120.0, 70.0];
    let move_secs = profile.move_time(a, b);
    let point_secs = |drop: Vec<usize>| async move {
        let dev = ScriptedDevice::new(Script {
            paced: true,
            drop_opc: drop,
            ..Default::default()
        });
        let mut inst = Instrument::new(dev, DriverSettings::default(), CancellationToken::new());
        inst.connect().await.unwrap();
        inst.measure(a[0], a[1], a[2]).await.unwrap();
        let t0 = tokio::time::Instant::now();
        value(inst.measure(b[0], b[1], b[2]).await.unwrap());
        t0.elapsed().as_secs_f64()
    };
    let clean = point_secs(Vec::new()).await;
    // *OPC? number 0 is the homing's at connection (none: the device is homed), 0 the first
    // point's, 1 the second point's.
    let lost = point_secs(vec![1]).await;
    assert!(
        (clean - (move_secs + 1.0)).abs() < 0.05,
        "clean point {clean} s, move {move_secs} s"
    );
    let cost = lost - clean;
    let timeout = move_secs * (1.0 + s.duration_slack) + s.timeout_secs;
    // The wait for the reply that never comes, less the motion it overlaps, plus the retry's
    // first pause (50 ms) and the resynchronisation round trip.
    let bound = timeout - move_secs + 0.2;
    assert!(
        cost > 0.5 * (timeout - move_secs) && cost <= bound,
        "a lost reply cost {cost:.2} s (timeout {timeout:.2} s, move {move_secs:.2} s)"
    );
    assert!(cost < 10.0, "far below the 120 s ceiling");
}

/// Issue 27, item 2: an instrument without `FETC?` (it queues -113 and does not reply) is
/// detected at the first value, once, and measured unconfirmed from then on.
#[tokio::test(start_paused = true)]
async fn an_instrument_without_fetch_is_detected_once_and_still_works() {
    let (mut inst, seen) = driver(Script {
        fetch: false,
        ..Default::default()
    });
    inst.connect().await.unwrap();
    for tr in [10.0, 20.0, 30.0, 40.0] {
        let q = value(inst.measure(40.0, 90.0, tr).await.unwrap());
        assert_truth(q, [40.0, 90.0, tr], "without FETC?");
    }
    let fetches = seen
        .lock()
        .unwrap()
        .lines
        .iter()
        .filter(|l| l.starts_with("FETC?"))
        .count();
    assert_eq!(fetches, 1, "asked once, then known absent");
}

/// Issue 27, item 9: under the default settings, a device that turns to line noise or stops
/// ending its lines mid-run, or goes silent, ends the point (and so the run) with its cause
/// within 60 s of the onset (a lost `*IDN?` during resynchronisation cost the 120 s motion
/// ceiling each time: garbage took 900 s for 13 points, no-newline 374 s).
#[tokio::test(start_paused = true)]
async fn hostile_modes_end_within_a_minute_of_their_onset() {
    for (name, script) in [
        (
            "garbage",
            Script {
                garbage_after: Some(3),
                ..Default::default()
            },
        ),
        (
            "no newline",
            Script {
                no_newline_after: Some(3),
                ..Default::default()
            },
        ),
        (
            "silent",
            Script {
                silent_after: Some(3),
                ..Default::default()
            },
        ),
    ] {
        let dev = ScriptedDevice::new(script);
        let mut inst = Instrument::new(dev, DriverSettings::default(), CancellationToken::new());
        inst.connect().await.unwrap();
        let mut onset = tokio::time::Instant::now();
        let mut n = 0;
        let e = loop {
            match inst.measure(40.0, 90.0, 10.0 + n as f64).await {
                Ok(o) => {
                    value(o);
                    n += 1;
                    onset = tokio::time::Instant::now();
                }
                Err(e) => break e,
            }
            assert!(n < 10, "{name}: still measuring");
        };
        let took = onset.elapsed();
        assert!(n <= 3, "{name}: {n} points");
        assert!(took < Duration::from_secs(60), "{name}: {took:?} ({e})");
        assert!(
            matches!(
                e,
                DriverError::NoResponse { .. } | DriverError::Failing { .. }
            ),
            "{name}: {e}"
        );
    }
}

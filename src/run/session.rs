//! One session of measurements on an open instrument: every point moved to, measured (once
//! more on an exposure failure) and journaled, the state and progress kept up to date.

use super::*;

#[allow(clippy::too_many_arguments)]
pub(super) async fn acquire(
    cfg: &Config,
    campaign: &Campaign,
    dir: &Path,
    state: &mut RunState,
    (plan, mut rounds): (&[PlanPoint], Option<ActiveLoop>),
    cancel: &CancellationToken,
    progress: &mut dyn Progress,
    session: Instant,
    wall_before: f64,
) -> Result<(), RunError> {
    // What the journals already hold.
    let raw_path = dir.join(files::RAW);
    let failed_path = dir.join(files::FAILED);
    let (mut raw_j, raw_rec) = Journal::reopen(&raw_path)?;
    let (mut failed_j, failed_rec) = Journal::reopen(&failed_path)?;
    for (rec, path) in [(&raw_rec, &raw_path), (&failed_rec, &failed_path)] {
        if let Some(t) = &rec.torn {
            tracing::warn!(
                "{}: dropped a torn last line '{t}' (kept in .torn); its point is measured again",
                path.display()
            );
        }
    }
    let measured = journal::parse_samples(&raw_path, &raw_rec.lines)?;
    let no_value = journal::parse_failed(&failed_path, &failed_rec.lines)?;
    let mut settled: std::collections::BTreeSet<tabulate::Key> = measured
        .iter()
        .map(|s| tabulate::key(s.ti, s.phr, s.tr))
        .collect();
    settled.extend(no_value.iter().map(|(p, _)| key(p)));
    // A journaled point no plan has (a plan edited by hand) is settled all the same: the next
    // round must not choose it again.
    if let Some(r) = rounds.as_mut() {
        let planned = active::keys(&r.planned);
        let journaled = measured
            .iter()
            .map(|s| PlanPoint {
                ti: s.ti,
                phr: s.phr,
                tr: s.tr,
            })
            .chain(no_value.iter().map(|(p, _)| *p));
        let unplanned: Vec<PlanPoint> = journaled.filter(|p| !planned.contains(&key(p))).collect();
        r.planned.extend(unplanned);
    }
    state.done = measured.len();
    state.failed = no_value
        .iter()
        .filter(|(_, s)| *s == NoValue::Failed)
        .count();
    state.skipped = no_value.len() - state.failed;
    state.status = Status::Running;
    state.sessions += 1;
    state.message = None;
    let todo: Vec<PlanPoint> = plan
        .iter()
        .filter(|p| !settled.contains(&key(p)))
        .copied()
        .collect();
    progress.begin(plan.len() as u64, (plan.len() - todo.len()) as u64);
    let rounds_over = state.active.as_ref().is_none_or(|a| a.stop.is_some());
    if todo.is_empty() && rounds_over {
        progress.end();
        return Ok(());
    }

    let (_, inst_cfg) = cfg.instrument_of(campaign);
    let mut session = Session {
        cfg,
        dir,
        state,
        raw_j: &mut raw_j,
        failed_j: &mut failed_j,
        progress,
        started: session,
        wall_before,
        connected: false,
        rounds: rounds.as_mut(),
    };
    let result = match &inst_cfg.port {
        crate::config::Port::Sim(settings) => {
            let sim = EmbeddedSim::start(settings)
                .await
                .map_err(io(Path::new("embedded simulator")))?;
            let inst = Instrument::new(sim.connector(), inst_cfg.driver.clone(), cancel.clone())
                .with_profile(inst_cfg.profile);
            let r = session.measure_all(inst, &todo).await;
            let _ = sim.stop().await;
            r
        }
        crate::config::Port::Serial { path, parity } => {
            let port = SerialConnector {
                path: path.clone(),
                parity: *parity,
            };
            let inst = Instrument::new(port, inst_cfg.driver.clone(), cancel.clone())
                .with_profile(inst_cfg.profile);
            session.measure_all(inst, &todo).await
        }
    };
    session.progress.end();
    match result {
        Err(RunError::Instrument(DriverError::Cancelled)) => Err(RunError::Interrupted {
            campaign: campaign.name.clone(),
            config: cfg.source.clone(),
        }),
        other => other,
    }
}

/// One session of measurements on an open instrument: what it writes to.
pub(super) struct Session<'a> {
    /// The config, for the archive.
    cfg: &'a Config,
    dir: &'a Path,
    state: &'a mut RunState,
    raw_j: &'a mut Journal,
    failed_j: &'a mut Journal,
    progress: &'a mut dyn Progress,
    started: Instant,
    wall_before: f64,
    /// Whether the instrument was connected and identified in this session.
    connected: bool,
    /// An active run's round loop.
    rounds: Option<&'a mut ActiveLoop>,
}

impl Session<'_> {
    /// Measures `todo` on `inst`; the state's recovery counters add this session's to the
    /// earlier sessions', whether the session completes or fails.
    async fn measure_all<C: Connector>(
        &mut self,
        mut inst: Instrument<C>,
        todo: &[PlanPoint],
    ) -> Result<(), RunError> {
        let before = self.state.recovery;
        let result = self.measure_rounds(&mut inst, todo, before).await;
        self.state.recovery = before + inst.recovery;
        result
    }

    /// `todo`, then (for an active run) round after round until the loop stops.
    async fn measure_rounds<C: Connector>(
        &mut self,
        inst: &mut Instrument<C>,
        todo: &[PlanPoint],
        recovery_before: RecoveryCounts,
    ) -> Result<(), RunError> {
        let mut todo = todo.to_vec();
        loop {
            if !todo.is_empty() {
                self.measure_points(inst, &todo, recovery_before).await?;
            }
            let Some(rounds) = self.rounds.as_deref_mut() else {
                return Ok(());
            };
            let (dir, state) = (self.dir, &mut *self.state);
            match blocking(|| rounds.next_round(dir, state))? {
                Some(batch) => {
                    let s = &*self.state;
                    self.progress
                        .begin(s.planned as u64, (s.done + s.failed + s.skipped) as u64);
                    todo = batch;
                }
                None => return Ok(()),
            }
        }
    }

    async fn measure_points<C: Connector>(
        &mut self,
        inst: &mut Instrument<C>,
        todo: &[PlanPoint],
        recovery_before: RecoveryCounts,
    ) -> Result<(), RunError> {
        let (dir, state) = (self.dir, &mut *self.state);
        if !self.connected {
            let identity: Identity = inst.connect().await?;
            if let Some(was) = &state.instrument {
                if *was != identity {
                    tracing::warn!("this run was started on {was}; continuing on {identity}");
                }
            }
            state.instrument = Some(identity);
            self.connected = true;
        }
        let limits: Limits = inst.limits().await?;
        let mut clock = InstrumentClock::new(
            state.instrument_secs,
            inst.instrument_time().await?.unwrap_or(0.0),
        );
        save_state(self.cfg, dir, state)?;
        for (i, p) in todo.iter().enumerate() {
            if !limits.reachable(p.ti, p.phr, p.tr) {
                let why = format!(
                    "outside the instrument's limits (θi ≤ {}, θr ≤ {}, at least {}° from retroreflection)",
                    limits.ti_max, limits.tr_max, limits.retro_min
                );
                let line = journal::failed_line(p, NoValue::Skipped, &why);
                blocking(|| self.failed_j.append(&line))?;
                state.skipped += 1;
            } else {
                let mut outcome = inst.measure(p.ti, p.phr, p.tr).await?;
                if let Some(why) = failure(&outcome) {
                    tracing::info!(
                        "({}, {}, {}): {why}; measuring once more",
                        p.ti,
                        p.phr,
                        p.tr
                    );
                    outcome = inst.measure(p.ti, p.phr, p.tr).await?;
                }
                match outcome {
                    PointOutcome::Measured(q) => {
                        let s = Sample {
                            ti: p.ti,
                            phr: p.phr,
                            tr: p.tr,
                            q,
                        };
                        let line = raw::format_sample(&s);
                        blocking(|| self.raw_j.append(&line))?;
                        state.done += 1;
                    }
                    PointOutcome::Unreachable(e) => {
                        let line = journal::failed_line(p, NoValue::Skipped, &e.to_string());
                        blocking(|| self.failed_j.append(&line))?;
                        state.skipped += 1;
                    }
                    failure @ (PointOutcome::Exposure(_) | PointOutcome::Implausible(_)) => {
                        let why = self::failure(&failure).unwrap_or_default();
                        let line = journal::failed_line(p, NoValue::Failed, &why);
                        blocking(|| self.failed_j.append(&line))?;
                        state.failed += 1;
                    }
                }
            }
            if i % 10 == 9 || i + 1 == todo.len() {
                if let Some(t) = inst.instrument_time().await? {
                    state.instrument_secs = clock.at(t);
                }
            }
            state.recovery = recovery_before + inst.recovery;
            state.wall_secs = self.wall_before + self.started.elapsed().as_secs_f64();
            state.updated = jiff::Timestamp::now();
            blocking(|| rundir::write_state(dir, state, false))
                .map_err(io(&dir.join(files::STATE)))?;
            self.progress.update(state);
        }
        Ok(())
    }
}

/// The run's instrument time from the device's `SYST:TIME?`, which counts from power-on: a
/// reading lower than the last means the device was power-cycled, and its count restarted
/// from zero; the time up to the last reading is kept and the new count added to it (the time
/// between that reading and the power cut is not seen, at most ten points' worth).
pub(super) struct InstrumentClock {
    /// Instrument time accounted before the current count began (s).
    base: f64,
    /// The device's count when the current segment began.
    start: f64,
    /// Its last reading.
    last: f64,
}

impl InstrumentClock {
    fn new(before: f64, now: f64) -> Self {
        InstrumentClock {
            base: before,
            start: now,
            last: now,
        }
    }

    /// The run's instrument time at the device reading `t`.
    fn at(&mut self, t: f64) -> f64 {
        if t < self.last {
            self.base += self.last - self.start;
            self.start = 0.0;
        }
        self.last = t;
        self.base + (t - self.start)
    }
}

/// Why an outcome is a failed measurement (measured once more, then journaled as failed).
pub(super) fn failure(outcome: &PointOutcome) -> Option<String> {
    match outcome {
        PointOutcome::Exposure(e) => Some(e.to_string()),
        PointOutcome::Implausible(q) => Some(format!(
            "implausible value {q:e} (outside the driver's q_min..q_max)"
        )),
        PointOutcome::Measured(_) | PointOutcome::Unreachable(_) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gonio_sim::device::{Device, DeviceConfig};
    use gonio_sim::models::Model;
    use std::sync::{Arc, Mutex};

    use crate::instrument::test_device::DuplexSim;

    /// The run loop alone, without a PTY or a process: every reachable point journaled once
    /// with the model's value, the unreachable ones in failed.txt, the counts in the state.
    #[tokio::test]
    async fn the_run_loop_journals_every_point_once() {
        let d = tempfile::tempdir().unwrap();
        let model = Model::preset("asphalt").unwrap();
        let mut dc = DeviceConfig::new(model.clone());
        dc.noise = 0.0;
        let inst = Instrument::new(
            DuplexSim {
                device: Arc::new(Mutex::new(Device::new(dc))),
                opens: 0,
            },
            Default::default(),
            CancellationToken::new(),
        );
        let (raw_path, failed_path) = (d.path().join(files::RAW), d.path().join(files::FAILED));
        let mut raw_j = Journal::create(&raw_path, "raw").unwrap();
        let mut failed_j = Journal::create(&failed_path, "failed").unwrap();
        let todo: Vec<PlanPoint> = [(20.0, 0.0, 21.0), (20.0, 90.0, 30.0), (40.0, 180.0, 10.0)]
            .map(|(ti, phr, tr)| PlanPoint { ti, phr, tr })
            .to_vec();
        let mut state = RunState::new("c", "s", "id", todo.len(), jiff::Timestamp::now());
        let mut progress = crate::progress::Log::new();
        std::fs::write(d.path().join("p.txt"), "# plan\n20 0 21\n").unwrap();
        let cfg = Config::parse(
            "output = \"out\"\n[instruments.sim]\nport = \"sim\"\n[[campaign]]\nname = \"c\"\n\
             instrument = \"sim\"\nsample = \"s\"\nplan = \"p.txt\"\n",
            &d.path().join("c.toml"),
        )
        .unwrap();
        let mut session = Session {
            cfg: &cfg,
            dir: d.path(),
            state: &mut state,
            raw_j: &mut raw_j,
            failed_j: &mut failed_j,
            progress: &mut progress,
            started: Instant::now(),
            wall_before: 0.0,
            connected: false,
            rounds: None,
        };
        session.measure_all(inst, &todo).await.unwrap();
        assert_eq!((state.done, state.skipped, state.failed), (2, 1, 0));
        let (_, rec) = Journal::reopen(&raw_path).unwrap();
        let samples = journal::parse_samples(&raw_path, &rec.lines).unwrap();
        assert_eq!(samples.len(), 2);
        for s in samples {
            let truth = model.q(s.ti, s.phr, s.tr);
            assert!((s.q / truth - 1.0).abs() < 1e-6, "{s:?} against {truth}");
        }
        let (_, rec) = Journal::reopen(&failed_path).unwrap();
        let failed = journal::parse_failed(&failed_path, &rec.lines).unwrap();
        assert_eq!(failed.len(), 1);
        assert_eq!((failed[0].0.phr, failed[0].1), (0.0, NoValue::Skipped));
    }
}

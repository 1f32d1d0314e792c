//! An active run's round loop, between sessions of measurement: after each round the journal
//! is completed and assessed, the round recorded, and the next round planned or the run stopped
//! ([`crate::active`]).

use super::*;

/// An active run's round loop: after each round, complete what the journal holds, record the
/// targeted uncertainties, and plan the next round or stop ([`crate::active`]).
pub(super) struct ActiveLoop {
    pub(super) planner: crate::config::PlannerConfig,
    pub(super) motors: crate::instrument::profile::MotionProfile,
    /// The campaign's completion method: the rounds are assessed with it ([`active::assess`]).
    pub(super) method: crate::complete::Method,
    /// Every round's plan so far (measured, failed and skipped points alike).
    pub(super) planned: Vec<PlanPoint>,
}

impl ActiveLoop {
    /// After the current round: records it in the state and returns the next round's plan
    /// (written to its file and fsynced first), or `None` once the run stops measuring.
    pub(super) fn next_round(
        &mut self,
        dir: &Path,
        state: &mut RunState,
    ) -> Result<Option<Vec<PlanPoint>>, RunError> {
        let Some(a) = state.active.as_ref() else {
            return Ok(None);
        };
        if a.stop.is_some() {
            return Ok(None);
        }
        let samples = raw::read_raw(&dir.join(files::RAW), raw::Layout::Paper)
            .map_err(|e| RunError::Journal(e.into()))?;
        let limits = self.planner.limits();
        let ctx = active::Context {
            limits: &limits,
            motors: &self.motors,
            integration: self.planner.integration,
        };
        let (done, planned, reported) = (state.done, state.planned, state.instrument_secs);
        let a = state.active.as_mut().expect("checked above");
        let decision = a.close_round(
            &ctx,
            self.method,
            &samples,
            &self.planned,
            reported,
            done,
            planned,
        )?;
        let spent = a.spent(reported);
        let u = a.latest().expect("recorded").u;
        tracing::info!(
            "round {} done ({} measured, {:.2} h of {} h): {}",
            a.round,
            done,
            spent / 3600.0,
            a.hours,
            u.describe(&a.targets)
        );
        // The record is durable before the next round's plan exists: a crash between the two
        // leaves either no next plan (the choice is made again, the same from the same
        // journal) or a next plan the resume takes up, never a round without its record.
        rundir::write_state(dir, state, true).map_err(io(&dir.join(files::STATE)))?;
        let a = state.active.as_mut().expect("checked above");
        let next = match decision {
            Ok(batch) => {
                let n = a.round + 1;
                let text = crate::plan::to_text(
                    &batch,
                    &format!(
                        "round {n} of campaign {} ({} points, chosen by the active planner)",
                        state.campaign,
                        batch.len()
                    ),
                );
                crate::atomic::write(&dir.join(files::round_plan(n)), text.as_bytes())
                    .map_err(io(dir))?;
                let secs =
                    crate::plan::instrument_time(&batch, &self.motors, self.planner.integration);
                a.begin_round(secs);
                state.planned += batch.len();
                self.planned.extend(&batch);
                tracing::info!(
                    "round {n}: {} points, {secs:.0} s of instrument time",
                    batch.len()
                );
                Some(batch)
            }
            Err(stop) => {
                tracing::info!("active run stops measuring: {stop}");
                a.stop_with(stop);
                None
            }
        };
        rundir::write_state(dir, state, true).map_err(io(&dir.join(files::STATE)))?;
        Ok(next)
    }
}

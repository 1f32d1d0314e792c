//! After the acquisition: the completion, its tables, the report, the r-tables and the plots,
//! and only then `completed`.

use super::*;

/// The completions running at once in this process: one (see [`finish`]).
static COMPLETIONS: tokio::sync::Semaphore = tokio::sync::Semaphore::const_new(1);

/// After the acquisition: the completion and every output, and only then `completed`, so that
/// a kill at any moment before leaves the run `acquired` (or `interrupted`), which the next
/// resume completes ([`rundir::to_resume`]).
///
/// The completion and the outputs are made on a thread of their own, raced against `cancel`: a
/// shutdown during a long completion (seconds at fine grids) marks the run interrupted at once
/// instead of when the completion ends. That thread holds the run's lock until it ends, so no
/// other process takes the run up while it may still be writing an output (each atomically);
/// once the process exits, the thread is gone with it.
pub(super) async fn finish(
    cfg: &Config,
    campaign: &Campaign,
    dir: PathBuf,
    mut state: RunState,
    lock: rundir::RunLock,
    cancel: &CancellationToken,
) -> Result<RunOutcome, RunError> {
    state.status = Status::Acquired;
    state.message = None;
    save_state(cfg, &dir, &state)?;
    let lock = std::sync::Arc::new(lock);
    let (tx, rx) = tokio::sync::oneshot::channel();
    // One completion at a time in the process (the daemon's instruments finish their runs
    // independently): each holds its table, u and the interpolation's working set, tens of MB
    // at the default grid, and uses every core already. A run waiting here is `acquired`.
    let permit = tokio::select! {
        _ = cancel.cancelled() => None,
        p = COMPLETIONS.acquire() => p.ok(),
    };
    if let Some(permit) = permit {
        let (campaign, run_dir, mut state, lock) =
            (campaign.clone(), dir.clone(), state.clone(), lock.clone());
        std::thread::Builder::new()
            .name("completion".into())
            .spawn(move || {
                let _held = (lock, permit);
                let made = write_outputs(&campaign, &run_dir, &mut state).map(|()| state);
                let _ = tx.send(made);
            })
            .map_err(io(&dir))?;
    }
    // Biased: cancelled while waiting for the permit, `tx` is gone unsent, and that must read
    // as the interruption it is, not as a completion lost.
    let made = tokio::select! {
        biased;
        _ = cancel.cancelled() => None,
        r = rx => Some(r),
    };
    let failed = |mut state: RunState, status: Status, e: RunError| {
        state.status = status;
        state.message = Some(e.to_string());
        save_state(cfg, &dir, &state)?;
        Err(e)
    };
    match made {
        None => {
            let e = RunError::Interrupted {
                campaign: campaign.name.clone(),
                config: cfg.source.clone(),
            };
            failed(state, Status::Interrupted, e)
        }
        Some(Err(_)) => {
            let e = RunError::CompletionLost;
            failed(state, Status::Failed, e)
        }
        Some(Ok(Err(e))) => failed(state, Status::Failed, e),
        Some(Ok(Ok(mut done))) => {
            done.status = Status::Completed;
            done.message = None;
            done.finished = Some(jiff::Timestamp::now());
            save_state(cfg, &dir, &done)?;
            Ok(RunOutcome { dir, state: done })
        }
    }
}

/// The completion's tables, the report, the r-tables and the plots, each durable when this
/// returns (the plots, which elsewhere are rebuilt at will, are fsynced here: the run is marked
/// completed next).
pub(super) fn write_outputs(
    campaign: &Campaign,
    dir: &Path,
    state: &mut RunState,
) -> Result<(), RunError> {
    let (table, u, samples) = complete_run(campaign, dir, state)?;
    write_report(dir, state, &table, u.as_ref())?;
    let rtable = crate::road::RTable::of(&|a, b, c| table.lookup(a, b, c));
    let rtable_path = dir.join(files::RTABLE);
    crate::atomic::write(&rtable_path, rtable.to_text().as_bytes()).map_err(io(&rtable_path))?;
    let q0 = crate::road::q0(&|a, b, c| table.lookup(a, b, c));
    let rtb_path = dir.join(files::RTB);
    crate::formats::rtb::write(&rtb_path, &rtable, q0, &campaign.sample).map_err(io(&rtb_path))?;
    // Plots are a convenience: a failure is logged, the run is completed all the same.
    let plots = dir.join(files::PLOTS);
    let mut pngs = match crate::plot::write_all_with(&plots, &table, u.as_ref(), &samples) {
        Ok(p) => p,
        Err(e) => {
            tracing::warn!("plots not written: {e}");
            Vec::new()
        }
    };
    if let Some(a) = state.active.as_ref().filter(|a| !a.rounds.is_empty()) {
        let path = plots.join(files::ROUNDS_PLOT);
        let written = crate::plot::rounds_png(a)
            .map_err(|e| e.to_string())
            .and_then(|png| crate::atomic::write_fast(&path, &png).map_err(|e| e.to_string()));
        match written {
            Ok(()) => pngs.push(path),
            Err(e) => tracing::warn!("{}: not written: {e}", path.display()),
        }
    }
    // The page embeds the plots: written after them, the last output before `completed`.
    let html_path = dir.join(files::REPORT_HTML);
    let indicators = crate::road::Indicators::of_table(&table);
    let indicators_u = u
        .as_ref()
        .map(|u| crate::road::Indicators::uncertainty_of(&table, u));
    let rho: Vec<(f64, f64)> = table.ti.iter().copied().zip(table.rho_all()).collect();
    let html = crate::report_html::render(&crate::report_html::ReportInput {
        state,
        indicators: &indicators,
        indicators_u: indicators_u.as_ref(),
        rtable: &rtable,
        rho: &rho,
        dir,
    });
    crate::atomic::write(&html_path, html.as_bytes()).map_err(io(&html_path))?;
    if !pngs.is_empty() {
        let synced = pngs
            .iter()
            .try_for_each(|p| std::fs::File::open(p)?.sync_all())
            .and_then(|()| crate::atomic::sync_dir(&plots));
        if let Err(e) = synced {
            tracing::warn!("{}: not synced: {e}", plots.display());
        }
    }
    Ok(())
}

/// The completed table, its per-cell uncertainty (for methods that state one), and the raw
/// samples it was made from.
pub(super) type Completed = (BrdfTable, Option<BrdfTable>, Vec<Sample>);

/// Completes the run's journal into its tables; returns the table, its uncertainty and the raw
/// samples for the report and the plots.
pub(super) fn complete_run(
    campaign: &Campaign,
    dir: &Path,
    state: &mut RunState,
) -> Result<Completed, RunError> {
    let raw_path = dir.join(files::RAW);
    let samples =
        raw::read_raw(&raw_path, raw::Layout::Paper).map_err(|e| RunError::Journal(e.into()))?;
    let options = Options {
        method: campaign.completion.method,
        grid: campaign.completion.grid.clone(),
    };
    // The campaign's readings, recorded next to the journal (where `gonio complete` of the run
    // directory finds them); without any, a readings file put there by hand.
    let readings_path = dir.join(crate::readings::FILE_NAME);
    let readings = match &campaign.readings {
        Some(v) => {
            if !v.is_empty() {
                crate::atomic::write(&readings_path, crate::readings::to_file(v).as_bytes())
                    .map_err(io(&readings_path))?;
            }
            v.clone()
        }
        None => crate::readings::gather(&raw_path, &[])
            .map_err(|e| RunError::Readings(e.to_string()))?,
    };
    let started = Instant::now();
    let tab = tabulate::tabulate(&samples);
    let (done, fused) = complete::complete_with_readings(&tab, &options, None, &readings)?;
    let seconds = started.elapsed().as_secs_f64();
    for w in &done.warnings {
        tracing::warn!("completion: {w}");
    }
    // ρ(θi) once, the TIS of both BSDF files.
    let rho = done.table.rho_all();
    let (bsdf_path, tsv_path) = (dir.join(files::BSDF), dir.join(files::TSV));
    bsdf::write_with_tis(&bsdf_path, &done.table, "Measured", &rho).map_err(io(&bsdf_path))?;
    tsv::write_with(&tsv_path, &done.table, done.u.as_ref()).map_err(io(&tsv_path))?;
    if campaign.completion.zemax {
        let zemax = dir.join(files::ZEMAX);
        crate::formats::zemax::write_with_tis(&zemax, &done.table, "Measured", &rho)
            .map_err(io(&zemax))?;
    }
    if campaign.completion.radiance {
        let xml = dir.join(files::RADIANCE);
        crate::formats::radiance::write(&xml, &done.table, &campaign.sample).map_err(io(&xml))?;
    }
    state.completion = Some(CompletionSummary {
        method: campaign.completion.method,
        cells: done.table.len(),
        // In the state as the sentences they print: a record read back by later versions.
        warnings: done.warnings.iter().map(ToString::to_string).collect(),
        seconds,
        noise: tab.noise,
        readings: fused
            .iter()
            .map(|o| crate::rundir::ReadingRecord {
                reading: o.reading.to_text(),
                before: o.before,
                after: o.after,
                u_before: o.u_before,
                u_after: o.u_after,
                residual_u: o.z_after,
                through: o.mechanism.describe().to_string(),
            })
            .collect(),
    });
    Ok((done.table, done.u, samples))
}

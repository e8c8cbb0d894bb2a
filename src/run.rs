//! The run loop: outputs at their times, progress, sanity checks, summary and plots.

use crate::case::Setup;
use crate::io::checkpoint::{Checkpoint, CheckpointError, CheckpointWriter};
use crate::io::plots::{self, Panel, Slice};
use crate::io::vtk::{self, CellArray, Collection, PointArray, Width};
use crate::io::{Metrics, MetricsCsv};
use crate::restart::{case_differences, ResumeError};
use crate::simulation::{DriveEnd, DriveError, SimError, Simulation};
use serde::Serialize;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How to run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Replace keyhole's outputs in a non-empty folder.
    pub overwrite: bool,
    /// Print progress (a bar on a terminal, log lines otherwise).
    pub progress: bool,
    /// Continue the run in `out` from its `checkpoint.bin` instead of starting at t = 0.
    pub resume: bool,
    /// Stop with a checkpoint after the first step past this much wall time, s.
    pub wall_limit: Option<f64>,
    /// When progress goes to a log (stderr is not a terminal): a progress line at most this
    /// often between the lines of the outputs, wall-clock s (0: after every step; `None`:
    /// only at the outputs).
    pub log_every: Option<f64>,
}

/// Set (by the command line's Ctrl-C / SIGTERM handler) to stop every run at its next step
/// with a checkpoint.
pub static STOP_REQUESTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Why a run stopped before its end with a checkpoint to resume from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// `--wall-limit` was reached.
    WallLimit,
    /// Ctrl-C or SIGTERM.
    Interrupt,
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            StopReason::WallLimit => "the wall-time limit (--wall-limit) was reached",
            StopReason::Interrupt => "interrupted (Ctrl-C or SIGTERM)",
        })
    }
}

/// Why a run stopped early.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("output folder {0} is not empty: pass --overwrite to replace keyhole's outputs in it, or choose another --out")]
    OutputNotEmpty(PathBuf),
    #[error("cannot write {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("cannot write plot {path}: {message}")]
    Plot { path: PathBuf, message: String },
    #[error("simulation stopped: {0} (the last good fields were written to {1})")]
    Sim(SimError, PathBuf),
    #[error("cannot resume from {path}: {source}")]
    Resume { path: PathBuf, source: ResumeError },
    #[error("stopped at t = {time:.6e} s (step {step}) before the end: {reason}; {}", match .checkpoint {
        Some(p) => format!("continue with `keyhole run --out {} --resume`", p.parent().map_or_else(|| ".".into(), |d| d.display().to_string())),
        None => "no checkpoint was written (output.checkpoint = false), so the run cannot be continued".into(),
    })]
    Stopped { time: f64, step: u64, reason: StopReason, checkpoint: Option<PathBuf> },
}

impl RunError {
    /// Process exit code (DESIGN.md §3): 2 bad input or usage, 1 simulation failure.
    pub fn exit_code(&self) -> i32 {
        match self {
            RunError::OutputNotEmpty(_) | RunError::Resume { .. } => 2,
            // a planned stop is a success; an interrupted process exits as shells expect
            RunError::Stopped { reason: StopReason::WallLimit, .. } => 0,
            RunError::Stopped { reason: StopReason::Interrupt, .. } => 130,
            _ => 1,
        }
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io { path: path.to_path_buf(), source }
}

/// One stage of the timing table.
/// Iterations of the flow's linear solves over the run.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct FlowIterations {
    /// MG-PCG iterations of the three viscous (momentum) solves together.
    pub viscous: u64,
    /// MG-PCG iterations of the pressure solves.
    pub pressure: u64,
}

#[derive(Clone, Debug, Serialize)]
pub struct StageTime {
    pub stage: String,
    pub seconds: f64,
    pub share: f64,
}

/// `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct RunSummary {
    pub title: String,
    pub keyhole_version: String,
    pub cells: usize,
    pub steps: u64,
    pub simulated_time_s: f64,
    pub wall_seconds: f64,
    pub cell_steps_per_s: f64,
    pub threads: usize,
    #[serde(rename = "final")]
    pub final_metrics: Metrics,
    #[serde(rename = "max")]
    pub max_metrics: Metrics,
    pub stages: Vec<StageTime>,
    pub linear_solves: u64,
    pub linear_iterations: u64,
    pub enthalpy_iterations: u64,
    pub step_retries: u64,
    /// The retried steps by what failed: `energy_solve`, `pressure_solve`,
    /// `volume_fraction`, `velocity`, `temperature` (they add up to `step_retries`, but
    /// after a resume from a checkpoint written before they were counted).
    pub step_retry_causes: crate::simulation::RetryCauses,
    /// The steps, counted by what set their size: `max_dt`, the Courant limits of the metal's
    /// cells and of the gas's (`max_courant`, `max_gas_courant`), the capillary limit, a
    /// prescribed flow's Courant limit, the beam's travel, landing on outputs and corners.
    pub step_limits: crate::simulation::StepLimitCounts,
    /// MG-PCG iterations of the flow's viscous (all components) and pressure solves, when
    /// the flow is solved.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub flow_iterations: Option<FlowIterations>,
    /// With flow.momentum_advection = "conservative": the momentum updates of faces of
    /// metal (start density above 1 % of the metal's) by the conservative transport and by
    /// its semi-Lagrangian fallback, in this run (from its start or its resume).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub conservative_momentum_faces: Option<[u64; 2]>,
    /// The MULES sub-steps' rows of cells worked and skipped in this run (from its start or
    /// its resume): the rows without the phase are left out (vof::mules).
    pub mules_rows: crate::vof::MulesRows,
    /// Metal and vapour volume that left through outflow faces, m³ (the mass errors count it).
    pub outflow_volume_m3: [f64; 2],
    /// Metal volume evaporated and vapour volume it formed since t = 0, m³ (Eqs. 2, 19).
    pub evaporated_volume_m3: [f64; 2],
    /// Metal and vapour volume clipped by the VOF schemes' last-resort bounding since t = 0,
    /// m³ (positive: added); part of the mass errors.
    pub clipped_volume_m3: [f64; 2],
    /// The energy budget since t = 0, J: initial enthalpy, laser energy incident and
    /// absorbed, surface losses (convection, radiation, evaporative cooling), net conduction
    /// in through fixed-temperature faces, enthalpy out through open faces, the evaporated
    /// metal's enthalpy beyond the vapour's, viscous dissipation, and the enthalpy the VOF
    /// bounding gave (not a source: part of the energy error).
    pub energy_budget_j: crate::state::EnergyBudget,
    pub warnings: Vec<String>,
    /// The grains, when the case has `[powder]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub powder: Option<PowderSummary>,
    /// The ray tracer's last trace, when the laser is ray-traced.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ray_tracing: Option<RaySummary>,
}

/// The `ray_tracing` section of `summary.json`: the last trace of the run.
#[derive(Clone, Debug, Serialize)]
pub struct RaySummary {
    /// Rays launched (interface cells of the beam columns).
    pub rays: usize,
    /// Incidences (first hits and reflections).
    pub incidences: usize,
    /// Rays stopped by the bounce or length caps.
    pub capped: usize,
    /// Incidences at cells without a gradient (normal taken along the ray).
    pub degenerate_normals: usize,
    /// Pieces split off reflected rays at thin cells (each intercepts its share of the ray).
    pub thin_splits: usize,
    /// Mean wall time of the laser stage per step, s.
    pub seconds_per_step: f64,
}

/// The `powder` section of `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct PowderSummary {
    /// How the bed at t = 0 was made.
    pub bed: crate::dem::bed::BedReport,
    /// Grains at the end.
    pub grains_final: usize,
    /// Grains removed during the run because they left the domain.
    pub removed: u64,
    /// DEM steps of the run (after the bed was made).
    pub dem_steps: u64,
    /// DEM time step limit, s.
    pub dem_dt_s: f64,
    /// Grain-steps per second of the run's DEM stage.
    pub particle_steps_per_s: f64,
    /// Kinetic energy of the grains at the end (translation + rotation), J.
    pub final_kinetic_energy_j: f64,
    /// Solid fraction of the layer box at the end (0 without a layer thickness).
    pub final_solid_fraction: f64,
}

/// Files keyhole writes into an output folder (removed first under `--overwrite`).
const OUTPUTS: [&str; 12] = [
    "case.resolved.toml",
    "fields.pvd",
    "fields",
    "metrics.csv",
    "summary.json",
    "plots",
    "particles.pvd",
    "particles",
    "particles.csv",
    "rays",
    CHECKPOINT,
    "checkpoint.bin.partial",
];

/// The checkpoint's file name in the output folder.
pub const CHECKPOINT: &str = "checkpoint.bin";

/// The resolved case (TOML) a run writes to `case.resolved.toml` and its checkpoints.
fn resolved_case(setup: &Setup) -> String {
    toml::to_string_pretty(&setup.case).unwrap_or_default()
}

/// The resolved case of the checkpoint in output folder `out` (to resume without naming
/// the case file again).
pub fn checkpoint_case(out: &Path) -> Result<String, RunError> {
    let path = out.join(CHECKPOINT);
    let c = read_checkpoint(&path)?;
    c.text("case.resolved").map(str::to_string).map_err(|e| RunError::Resume { path, source: e.into() })
}

fn read_checkpoint(path: &Path) -> Result<Checkpoint, RunError> {
    if !path.exists() {
        let source = ResumeError::Checkpoint(CheckpointError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::new(
                std::io::ErrorKind::NotFound,
                "no checkpoint there (was the run started with output.checkpoint = false, or in another --out?)",
            ),
        });
        return Err(RunError::Resume { path: path.to_path_buf(), source });
    }
    Checkpoint::read(path).map_err(|e| RunError::Resume { path: path.to_path_buf(), source: e.into() })
}

/// The checkpoint of `out` that `setup` may continue: same case up to the numerical and
/// output controls, not yet at its end.
fn checkpoint_to_resume(setup: &Setup, out: &Path) -> Result<Checkpoint, RunError> {
    let path = out.join(CHECKPOINT);
    let fail = |source: ResumeError| RunError::Resume { path: path.clone(), source };
    let c = read_checkpoint(&path)?;
    let saved = c.text("case.resolved").map_err(|e| fail(e.into()))?;
    let differences = case_differences(&crate::restart::as_read_now(saved), &resolved_case(setup)).map_err(fail)?;
    if !differences.is_empty() {
        return Err(fail(ResumeError::CaseChanged(differences)));
    }
    let time = c.f64("clock.time").map_err(|e| fail(e.into()))?;
    let end = setup.case.time.end;
    if time >= end * (1.0 - 1e-12) {
        return Err(fail(ResumeError::AlreadyFinished { time, end }));
    }
    Ok(c)
}

/// Creates the output folder, refusing a non-empty one unless `overwrite`.
pub fn prepare_output(out: &Path, overwrite: bool) -> Result<(), RunError> {
    if out.exists() {
        let non_empty = std::fs::read_dir(out).map_err(io_err(out))?.next().is_some();
        if non_empty && !overwrite {
            return Err(RunError::OutputNotEmpty(out.to_path_buf()));
        }
        for name in OUTPUTS {
            let p = out.join(name);
            if p.is_dir() {
                std::fs::remove_dir_all(&p).map_err(io_err(&p))?;
            } else if p.exists() {
                std::fs::remove_file(&p).map_err(io_err(&p))?;
            }
        }
    }
    std::fs::create_dir_all(out).map_err(io_err(out))
}

/// The two sections through the beam kept for plots.
struct Sections {
    time: f64,
    xz_t: Slice,
    xz_a: Slice,
    yz_t: Slice,
    yz_a: Slice,
}

/// Runs a validated case to its end, writing every output.
pub fn run(setup: Setup, opts: &RunOptions) -> Result<RunSummary, RunError> {
    let out = opts.out.clone();
    let checkpoint = if opts.resume {
        Some(checkpoint_to_resume(&setup, &out)?)
    } else {
        prepare_output(&out, opts.overwrite)?;
        None
    };
    let resolved = resolved_case(&setup);
    let header = format!(
        "# Resolved by keyhole {}: every value this run used, defaults filled in (SI units).\n# Re-run with: keyhole run case.resolved.toml\n\n",
        env!("CARGO_PKG_VERSION")
    );
    let p = out.join("case.resolved.toml");
    if checkpoint.is_none() {
        std::fs::write(&p, header.clone() + &resolved).map_err(io_err(&p))?;
    }
    for w in &setup.warnings {
        eprintln!("warning: {w}");
    }
    let wall = Instant::now();
    let log_bed = opts.progress;
    // a resumed run takes its grains from the checkpoint instead of generating the bed
    let resuming = checkpoint.is_some();
    let mut sim = if resuming {
        Simulation::to_resume(setup)
    } else {
        Simulation::new_with_log(setup, &mut |line: &str| {
            if log_bed {
                eprintln!("powder bed: {line}");
            }
        })
    };
    if let (Some(d), true, false) = (&sim.dem, opts.progress, resuming) {
        let b = &d.bed;
        eprintln!(
            "powder bed: {} grains ({} inserted, {} struck off, {} not placed, {} left the domain), {} DEM steps, {:.3e} s simulated, {:.1} s wall, solid fraction {:.4}{}",
            b.grains,
            b.inserted,
            b.struck_off,
            b.not_placed,
            b.left_domain,
            b.steps,
            b.simulated_s,
            b.wall_s,
            b.solid_fraction,
            if b.settled { "" } else { " (not settled within powder.settle_time)" }
        );
    }
    // fields only when a field is solved
    let fields = sim.setup.case.output.fields && sim.solves_fields();
    let grains = sim.dem.is_some();
    let width = match sim.setup.case.output.precision {
        crate::case::Precision::Single => Width::F32,
        crate::case::Precision::Double => Width::F64,
    };
    if fields {
        let d = out.join("fields");
        std::fs::create_dir_all(&d).map_err(io_err(&d))?;
    }
    if grains {
        let d = out.join("particles");
        std::fs::create_dir_all(&d).map_err(io_err(&d))?;
    }
    // a resumed run reads the whole checkpoint before it writes anything
    let resumed = match checkpoint {
        Some(c) => {
            let path = out.join(CHECKPOINT);
            let fail = |e: CheckpointError| RunError::Resume { path: path.clone(), source: e.into() };
            sim.load_state(&c).map_err(fail)?;
            let outputs = ResumedOutputs::read(&c, &sim, fields).map_err(fail)?;
            let version = c.text("keyhole_version").unwrap_or("unknown");
            if version != env!("CARGO_PKG_VERSION") {
                let w = format!("the checkpoint was written by keyhole {version}, and this is {}", env!("CARGO_PKG_VERSION"));
                eprintln!("warning: {w}");
                sim.setup.warnings.push(w);
            }
            std::fs::write(&p, header + &resolved).map_err(io_err(&p))?;
            Some(outputs)
        }
        None => None,
    };
    // (after the checkpoint: a resumed run's bed report is the checkpoint's)
    if let Some(d) = &sim.dem {
        if !d.bed.settled {
            sim.setup.warnings.push(format!(
                "the powder bed did not settle below powder.settle_energy = {} J/kg within powder.settle_time (final {:.3e} J/kg)",
                sim.setup.case.powder.as_ref().map_or(0.0, |p| p.settle_energy),
                d.bed.specific_kinetic_energy
            ));
        }
        if d.bed.not_placed > 0 {
            sim.setup.warnings.push(format!("{} grains of the powder found no room when inserted", d.bed.not_placed));
        }
    }
    let p = out.join("metrics.csv");
    let csv = MetricsCsv::create(&p).map_err(io_err(&p))?;
    let mut outputs = Outputs {
        out: out.clone(),
        fields,
        width,
        pvd: Collection::new(out.join("fields.pvd")),
        ppvd: Collection::new(out.join("particles.pvd")),
        csv,
        rows: Vec::new(),
        sections: Vec::new(),
        logged_limits: sim.totals.step_limits,
        log: false,
        checkpoints: sim.setup.case.output.checkpoint,
        last_checkpoint: Instant::now(),
        wall_before: 0.0,
        wall,
        case: resolved.clone(),
    };
    if let Some(r) = resumed {
        outputs.resume(r, grains)?;
        if opts.progress {
            eprintln!(
                "resuming from {} at t = {:.3} µs (step {}, output {}), {:.1} s of wall time before; outputs every {:.3} µs to {:.3} µs",
                out.join(CHECKPOINT).display(),
                sim.state.time * 1e6,
                sim.state.step,
                outputs.rows.len() - 1,
                outputs.wall_before,
                sim.setup.output_every * 1e6,
                sim.end_time() * 1e6
            );
        }
    }
    let mut progress = Progress::new(opts.progress, sim.end_time(), (sim.state.time, sim.state.step), opts.log_every, sim.totals.retries);
    outputs.log = opts.progress && !progress.is_bar();
    let limit = opts.wall_limit;
    let leg = Instant::now();
    let mut reason = None;
    let should_stop = |_: &Simulation| {
        reason = if STOP_REQUESTED.load(std::sync::atomic::Ordering::Relaxed) {
            Some(StopReason::Interrupt)
        } else if limit.is_some_and(|l| leg.elapsed().as_secs_f64() >= l) {
            Some(StopReason::WallLimit)
        } else {
            None
        };
        reason.is_some()
    };
    let result = sim.drive_from(resuming, |sim| outputs.emit(sim), |sim| progress.update(sim), should_stop);
    if let (Ok(DriveEnd::Stopped), Some(reason)) = (&result, reason) {
        progress.finish();
        // the state after the last step: a resumed run goes on from it to the same outputs
        let checkpoint = outputs.checkpoints.then(|| out.join(CHECKPOINT));
        if let Some(path) = &checkpoint {
            outputs.checkpoint(&sim).write(path).map_err(io_err(path))?;
        }
        return Err(RunError::Stopped { time: sim.state.time, step: sim.state.step, reason, checkpoint });
    }
    let Outputs { pvd, rows, sections, wall_before, .. } = outputs;
    match result {
        Ok(_) => {}
        Err(DriveError::Output(e)) => {
            progress.finish();
            return Err(e);
        }
        Err(DriveError::Sim(e)) => {
            progress.finish();
            // `drive` restored the last good state: write it before stopping.
            let path = out.join("fields").join(format!("fields_{:04}_last_good.vti", pvd.len()));
            if fields {
                write_fields(&sim, &path, width).map_err(io_err(&path))?;
            }
            return Err(RunError::Sim(e, path));
        }
    }
    progress.finish();
    let clock = Instant::now();
    if let Some(d) = &sim.dem {
        let p = out.join("particles.csv");
        write_particles_csv(&d.engine.particles, &p).map_err(io_err(&p))?;
    }
    sim.timers.add("output", clock);
    let clock = Instant::now();
    if sim.setup.case.output.plots {
        write_plots(&sim, &out, &rows, &sections)?;
    }
    sim.timers.add("plots", clock);
    let wall_seconds = wall_before + wall.elapsed().as_secs_f64();
    let total_stage: f64 = sim.timers.stages.iter().map(|s| s.1.as_secs_f64()).sum();
    let mut stages: Vec<StageTime> = sim
        .timers
        .stages
        .iter()
        .map(|(n, d)| StageTime { stage: n.to_string(), seconds: d.as_secs_f64(), share: d.as_secs_f64() / total_stage.max(1e-30) })
        .collect();
    // The energy stage broken down (its parts sum to slightly less than the stage).
    let t = sim.thermal_times();
    for (name, secs) in [
        ("energy: conductances", t.faces),
        ("energy: assembly", t.cells),
        ("energy: multigrid setup", t.setup),
        ("energy: linear solve", t.solve),
        ("energy: enthalpy update", t.update),
    ] {
        stages.push(StageTime { stage: name.into(), seconds: secs, share: secs / total_stage.max(1e-30) });
    }
    // The flow stage broken down likewise.
    if sim.flow.is_some() {
        let f = sim.flow_times;
        for (name, secs) in [
            ("momentum + pressure: forces and pressure operator", f.forces),
            ("momentum + pressure: viscous predictor", f.predictor),
            ("momentum + pressure: projection", f.projection),
        ] {
            stages.push(StageTime { stage: name.into(), seconds: secs, share: secs / total_stage.max(1e-30) });
        }
    }
    let cells = sim.setup.grid.cells();
    let final_metrics = *rows.last().expect("at least the initial row");
    let max_metrics = rows.iter().fold(rows[0], |a, r| a.max(r));
    let summary = RunSummary {
        title: sim.setup.case.title.clone(),
        keyhole_version: env!("CARGO_PKG_VERSION").into(),
        cells,
        steps: sim.state.step,
        simulated_time_s: sim.state.time,
        wall_seconds,
        cell_steps_per_s: cells as f64 * sim.state.step as f64 / wall_seconds.max(1e-30),
        threads: rayon::current_num_threads(),
        final_metrics,
        max_metrics,
        stages,
        linear_solves: sim.totals.linear_solves,
        linear_iterations: sim.totals.linear_iterations,
        flow_iterations: sim
            .flow
            .as_ref()
            .map(|_| FlowIterations { viscous: sim.flow_times.viscous_iterations, pressure: sim.flow_times.pressure_iterations }),
        conservative_momentum_faces: sim.flow.as_ref().filter(|f| f.params.conservative_momentum).map(|f| f.conservative_faces()),
        enthalpy_iterations: sim.totals.enthalpy_iterations,
        step_retries: sim.totals.retries,
        step_retry_causes: sim.totals.retry_causes,
        step_limits: sim.totals.step_limits,
        mules_rows: sim.vof.mules_rows(),
        outflow_volume_m3: sim.state.outflow_volume,
        evaporated_volume_m3: [sim.state.evaporated_volume, sim.state.vapor_formed_volume],
        clipped_volume_m3: sim.state.clipped_volume,
        energy_budget_j: sim.state.budget,
        warnings: sim.setup.warnings.clone(),
        ray_tracing: sim.setup.laser.as_ref().filter(|l| matches!(l.beam.absorption, crate::laser::SurfaceAbsorption::RayTracing(_))).map(
            |_| {
                let r = sim.ray_stats;
                let secs = sim.timers.stages.iter().find(|s| s.0 == "laser").map_or(0.0, |s| s.1.as_secs_f64());
                RaySummary {
                    rays: r.rays,
                    incidences: r.hits,
                    capped: r.capped,
                    degenerate_normals: r.degenerate,
                    thin_splits: r.split,
                    seconds_per_step: secs / (sim.state.step.max(1) as f64),
                }
            },
        ),
        powder: sim.dem.as_ref().map(|d| {
            let dem_secs = sim.timers.stages.iter().find(|s| s.0 == "DEM").map_or(0.0, |s| s.1.as_secs_f64());
            let spec = sim.setup.powder.as_ref();
            let final_solid_fraction = match spec {
                Some(s) if s.thickness > 0.0 => {
                    let [[x0, y0], [x1, y1]] = s.region;
                    crate::dem::measure::solid_fraction(&d.engine.particles, [x0, y0, s.plate], [x1, y1, s.plate + s.thickness], 1_000_000)
                }
                _ => 0.0,
            };
            PowderSummary {
                bed: d.bed.clone(),
                grains_final: d.engine.len(),
                removed: d.removed(),
                dem_steps: d.engine.stats.steps - d.steps_before,
                dem_dt_s: d.dt,
                particle_steps_per_s: (d.engine.stats.particle_steps - d.particle_steps_before) as f64 / dem_secs.max(1e-30),
                final_kinetic_energy_j: d.engine.particles.translational_energy() + d.engine.particles.rotational_energy(),
                final_solid_fraction,
            }
        }),
    };
    let p = out.join("summary.json");
    std::fs::write(&p, serde_json::to_string_pretty(&summary).unwrap_or_default()).map_err(io_err(&p))?;
    Ok(summary)
}

/// Writes the fields of the current state to one `.vti` file.
fn write_fields(sim: &Simulation, path: &Path, width: Width) -> std::io::Result<()> {
    let s = &sim.state;
    let g = &sim.setup.grid;
    let thermal = sim.setup.case.physics.thermal;
    let mut liquid = Vec::new();
    if thermal {
        let table = &sim.tables.metal;
        liquid = g.zeros();
        for k in 0..g.n[2] {
            for j in 0..g.n[1] {
                for c in g.row(j, k) {
                    liquid[c] = if s.metal[c] > 0.0 { table.liquid_fraction(s.temperature[c]) } else { 0.0 };
                }
            }
        }
    }
    let h = &s.history;
    let moving = sim.prescribed.is_some() || sim.flow.is_some();
    let velocity = if moving { crate::flow::cell_velocity(g, &s.flux) } else { [Vec::new(), Vec::new(), Vec::new()] };
    let mut arrays = Vec::new();
    if thermal {
        arrays.push(CellArray::Scalar("temperature", &s.temperature));
    }
    arrays.extend([CellArray::Scalar("metal", &s.metal), CellArray::Scalar("vapor", &s.vapor), CellArray::Scalar("gas", &s.gas)]);
    if thermal {
        // an isothermal run has no temperature, melt or laser fields to show
        arrays.extend([
            CellArray::Scalar("liquid_fraction", &liquid),
            CellArray::Scalar("laser_heat", &s.laser_heat),
            CellArray::Scalar("peak_temperature", &h.peak_temperature),
            CellArray::Scalar("solidification_time", &h.solidified_at),
            CellArray::Scalar("solidification_gradient", &h.gradient),
            CellArray::Scalar("solidification_cooling_rate", &h.cooling_rate),
        ]);
    }
    if moving {
        arrays.push(CellArray::Vector("velocity", [&velocity[0], &velocity[1], &velocity[2]]));
    }
    if let Some(f) = &sim.flow {
        arrays.push(CellArray::Scalar("pressure", &s.pressure));
        arrays.push(CellArray::Scalar("curvature", &f.curvature));
    }
    // evaporation: the regions of Fig. 2B (5 vaporised metal, 4 inner boundary, 3 generated
    // vapour, 0 elsewhere) and the metal's mass loss rate, kg/(m³ s)
    let region: Vec<f64> = sim.evaporation.as_ref().map_or(Vec::new(), |e| e.region.iter().map(|&r| r as f64).collect());
    if let Some(e) = &sim.evaporation {
        arrays.push(CellArray::Scalar("evaporation_region", &region));
        arrays.push(CellArray::Scalar("evaporation_rate", &e.metal_loss));
    }
    vtk::write_vti(path, g, &arrays, width)
}

/// Writes the grains as `.vtp` (position, radius, velocity, angular velocity, temperature,
/// id): in ParaView, apply Glyph (sphere, scale array "radius", scale factor 2).
fn write_particles(p: &crate::dem::Particles, path: &Path) -> std::io::Result<()> {
    vtk::write_vtp(
        path,
        &p.pos,
        &[
            PointArray::Scalar("radius", &p.radius),
            PointArray::Vector("velocity", &p.vel),
            PointArray::Vector("angular_velocity", &p.omega),
            PointArray::Scalar("temperature", &p.temperature),
            PointArray::Id("id", &p.id),
        ],
    )
}

/// Column names of `particles.csv` (SI units).
pub const PARTICLE_COLUMNS: [&str; 12] = ["id", "x", "y", "z", "radius", "vx", "vy", "vz", "wx", "wy", "wz", "temperature"];

/// Writes `particles.csv`: one grain per row, [`PARTICLE_COLUMNS`], SI units (m, m/s,
/// rad/s, K). It can be read back with `powder.csv`.
pub fn write_particles_csv(p: &crate::dem::Particles, path: &Path) -> std::io::Result<()> {
    use std::io::Write;
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "{}", PARTICLE_COLUMNS.join(","))?;
    for i in 0..p.len() {
        let (x, v, o) = (p.pos[i], p.vel[i], p.omega[i]);
        writeln!(
            w,
            "{},{:.12e},{:.12e},{:.12e},{:.12e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.6e}",
            p.id[i], x[0], x[1], x[2], p.radius[i], v[0], v[1], v[2], o[0], o[1], o[2], p.temperature[i]
        )?;
    }
    w.flush()
}

/// What the run loop writes at output times, and what it keeps for the summary and plots.
struct Outputs {
    out: PathBuf,
    /// Whether fields are written.
    fields: bool,
    width: Width,
    pvd: Collection,
    ppvd: Collection,
    csv: MetricsCsv,
    /// The metrics of every output so far.
    rows: Vec<Metrics>,
    /// The sections of every output so far (plots).
    sections: Vec<Sections>,
    /// The step limits at the last log line.
    logged_limits: crate::simulation::StepLimitCounts,
    /// Log a line per output.
    log: bool,
    /// Whether checkpoints are written.
    checkpoints: bool,
    last_checkpoint: Instant,
    /// Wall time of the run before this process (earlier legs of a resumed run), s.
    wall_before: f64,
    /// Start of this process's part of the run.
    wall: Instant,
    /// The resolved case, for the checkpoints.
    case: String,
}

/// What a checkpoint holds of the outputs up to its time.
struct ResumedOutputs {
    /// The metrics of every output.
    rows: Vec<Metrics>,
    /// The plot sections of every output.
    sections: Vec<Sections>,
    /// Wall time of the run up to the checkpoint, s.
    wall_before: f64,
}

impl ResumedOutputs {
    /// Reads them from checkpoint `c` of simulation `sim` (which run writes fields).
    fn read(c: &Checkpoint, sim: &Simulation, fields: bool) -> Result<ResumedOutputs, CheckpointError> {
        let values = c.f64s("run.metrics")?;
        // checkpoints before the columns were counted have the 26 of then
        let columns = match c.u64("run.metrics_columns") {
            Ok(n) => n as usize,
            Err(CheckpointError::Missing(_)) => crate::io::METRIC_COLUMNS_BEFORE_BEAM_DEPTH,
            Err(e) => return Err(e),
        };
        if values.is_empty()
            || !(crate::io::METRIC_COLUMNS_BEFORE_BEAM_DEPTH..=crate::io::METRIC_COUNT).contains(&columns)
            || values.len() % columns != 0
        {
            return Err(CheckpointError::Invalid {
                name: "run.metrics".into(),
                what: format!("{} values is not a whole number of rows of {columns}", values.len()),
            });
        }
        let rows: Vec<Metrics> = values
            .chunks_exact(columns)
            .map(|v| {
                let mut row = [f64::NAN; crate::io::METRIC_COUNT];
                row[..columns].copy_from_slice(v);
                Metrics::from_values(&row)
            })
            .collect();
        let frames = c.u64("run.frames")? as usize;
        if fields && frames != rows.len() {
            return Err(CheckpointError::Invalid {
                name: "run.frames".into(),
                what: format!("{frames} field frames for {} outputs", rows.len()),
            });
        }
        // the sections: xz are nx × nz, yz ny × nz
        let times = c.f64s("run.sections.time")?;
        let g = &sim.setup.grid;
        let (n, b) = (g.n, g.bounds());
        let mut parts = Vec::new();
        for (name, _) in SECTION_PARTS {
            let per = if name.starts_with("xz") { n[0] * n[2] } else { n[1] * n[2] };
            parts.push((c.f64s_of(&format!("run.sections.{name}"), per * times.len())?, per));
        }
        let sections = times
            .iter()
            .enumerate()
            .map(|(q, &time)| {
                let slice = |p: usize, axis: usize| {
                    let (v, per) = parts[p];
                    Slice { nx: n[axis], ny: n[2], x_range: b[axis], y_range: b[2], values: v[q * per..(q + 1) * per].to_vec() }
                };
                Sections { time, xz_t: slice(0, 0), xz_a: slice(1, 0), yz_t: slice(2, 1), yz_a: slice(3, 1) }
            })
            .collect();
        Ok(ResumedOutputs { rows, sections, wall_before: c.f64("run.wall_seconds")? })
    }
}

impl Outputs {
    /// Writes one output: metrics row, fields frame, grains frame, rays, plot sections, and
    /// a checkpoint when one is due (`output.checkpoint_interval` of wall time since the
    /// last, or the end of the run).
    fn emit(&mut self, sim: &mut Simulation) -> Result<(), RunError> {
        let clock = Instant::now();
        let out = self.out.clone();
        let m = sim.metrics();
        let p = out.join("metrics.csv");
        self.csv.push(&m).map_err(io_err(&p))?;
        if self.fields {
            let name = format!("fields/fields_{:04}.vti", self.pvd.len());
            let path = out.join(&name);
            write_fields(sim, &path, self.width).map_err(io_err(&path))?;
            let pp = out.join("fields.pvd");
            self.pvd.add(m.time_s, &name).map_err(io_err(&pp))?;
        }
        if let Some(d) = &sim.dem {
            let name = format!("particles/particles_{:04}.vtp", self.ppvd.len());
            let path = out.join(&name);
            write_particles(&d.engine.particles, &path).map_err(io_err(&path))?;
            let pp = out.join("particles.pvd");
            self.ppvd.add(m.time_s, &name).map_err(io_err(&pp))?;
        }
        if sim.setup.case.output.rays {
            if let Some(segments) = sim.ray_segments() {
                let name = format!("rays/rays_{:04}.vtp", self.rows.len());
                let path = out.join(&name);
                std::fs::create_dir_all(out.join("rays")).map_err(io_err(&path))?;
                let ends: Vec<([f64; 3], [f64; 3])> = segments.iter().map(|s| (s.from, s.to)).collect();
                let power: Vec<f64> = segments.iter().map(|s| s.power).collect();
                vtk::write_lines_vtp(&path, &ends, "power_W", &power).map_err(io_err(&path))?;
            }
        }
        if sim.setup.case.physics.thermal {
            self.sections.push(take_sections(sim));
        }
        if self.log {
            self.log_line(sim, &m);
        }
        self.rows.push(m);
        sim.timers.add("output", clock);
        let o = &sim.setup.case.output;
        if self.checkpoints && (sim.finished() || self.last_checkpoint.elapsed().as_secs_f64() >= o.checkpoint_interval) {
            let clock = Instant::now();
            let path = out.join(CHECKPOINT);
            // a checkpoint that cannot be written leaves the last one whole: the run goes on
            if let Err(e) = self.checkpoint(sim).write(&path) {
                let w = format!("checkpoint at t = {:.6e} s not written to {}: {e}", sim.state.time, path.display());
                eprintln!("warning: {w}");
                sim.setup.warnings.push(w);
            }
            self.last_checkpoint = Instant::now();
            sim.timers.add("checkpoint", clock);
        }
        Ok(())
    }

    /// The checkpoint of the run at this output: the simulation's state, the resolved case,
    /// the outputs so far (metrics rows, plot sections) and the wall time spent.
    fn checkpoint(&self, sim: &Simulation) -> CheckpointWriter {
        let mut w = CheckpointWriter::new();
        w.text("case.resolved", &self.case);
        w.text("keyhole_version", env!("CARGO_PKG_VERSION"));
        sim.save_state(&mut w);
        let rows: Vec<f64> = self.rows.iter().flat_map(|r| r.values()).collect();
        w.f64s("run.metrics", &rows);
        w.u64("run.metrics_columns", crate::io::METRIC_COUNT as u64);
        w.f64("run.wall_seconds", self.wall_before + self.wall.elapsed().as_secs_f64());
        w.u64("run.frames", self.pvd.len() as u64);
        let times: Vec<f64> = self.sections.iter().map(|s| s.time).collect();
        w.f64s("run.sections.time", &times);
        for (name, pick) in SECTION_PARTS {
            let v: Vec<f64> = self.sections.iter().flat_map(|s| pick(s).values.iter().copied()).collect();
            w.f64s(&format!("run.sections.{name}"), &v);
        }
        w
    }

    /// Takes up the outputs of a checkpoint: `metrics.csv`, `fields.pvd` and `particles.pvd` are rewritten
    /// with its rows, and the frames a stopped run wrote after the checkpoint are removed.
    fn resume(&mut self, r: ResumedOutputs, grains: bool) -> Result<(), RunError> {
        let csv_path = self.out.join("metrics.csv");
        for row in &r.rows {
            self.csv.push(row).map_err(io_err(&csv_path))?;
        }
        if self.fields {
            let list = r.rows.iter().enumerate().map(|(i, row)| (row.time_s, format!("fields/fields_{i:04}.vti"))).collect();
            self.pvd = Collection::with_frames(self.out.join("fields.pvd"), list);
            let pp = self.out.join("fields.pvd");
            self.pvd.write().map_err(io_err(&pp))?;
        }
        if grains {
            let list = r.rows.iter().enumerate().map(|(i, row)| (row.time_s, format!("particles/particles_{i:04}.vtp"))).collect();
            self.ppvd = Collection::with_frames(self.out.join("particles.pvd"), list);
            let pp = self.out.join("particles.pvd");
            self.ppvd.write().map_err(io_err(&pp))?;
        }
        for (dir, prefix) in [("fields", "fields_"), ("rays", "rays_"), ("particles", "particles_")] {
            let d = self.out.join(dir);
            remove_frames_from(&d, prefix, r.rows.len()).map_err(io_err(&d))?;
        }
        // the summary and plots of the stopped (or shorter) run are the resumed run's to write
        let summary = self.out.join("summary.json");
        if summary.exists() {
            std::fs::remove_file(&summary).map_err(io_err(&summary))?;
        }
        let plots = self.out.join("plots");
        if plots.is_dir() {
            std::fs::remove_dir_all(&plots).map_err(io_err(&plots))?;
        }
        (self.rows, self.sections, self.wall_before) = (r.rows, r.sections, r.wall_before);
        Ok(())
    }

    /// One log line of the output just taken.
    fn log_line(&mut self, sim: &Simulation, m: &Metrics) {
        if !sim.solves_fields() {
            eprintln!(
                "t = {:9.3} µs  step {:6}  grains {:6}  removed {:4}  kinetic energy {:.3e} J  max speed {:.3e} m/s",
                m.time_s * 1e6,
                m.step,
                m.particles,
                m.particles_removed,
                m.particle_kinetic_energy_j,
                m.particle_max_speed_m_s
            );
        } else if !sim.setup.case.physics.thermal {
            // flows run for milliseconds to seconds: time in s
            eprintln!(
                "t = {:.5e} s  step {:6}  dt {:.2e} s  max |u| {:.3e} m/s  metal volume error {:+.1e}",
                m.time_s, m.step, m.dt_s, m.max_velocity_m_s, m.mass_error_metal
            );
        } else {
            // what set most of the steps since the last output (the step just taken usually
            // lands on this output time, so its own limit says little)
            let limits = sim.totals.step_limits;
            let set_by = limits
                .dominant_since(&self.logged_limits)
                .map_or(String::new(), |(name, share)| format!("  steps by {name} {:.0} %", 100.0 * share));
            self.logged_limits = limits;
            eprintln!(
                "t = {:9.3} µs  step {:6}  dt {:.2e} s  Tmax {:7.1} K  melt depth {:6.1} µm  width {:6.1} µm  energy error {:+.1e}{set_by}",
                m.time_s * 1e6,
                m.step,
                m.dt_s,
                m.peak_temperature_k,
                m.melt_depth_m * 1e6,
                m.melt_width_m * 1e6,
                m.energy_error
            );
        }
    }
}

/// The four slices of a [`Sections`], by record name.
const SECTION_PARTS: [(&str, fn(&Sections) -> &Slice); 4] =
    [("xz_t", |s| &s.xz_t), ("xz_a", |s| &s.xz_a), ("yz_t", |s| &s.yz_t), ("yz_a", |s| &s.yz_a)];

/// Removes the numbered frames `PREFIXNNNN.*` of `dir` with NNNN ≥ `from` (frames a stopped
/// run wrote after the checkpoint it is resumed from).
fn remove_frames_from(dir: &Path, prefix: &str, from: usize) -> std::io::Result<()> {
    if !dir.is_dir() {
        return Ok(());
    }
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        let Some(name) = path.file_name().and_then(|n| n.to_str()) else { continue };
        let Some(rest) = name.strip_prefix(prefix) else { continue };
        let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
        if digits.len() >= 4 && digits.parse::<usize>().is_ok_and(|i| i >= from) {
            std::fs::remove_file(&path)?;
        }
    }
    Ok(())
}

/// Sections through the beam axis (or the domain centre without a beam).
fn take_sections(sim: &Simulation) -> Sections {
    let g = &sim.setup.grid;
    let s = &sim.state;
    let b = g.bounds();
    let mut centre = [0.5 * (b[0][0] + b[0][1]), 0.5 * (b[1][0] + b[1][1])];
    if let Some(l) = &sim.setup.laser {
        let t = s.time.min(l.path.end() * (1.0 - 1e-12));
        if let Some(st) = l.path.state_at(t) {
            centre = st.position;
        }
    }
    let ic = (((centre[0] - g.origin[0]) / g.cell) as usize).min(g.n[0] - 1);
    let jc = (((centre[1] - g.origin[1]) / g.cell) as usize).min(g.n[1] - 1);
    let n = g.n;
    let xz = |f: &[f64]| Slice {
        nx: n[0],
        ny: n[2],
        x_range: b[0],
        y_range: b[2],
        values: (0..n[2]).flat_map(|k| (0..n[0]).map(move |i| (i, k))).map(|(i, k)| f[g.idx(i, jc, k)]).collect(),
    };
    let yz = |f: &[f64]| Slice {
        nx: n[1],
        ny: n[2],
        x_range: b[1],
        y_range: b[2],
        values: (0..n[2]).flat_map(|k| (0..n[1]).map(move |j| (j, k))).map(|(j, k)| f[g.idx(ic, j, k)]).collect(),
    };
    Sections { time: s.time, xz_t: xz(&s.temperature), xz_a: xz(&s.metal), yz_t: yz(&s.temperature), yz_a: yz(&s.metal) }
}

fn write_plots(sim: &Simulation, out: &Path, rows: &[Metrics], sections: &[Sections]) -> Result<(), RunError> {
    let dir = out.join("plots");
    std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
    let plot_err = |path: &Path| {
        let path = path.to_path_buf();
        move |message: String| RunError::Plot { path, message }
    };
    let t0 = sim.setup.case.boundaries.ambient_temperature;
    let t_peak = rows.iter().map(|r| r.peak_temperature_k).fold(t0, f64::max);
    let t_range = [t0, t_peak.max(t0 + 1.0)];
    let t_mid = sim.setup.metal.melting_midpoint();
    for (n, s) in sections.iter().enumerate() {
        if sim.setup.grid.n[2] < 2 {
            break;
        }
        let p = dir.join(format!("section_xz_{n:04}.png"));
        let title = format!("temperature, x-z section through the beam, t = {:.1} µs", s.time * 1e6);
        plots::section_png(&p, &title, ("x", "z"), &s.xz_t, &s.xz_a, t_mid, t_range).map_err(plot_err(&p))?;
        if sim.setup.grid.n[1] >= 2 {
            let p = dir.join(format!("section_yz_{n:04}.png"));
            let title = format!("temperature, y-z section through the beam, t = {:.1} µs", s.time * 1e6);
            plots::section_png(&p, &title, ("y", "z"), &s.yz_t, &s.yz_a, t_mid, t_range).map_err(plot_err(&p))?;
        }
    }
    let us = |f: fn(&Metrics) -> f64| rows.iter().map(|r| (r.time_s * 1e6, f(r))).collect::<Vec<_>>();
    let grain_panels = [
        Panel { title: "grain kinetic energy", y_label: "J", series: vec![("kinetic energy", us(|r| r.particle_kinetic_energy_j))] },
        Panel { title: "largest grain speed", y_label: "m/s", series: vec![("max speed", us(|r| r.particle_max_speed_m_s))] },
        Panel {
            title: "grains",
            y_label: "1",
            series: vec![("in the domain", us(|r| r.particles as f64)), ("removed", us(|r| r.particles_removed as f64))],
        },
    ];
    if !sim.solves_fields() {
        let p = dir.join("metrics.png");
        return plots::panels_png(&p, &sim.setup.case.title, "time (µs)", &grain_panels).map_err(plot_err(&p));
    }
    if !sim.setup.case.physics.thermal {
        // isothermal flow or pure advection: speed and conservation, against time in s
        let s = |f: fn(&Metrics) -> f64| rows.iter().map(|r| (r.time_s, f(r))).collect::<Vec<_>>();
        let panels = [
            Panel { title: "largest velocity", y_label: "m/s", series: vec![("max |u|", s(|r| r.max_velocity_m_s))] },
            Panel {
                title: "relative volume error of the phases",
                y_label: "1",
                series: vec![("metal", s(|r| r.mass_error_metal)), ("vapour", s(|r| r.mass_error_vapor))],
            },
        ];
        let p = dir.join("metrics.png");
        return plots::panels_png(&p, &sim.setup.case.title, "time (s)", &panels).map_err(plot_err(&p));
    }
    let panels = [
        Panel { title: "peak temperature", y_label: "K", series: vec![("peak T", us(|r| r.peak_temperature_k))] },
        Panel {
            title: "melt pool (T ≥ (Ts + Tl)/2)",
            y_label: "µm",
            series: vec![
                ("depth", us(|r| r.melt_depth_m * 1e6)),
                ("width", us(|r| r.melt_width_m * 1e6)),
                ("length", us(|r| r.melt_length_m * 1e6)),
            ],
        },
        Panel { title: "absorbed laser power", y_label: "W", series: vec![("absorbed", us(|r| r.absorbed_power_w))] },
        Panel {
            title: "energy balance error (absorbed − stored − lost) / absorbed",
            y_label: "1",
            series: vec![("energy error", us(|r| r.energy_error))],
        },
    ];
    let p = dir.join("metrics.png");
    plots::panels_png(&p, &sim.setup.case.title, "time (µs)", &panels).map_err(plot_err(&p))
}

/// Progress: an indicatif bar on a terminal; otherwise (a log) the lines `emit` prints at
/// every output and, with `log_every`, a line of pace and ETA at most that often between them.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    end: f64,
    last_metrics: Instant,
    /// Lines to a log: wall-clock s between them, and when the last one was printed.
    log: Option<(f64, Instant)>,
    /// Where this process started: wall clock, simulated time (s) and step.
    started: (Instant, f64, u64),
    /// Whether to print anything (not `--quiet`).
    enabled: bool,
    /// The retried steps counted so far, and how many of them this process has logged.
    retries: (u64, u64),
}

/// At most this many retried steps are logged one by one; the rest are only counted.
const RETRIES_LOGGED: u64 = 50;

impl Progress {
    /// A bar from simulated time `start.0` (s; a resumed run's, at its step `start.1`) to `end`
    /// (s), or log lines every `log_every` wall-clock s when stderr is not a terminal.
    fn new(enabled: bool, end: f64, start: (f64, u64), log_every: Option<f64>, retries: u64) -> Self {
        let (start, start_step) = start;
        let terminal = std::io::stderr().is_terminal();
        let bar = (enabled && terminal).then(|| {
            let b = indicatif::ProgressBar::new(1000);
            b.set_style(
                indicatif::ProgressStyle::with_template("{bar:30.cyan/blue} {percent:>3}% {msg} ETA {eta}")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            // the ETA from this process's own pace, not from the part done before a resume
            b.set_position((1000.0 * start / end) as u64);
            b.reset_eta();
            b
        });
        let log = log_every.filter(|_| enabled && !terminal).map(|every| (every, Instant::now()));
        Progress {
            bar,
            end,
            last_metrics: Instant::now(),
            log,
            started: (Instant::now(), start, start_step),
            enabled,
            retries: (retries, 0),
        }
    }

    fn is_bar(&self) -> bool {
        self.bar.is_some()
    }

    fn update(&mut self, sim: &Simulation) {
        self.log_retries(sim);
        if let Some((every, last)) = &mut self.log {
            if last.elapsed().as_secs_f64() >= *every {
                *last = Instant::now();
                eprintln!("{}", self.pace_line(sim));
            }
        }
        if let Some(b) = &self.bar {
            b.set_position((1000.0 * sim.state.time / self.end) as u64);
            if self.last_metrics.elapsed().as_secs_f64() > 0.5 {
                self.last_metrics = Instant::now();
                let m = sim.metrics();
                if sim.setup.case.physics.thermal {
                    b.set_message(format!(
                        "t {:.1}/{:.1} µs | step {} | dt {:.2e} s | Tmax {:.0} K | melt depth {:.1} µm",
                        sim.state.time * 1e6,
                        self.end * 1e6,
                        sim.state.step,
                        sim.last.dt,
                        m.peak_temperature_k,
                        m.melt_depth_m * 1e6
                    ));
                } else if sim.solves_fields() {
                    b.set_message(format!(
                        "t {:.4e}/{:.4e} s | step {} | dt {:.2e} s | max |u| {:.2e} m/s",
                        sim.state.time, self.end, sim.state.step, sim.last.dt, m.max_velocity_m_s
                    ));
                } else {
                    b.set_message(format!(
                        "t {:.1}/{:.1} µs | step {} | grains {} | kinetic energy {:.2e} J | max speed {:.2e} m/s",
                        sim.state.time * 1e6,
                        self.end * 1e6,
                        sim.state.step,
                        m.particles,
                        m.particle_kinetic_energy_j,
                        m.particle_max_speed_m_s
                    ));
                }
            }
        }
    }

    /// Prints the line of [`Progress::retry_line`], if any.
    fn log_retries(&mut self, sim: &Simulation) {
        if let Some(line) = self.retry_line(sim) {
            match &self.bar {
                Some(b) => b.println(line),
                None => eprintln!("{line}"),
            }
        }
    }

    /// A line for a step that had to be retried since the last call (what failed, where and
    /// when), for the first `RETRIES_LOGGED` of them, then one line saying the rest are only
    /// counted (`summary.json` counts them all). None under `--quiet`.
    fn retry_line(&mut self, sim: &Simulation) -> Option<String> {
        let (seen, logged) = &mut self.retries;
        if sim.totals.retries == *seen {
            return None;
        }
        let new = sim.totals.retries - *seen;
        *seen = sim.totals.retries;
        if !self.enabled || *logged > RETRIES_LOGGED {
            return None;
        }
        *logged += 1;
        Some(if *logged > RETRIES_LOGGED {
            format!("  (more than {RETRIES_LOGGED} steps retried: the rest are counted in summary.json's step_retries and step_retry_causes, not logged)")
        } else {
            let reason = sim.last_retry.as_deref().unwrap_or("no reason recorded");
            let tries = if new > 1 { format!(" ({new} tries)") } else { String::new() };
            format!("  step {} retried{tries}: {reason}", sim.state.step)
        })
    }

    /// `  t = 12.345/416.670 µs (3.0 %)  step 1234  dt 4.00e-8 s  5.2 steps/s  wall 4m 00s  ETA 2h 10m`:
    /// the ETA at this process's own pace in simulated time.
    fn pace_line(&self, sim: &Simulation) -> String {
        let (t0, time0, step0) = self.started;
        let wall = t0.elapsed().as_secs_f64();
        let done = sim.state.time - time0;
        let eta = if done > 0.0 { format_wall((self.end - sim.state.time).max(0.0) * wall / done) } else { "-".into() };
        let steps = sim.state.step.saturating_sub(step0) as f64;
        format!(
            "  t = {:.3}/{:.3} µs ({:.1} %)  step {}  dt {:.2e} s  {:.2} steps/s  wall {}  ETA {}",
            sim.state.time * 1e6,
            self.end * 1e6,
            100.0 * sim.state.time / self.end,
            sim.state.step,
            sim.last.dt,
            if wall > 0.0 { steps / wall } else { 0.0 },
            format_wall(wall),
            eta
        )
    }

    fn finish(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
    }
}

/// Wall-clock seconds as `42s`, `4m 05s`, `2h 10m` or `3d 04h`.
fn format_wall(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..=59 => format!("{s}s"),
        60..=3599 => format!("{}m {:02}s", s / 60, s % 60),
        3600..=86_399 => format!("{}h {:02}m", s / 3600, (s % 3600) / 60),
        _ => format!("{}d {:02}h", s / 86_400, (s % 86_400) / 3600),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A retried step gets a log line that says what failed, for the first
    /// `RETRIES_LOGGED` retries; then one line says the rest are only counted.
    #[test]
    fn a_retried_step_is_logged_with_what_failed() {
        let text = crate::validate::cases::evaporation_flat_case();
        let mut sim = Simulation::new(crate::case::load_str(&text, "retry log").unwrap());
        let mut progress = Progress::new(true, sim.end_time(), (0.0, 0), None, 0);
        sim.advance_with_retries(4e-8).unwrap();
        assert_eq!(progress.retry_line(&sim), None);
        sim.failing_checks = 1;
        sim.advance_with_retries(4e-8).unwrap();
        let line = progress.retry_line(&sim).unwrap();
        assert!(line.starts_with("  step 2 retried: step of 4.000e-8 s undone and halved: temperature became"), "{line}");
        assert_eq!(progress.retry_line(&sim), None);
        let mut lines = Vec::new();
        for _ in 0..2 * RETRIES_LOGGED {
            sim.totals.retries += 2;
            lines.extend(progress.retry_line(&sim));
        }
        assert_eq!(lines.len() as u64, RETRIES_LOGGED);
        assert!(lines[0].contains("retried (2 tries)"), "{}", lines[0]);
        assert!(lines.last().unwrap().starts_with("  (more than 50 steps retried"));
        // quiet: nothing
        let mut quiet = Progress::new(false, sim.end_time(), (0.0, 0), None, sim.totals.retries);
        sim.totals.retries += 1;
        assert_eq!(quiet.retry_line(&sim), None);
    }
}

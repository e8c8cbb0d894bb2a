//! The `keyhole` command line (DESIGN.md §3). Exit codes: 0 success, 1 simulation
//! failure, 2 bad input or usage.

use clap::{Parser, Subcommand};
use keyhole::case::{self, fmt_num, reference, Setup};
use keyhole::run::{run, RunOptions};
use keyhole::simulation::{estimate_steps, memory_estimate};
use keyhole::validate::{self, Size};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "keyhole", version, about = "Powder-scale simulation of laser powder bed fusion (Yu & Zhao, CMAME 2022)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a case (the built-in demo case when no file is given).
    Run {
        /// Case file (TOML).
        case: Option<PathBuf>,
        /// Output folder [default: out/<case name>].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads [default: all cores].
        #[arg(long)]
        threads: Option<usize>,
        /// Replace keyhole's outputs in a non-empty output folder.
        #[arg(long)]
        overwrite: bool,
        /// No progress output.
        #[arg(long, short)]
        quiet: bool,
        /// Continue the run in the output folder from its checkpoint.bin (CASE may then be
        /// left out: the checkpoint's own case is used; given, it may change only time.end,
        /// the step controls, [output] and [solver]).
        #[arg(long, conflicts_with = "overwrite")]
        resume: bool,
        /// Stop with a checkpoint once this much wall time has passed (seconds, or with
        /// units: 90m, 2h, 1h30m, 1d); continue later with --resume.
        #[arg(long, value_parser = parse_wall_time)]
        wall_limit: Option<f64>,
        /// When stderr is not a terminal (a batch job's log): a line of progress, pace and
        /// ETA at most this often between the outputs' lines (seconds, or with a unit: 30s,
        /// 5m; 0: after every step).
        #[arg(long, value_parser = parse_wall_time, default_value = "60")]
        log_every: f64,
    },
    /// Validate a case and print it resolved, with units, cell count, memory and steps.
    Check {
        /// Case file (TOML); "demo" checks the built-in demo case.
        case: PathBuf,
    },
    /// Run the verification suite against analytic and published references.
    Validate {
        /// Cases to run [default: all]; `--list` shows them.
        names: Vec<String>,
        /// Folder for the Markdown report and plots.
        #[arg(long, default_value = "validation")]
        out: PathBuf,
        /// Worker threads [default: all cores].
        #[arg(long)]
        threads: Option<usize>,
        /// Run the small (CI) sizes instead of the full ones.
        #[arg(long)]
        quick: bool,
        /// List the cases and exit.
        #[arg(long)]
        list: bool,
    },
    /// Microbenchmarks against the peer codes' problems.
    Bench {
        #[command(subcommand)]
        kind: BenchKind,
    },
    /// Process map: run the case over a grid of laser powers and scan speeds (resumable:
    /// finished cases are skipped, unfinished ones go on from their checkpoints),
    /// writing sweep.csv and pv_map.png.
    Sweep {
        /// Base case file (TOML) with a moving laser path.
        case: PathBuf,
        /// Laser powers, W, comma-separated (e.g. 156,208,312).
        #[arg(long, value_delimiter = ',', required = true)]
        power: Vec<f64>,
        /// Scan speeds, m/s, comma-separated (e.g. 0.4,0.7,1.2).
        #[arg(long, value_delimiter = ',', required = true)]
        speed: Vec<f64>,
        /// Sweep folder [default: out/<case name>-sweep].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Cases run side by side [default: half the cores, at least one].
        #[arg(long)]
        jobs: Option<usize>,
        /// Worker threads shared by the cases [default: all cores].
        #[arg(long)]
        threads: Option<usize>,
        /// No progress lines.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Quasi-steady statistics of finished or running runs from their metrics.csv: keyhole
    /// depth, front-wall angle, absorptivity, melt pool, speeds and balances over a window.
    Stats {
        /// Output folders.
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Window start, s [default: half the last row's time].
        #[arg(long)]
        from: Option<f64>,
        /// Window end, s [default: the last row].
        #[arg(long)]
        to: Option<f64>,
    },
    /// Print the case-file reference (docs/case-reference.md).
    Docs,
}

#[derive(Subcommand)]
enum BenchKind {
    /// Implicit heat conduction on an N³ cube: the problem of peers/openfoam-heat/run.sh.
    Heat {
        #[arg(long, default_value_t = 100)]
        n: usize,
        #[arg(long, default_value_t = 10)]
        steps: usize,
        /// Time step, s.
        #[arg(long, default_value_t = 1e-5)]
        dt: f64,
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// Solve every step to 1e-8 of its own first residual (stricter than OpenFOAM's
        /// tolerance, which is relative to the run's first residual).
        #[arg(long)]
        per_step: bool,
    },
    /// Two-phase flow at density ratio 10^4: a drop falling in a closed N³ box; prints the
    /// pressure-solve iterations and times per step.
    Flow {
        #[arg(long, default_value_t = 64)]
        n: usize,
        #[arg(long, default_value_t = 10)]
        steps: usize,
        #[arg(long, default_value_t = 1)]
        threads: usize,
    },
    /// Ray-tracing laser on an N³ grid of 5 µm cells with a keyhole: tracer time, rays per
    /// second, and the tracer against one energy-equation step on the same grid.
    Raytrace {
        #[arg(long, default_value_t = 100)]
        n: usize,
        /// Full steps (laser + energy equation) timed.
        #[arg(long, default_value_t = 3)]
        steps: usize,
        /// Repetitions of the tracer alone.
        #[arg(long, default_value_t = 5)]
        reps: usize,
        #[arg(long, default_value_t = 1)]
        threads: usize,
    },
    /// DEM pour of N grains into a box: the problem of peers/liggghts-pour/run.sh N S.
    DemPour {
        #[arg(long, default_value_t = 4000)]
        particles: usize,
        #[arg(long, default_value_t = 50000)]
        steps: usize,
        /// DEM time step, s.
        #[arg(long, default_value_t = 2e-6)]
        dt: f64,
        #[arg(long, default_value_t = 1)]
        threads: usize,
    },
}

/// Runs a benchmark on `threads` worker threads and prints its one-line result: exit 0, 1
/// when the benchmark failed, 2 when the thread pool cannot be built.
fn run_bench<R: std::fmt::Display>(threads: usize, bench: impl FnOnce() -> Result<R, String>) -> ExitCode {
    if let Err(e) = set_threads(Some(threads)) {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    match bench() {
        Ok(r) => {
            let _ = std::io::Write::write_all(&mut std::io::stdout().lock(), format!("{r}\n").as_bytes());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

/// Prints one run's window statistics (µm, degrees, m/s); a closed pipe ends the output quietly.
fn print_stats(dir: &std::path::Path, s: &keyhole::stats::WindowStats) {
    use std::io::Write;
    let um = |x: &keyhole::stats::Spread| format!("{:.1} ± {:.1} µm ({:.1}–{:.1})", x.mean * 1e6, x.std * 1e6, x.min * 1e6, x.max * 1e6);
    let (f, a) = (&s.front_wall_angle_deg, &s.absorptivity);
    let (v, m) = (&s.max_vapor_speed_m_s, &s.max_melt_speed_m_s);
    let text = format!(
        "{}: {} outputs from {:.2} to {:.2} µs (last row at {:.2} µs, step {})\n\
         \x20 keyhole depth        {}\n\
         {}\
         \x20 front-wall angle     {:.1} ± {:.1}° ({:.1}–{:.1})\n\
         \x20 absorptivity         {:.3} ± {:.3} ({:.3}–{:.3})\n\
         \x20 melt depth           {}\n\
         \x20 melt width           {}\n\
         \x20 largest speeds       vapour {:.0}–{:.0} m/s, melt {:.2}–{:.2} m/s\n\
         \x20 balances (last row)  metal {:+.1e}, vapour {:+.1e}, energy {:+.1e}\n{}",
        dir.display(),
        s.rows,
        s.from_s * 1e6,
        s.to_s * 1e6,
        s.last_time_s * 1e6,
        s.last_step,
        um(&s.keyhole_depth_m),
        s.keyhole_depth_at_beam_m.as_ref().map_or(String::new(), |d| format!("  under the beam       {}\n", um(d))),
        f.mean,
        f.std,
        f.min,
        f.max,
        a.mean,
        a.std,
        a.min,
        a.max,
        um(&s.melt_depth_m),
        um(&s.melt_width_m),
        v.min,
        v.max,
        m.min,
        m.max,
        s.mass_error_metal,
        s.mass_error_vapor,
        s.energy_error,
        s.metal_outflow_m3.map_or(String::new(), |v| format!("  metal out (last row) {v:.3e} m³ through the open boundaries\n"))
    );
    let _ = std::io::stdout().lock().write_all(text.as_bytes());
}

/// The first Ctrl-C (or SIGTERM) stops the runs at their next step with a checkpoint; a
/// second one ends the process at once.
fn install_stop_handler() {
    let handler = ctrlc::set_handler(|| {
        if keyhole::run::STOP_REQUESTED.swap(true, std::sync::atomic::Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\nstopping at the next step with a checkpoint (press Ctrl-C again to quit at once)");
    });
    if let Err(e) = handler {
        eprintln!("warning: Ctrl-C will end the run without a checkpoint ({e})");
    }
}

/// A wall time in seconds: a bare number of seconds (`5400`), or one or more numbers each with
/// the unit s, m, h or d, largest first or not (`90m`, `2h`, `1h30m`, `2h 25m`, `1.5h`).
fn parse_wall_time(text: &str) -> Result<f64, String> {
    let bad = || format!("{text:?} is not a wall time: give seconds (>= 0), or numbers with s, m, h or d (e.g. 90m, 2h, 1h30m)");
    let t = text.trim();
    if let Ok(v) = t.parse::<f64>() {
        return if v.is_finite() && v >= 0.0 { Ok(v) } else { Err(bad()) };
    }
    let mut total_s = 0.0;
    let mut number = String::new();
    let mut terms = 0;
    for c in t.chars() {
        let scale_s = match c {
            's' => 1.0,
            'm' => 60.0,
            'h' => 3600.0,
            'd' => 86400.0,
            ' ' if number.trim().is_empty() => continue,
            _ => {
                number.push(c);
                continue;
            }
        };
        match number.trim().parse::<f64>() {
            Ok(v) if v.is_finite() && v >= 0.0 => total_s += v * scale_s,
            _ => return Err(bad()),
        }
        number.clear();
        terms += 1;
    }
    if terms == 0 || !number.trim().is_empty() {
        return Err(bad());
    }
    Ok(total_s)
}

fn set_threads(threads: Option<usize>) -> Result<(), String> {
    if let Some(n) = threads {
        if n == 0 {
            return Err("--threads must be at least 1".into());
        }
        rayon::ThreadPoolBuilder::new().num_threads(n).build_global().map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn load(path: &std::path::Path) -> Result<Setup, String> {
    if path.as_os_str() == "demo" {
        return case::load_str(case::demo::DEMO_CASE, "demo").map_err(|e| e.to_string());
    }
    case::load(path).map_err(|e| e.to_string())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run { case, out, threads, overwrite, quiet, resume, wall_limit, log_every } => {
            install_stop_handler();
            if let Err(e) = set_threads(threads) {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
            let (setup, stem) = match (&case, &out) {
                (Some(p), _) => match load(p) {
                    Ok(s) => (s, p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "case".into())),
                    Err(e) => {
                        eprintln!("error: {e}");
                        return ExitCode::from(2);
                    }
                },
                // resuming without a case file: the checkpoint's resolved case
                (None, Some(dir)) if resume => {
                    let text = match keyhole::run::checkpoint_case(dir) {
                        Ok(t) => t,
                        Err(e) => {
                            eprintln!("error: {e}");
                            return ExitCode::from(2);
                        }
                    };
                    match case::load_str(&text, "the checkpoint's case") {
                        Ok(s) => (s, "case".to_string()),
                        Err(e) => {
                            eprintln!("error: {e}");
                            return ExitCode::from(2);
                        }
                    }
                }
                (None, None) if resume => {
                    eprintln!("error: --resume needs the output folder (--out DIR) of the run to continue");
                    return ExitCode::from(2);
                }
                (None, _) => match case::load_str(case::demo::DEMO_CASE, "built-in demo case") {
                    Ok(s) => (s, "demo".to_string()),
                    Err(e) => {
                        eprintln!("error: the built-in demo case is invalid: {e}");
                        return ExitCode::from(1);
                    }
                },
            };
            let out = out.unwrap_or_else(|| PathBuf::from("out").join(&stem));
            let thermal_run = setup.case.physics.thermal;
            // a run with fields on the grid (not a DEM-only run)
            let grid_run = thermal_run || setup.case.physics.flow || setup.prescribed.is_some();
            if !quiet {
                eprintln!(
                    "keyhole {}: {} — {} cells ({}×{}×{}), ~{} steps, {} thread(s), output in {}",
                    env!("CARGO_PKG_VERSION"),
                    if setup.case.title.is_empty() { stem.as_str() } else { setup.case.title.as_str() },
                    setup.grid.cells(),
                    setup.grid.n[0],
                    setup.grid.n[1],
                    setup.grid.n[2],
                    estimate_steps(&setup),
                    rayon::current_num_threads(),
                    out.display()
                );
            }
            match run(setup, &RunOptions { out: out.clone(), overwrite, progress: !quiet, resume, wall_limit, log_every: Some(log_every) })
            {
                Ok(s) => {
                    if !quiet {
                        let thermal = thermal_run;
                        if grid_run {
                            eprintln!(
                                "\nfinished: {} steps, {:.1} s wall, cell_steps_per_s={:.3e}",
                                s.steps, s.wall_seconds, s.cell_steps_per_s
                            );
                        } else {
                            eprintln!("\nfinished: {} steps, {:.1} s wall", s.steps, s.wall_seconds);
                        }
                        eprintln!("{:<26} {:>10} {:>7}", "stage", "seconds", "share");
                        for st in s.stages.iter().filter(|st| thermal || !st.stage.starts_with("energy")) {
                            eprintln!("{:<26} {:>10.3} {:>6.1}%", st.stage, st.seconds, 100.0 * st.share);
                        }
                        let f = &s.max_metrics;
                        if thermal {
                            eprintln!(
                                "peak temperature {:.0} K, deepest melt pool {:.1} µm, widest {:.1} µm, final energy error {:.2e}",
                                f.peak_temperature_k,
                                f.melt_depth_m * 1e6,
                                f.melt_width_m * 1e6,
                                s.final_metrics.energy_error
                            );
                        } else if grid_run {
                            eprintln!(
                                "largest |u| {:.3e} m/s; final volume errors: metal {:.1e}, vapour {:.1e}",
                                f.max_velocity_m_s, s.final_metrics.mass_error_metal, s.final_metrics.mass_error_vapor
                            );
                        }
                        if let Some(p) = &s.powder {
                            eprintln!(
                                "grains: {} at t = 0, {} at the end, {} removed (left the domain), {} DEM steps, {:.3e} grain-steps/s, final kinetic energy {:.3e} J",
                                p.bed.grains, p.grains_final, p.removed, p.dem_steps, p.particle_steps_per_s, p.final_kinetic_energy_j
                            );
                        }
                        let mut files = vec!["metrics.csv", "summary.json", "plots/"];
                        if grid_run {
                            files.insert(0, "fields.pvd");
                        }
                        if s.powder.is_some() {
                            files.extend(["particles.pvd", "particles.csv"]);
                        }
                        if out.join("rays").is_dir() {
                            files.push("rays/");
                        }
                        eprintln!("outputs: {}/{{{}}}", out.display(), files.join(", "));
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    if matches!(e, keyhole::run::RunError::Stopped { .. }) {
                        eprintln!("\n{e}");
                    } else {
                        eprintln!("error: {e}");
                    }
                    ExitCode::from(e.exit_code() as u8)
                }
            }
        }
        Command::Stats { runs, from, to } => {
            let mut code = ExitCode::SUCCESS;
            for dir in &runs {
                match keyhole::stats::window_stats(dir, from, to) {
                    Ok(s) => print_stats(dir, &s),
                    Err(e) => {
                        eprintln!("error: {e}");
                        code = ExitCode::from(2);
                    }
                }
            }
            code
        }
        Command::Check { case } => match load(&case) {
            Ok(setup) => {
                print_check(&setup);
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Command::Validate { names, out, threads, quick, list } => {
            if list {
                for c in validate::CASES {
                    println!("{:<18} {}", c.name, c.about);
                }
                return ExitCode::SUCCESS;
            }
            if let Err(e) = set_threads(threads) {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
            let names: Vec<String> = if names.is_empty() { validate::CASES.iter().map(|c| c.name.to_string()).collect() } else { names };
            for n in &names {
                if !validate::CASES.iter().any(|c| c.name == n) {
                    eprintln!("error: unknown verification case \"{n}\"; `keyhole validate --list` shows them");
                    return ExitCode::from(2);
                }
            }
            if let Err(e) = std::fs::create_dir_all(&out) {
                eprintln!("error: cannot create {}: {e}", out.display());
                return ExitCode::from(1);
            }
            let size = if quick { Size::Ci } else { Size::Full };
            let mut outcomes = Vec::new();
            let mut failed = false;
            for n in &names {
                eprintln!("running {n} ...");
                let t0 = std::time::Instant::now();
                match validate::run_case(n, size, Some(&out)) {
                    Ok(o) => {
                        failed |= o.checks.iter().any(|c| !c.pass());
                        outcomes.push((n.clone(), o, t0.elapsed().as_secs_f64()));
                    }
                    Err(e) => {
                        eprintln!("error: {n}: {e}");
                        failed = true;
                    }
                }
            }
            let checks: Vec<validate::Check> = outcomes.iter().flat_map(|o| o.1.checks.clone()).collect();
            println!("{}", validate::table(&checks));
            match validate::write_report(&out, &outcomes) {
                Ok(p) => eprintln!("report: {}", p.display()),
                Err(e) => eprintln!("warning: cannot write the report: {e}"),
            }
            if failed {
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            }
        }
        Command::Bench { kind } => match kind {
            BenchKind::Heat { n, steps, dt, threads, per_step } => {
                if n < 2 || steps == 0 || dt.is_nan() || dt <= 0.0 {
                    eprintln!("error: bench heat needs --n >= 2, --steps >= 1 and --dt > 0 (s)");
                    return ExitCode::from(2);
                }
                run_bench(threads, || keyhole::bench::heat(n, steps, dt, per_step))
            }
            BenchKind::Raytrace { n, steps, reps, threads } => {
                if !(40..=400).contains(&n) || steps == 0 || reps == 0 {
                    eprintln!("error: bench raytrace needs 40 <= --n <= 400 (cells per axis), --steps >= 1 and --reps >= 1, got --n {n} --steps {steps} --reps {reps}");
                    return ExitCode::from(2);
                }
                run_bench(threads, || keyhole::bench::raytrace(n, steps, reps))
            }
            BenchKind::Flow { n, steps, threads } => {
                if !(8..=1024).contains(&n) || steps == 0 {
                    eprintln!("error: bench flow needs 8 <= --n <= 1024 (cells per axis) and --steps >= 1, got --n {n} --steps {steps}");
                    return ExitCode::from(2);
                }
                run_bench(threads, || keyhole::bench::flow(n, steps))
            }
            BenchKind::DemPour { particles, steps, dt, threads } => {
                if particles == 0 || steps == 0 || dt.is_nan() || dt <= 0.0 || dt > 1.7e-5 {
                    eprintln!("error: bench dem-pour needs --particles >= 1, --steps >= 1 and 0 < --dt <= 1.7e-5 s (the Rayleigh time of its grains)");
                    return ExitCode::from(2);
                }
                run_bench(threads, || keyhole::bench::dem_pour(particles, steps, dt))
            }
        },
        Command::Sweep { case, power, speed, out, jobs, threads, quiet } => {
            if let Err(e) = set_threads(threads) {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
            if jobs == Some(0) {
                eprintln!("error: --jobs must be at least 1");
                return ExitCode::from(2);
            }
            // Ctrl-C stops the running cases with checkpoints; the next sweep goes on from them
            install_stop_handler();
            let stem = case.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "case".into());
            let out = out.unwrap_or_else(|| PathBuf::from("out").join(format!("{stem}-sweep")));
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            let opts = keyhole::sweep::SweepOptions {
                powers: power,
                speeds: speed,
                out: out.clone(),
                jobs: jobs.unwrap_or((cores / 2).max(1)),
                progress: !quiet,
            };
            match keyhole::sweep::sweep(&case, &opts) {
                Ok(points) => {
                    let failed = points.iter().filter(|p| p.status.starts_with("failed")).count();
                    if !quiet {
                        eprintln!("sweep: {} cases, {} failed; {}/{{sweep.csv, pv_map.png}}", points.len(), failed, out.display());
                    }
                    if keyhole::run::STOP_REQUESTED.load(std::sync::atomic::Ordering::SeqCst) {
                        eprintln!("sweep interrupted: the same command goes on from the checkpoints of the cases it stopped");
                        ExitCode::from(130)
                    } else if failed > 0 {
                        ExitCode::from(1)
                    } else {
                        ExitCode::SUCCESS
                    }
                }
                Err(e @ keyhole::sweep::SweepError::Input(_)) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Command::Docs => {
            // a closed pipe (`keyhole docs | head`) ends the output quietly
            let _ = std::io::Write::write_all(&mut std::io::stdout().lock(), reference::markdown().as_bytes());
            ExitCode::SUCCESS
        }
    }
}

/// `keyhole check`: the resolved case with a unit on every value, and the run's size.
fn print_check(setup: &Setup) {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    let text = toml::to_string(&setup.case).unwrap_or_default();
    let mut section = String::new();
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with("[[") {
            section = t.trim_matches(|c| c == '[' || c == ']').to_string() + "[]";
            let _ = writeln!(o, "{line}");
            continue;
        }
        if t.starts_with('[') {
            section = t.trim_matches(|c| c == '[' || c == ']').to_string();
            let _ = writeln!(o, "{line}");
            continue;
        }
        match t.split_once(" = ") {
            Some((key, _)) => {
                let path = if section.is_empty() { key.to_string() } else { format!("{section}.{key}") };
                match reference::unit_of(&path).filter(|u| !u.is_empty()) {
                    Some(u) => {
                        let _ = writeln!(o, "{line}  # {u}");
                    }
                    None => {
                        let _ = writeln!(o, "{line}");
                    }
                }
            }
            None => {
                let _ = writeln!(o, "{line}");
            }
        }
    }
    let g = &setup.grid;
    let _ = writeln!(o);
    let _ = writeln!(o, "# cells: {} ({} × {} × {}) of {} m", g.cells(), g.n[0], g.n[1], g.n[2], fmt_num(g.cell));
    let _ = writeln!(o, "# memory: about {:.1} MiB", memory_estimate(setup) as f64 / (1024.0 * 1024.0));
    let _ = writeln!(o, "# steps: about {}", estimate_steps(setup));
    if let Some(p) = &setup.powder {
        let tr = p.rayleigh_time();
        let _ = writeln!(
            o,
            "# grains: about {} ({}); DEM step {} s = {:.3} of the smallest grain's Rayleigh time ({:.3e} s)",
            p.estimated_grains(),
            match p.method {
                keyhole::dem::bed::Method::Rain => "rained, before the strike-off",
                keyhole::dem::bed::Method::Spread => "in the heap",
                keyhole::dem::bed::Method::None => "given",
            },
            fmt_num(p.dt),
            p.dt / tr,
            tr
        );
    }
    for w in &setup.warnings {
        let _ = writeln!(o, "# warning: {w}");
    }
    let _ = writeln!(o, "# the case is valid");
}

#[cfg(test)]
mod tests {
    use super::parse_wall_time;

    #[test]
    fn wall_times_read_seconds_units_and_compounds() {
        for (text, seconds) in [
            ("5400", 5400.0),
            ("0", 0.0),
            ("30s", 30.0),
            ("90m", 5400.0),
            ("2h", 7200.0),
            ("1.5h", 5400.0),
            ("1d", 86400.0),
            ("1h30m", 5400.0),
            ("2h 25m", 8700.0),
            (" 1d2h3m4s ", 93784.0),
        ] {
            assert_eq!(parse_wall_time(text), Ok(seconds), "{text:?}");
        }
        for text in ["", "two hours", "-5", "-1h", "2x", "1h30", "h", "inf", "NaN", "1h-30m"] {
            let e = parse_wall_time(text).expect_err(text);
            assert!(e.contains("is not a wall time") && e.contains("1h30m"), "{text:?}: {e}");
        }
    }
}

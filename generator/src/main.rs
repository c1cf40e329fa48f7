//! `generator` CLI (clap; `generator --help`, `generator SUBCOMMAND --help`).
//!
//! - `generator [generate] GRID [--crate DIR] [--name NAME] [--force] [--check]
//!   [--scalar f64|f32 --out PATH] [--export-qp PATH]`: run the pipeline on GRID, print a
//!   summary, and write the controller crate (default `generated/`, only for the grid
//!   recorded there) or one module; `generate` is the default subcommand.
//! - `generator inspect GRID [--json]`: the model and design report.
//! - `generator certify GRID [--exact] [--time-limit-s S]`: the iteration cap's sampling
//!   certificate and, with `--exact`, the exact cold-start certificate (`certify_cmd`).
//! - `generator import FILE …`: convert a MATPOWER case or a PSS/E RAW (+ DYR) file to
//!   grid.json (`import_cmd`).
//!
//! Files are written only after everything succeeded, through a temporary file or folder
//! renamed into place, so a failure never leaves a half-written or overwritten output.

use std::cell::RefCell;
use std::ffi::OsString;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

mod certify_cmd;
mod import_cmd;

use anyhow::{Context, Result, bail};
use clap::{Args, CommandFactory, Parser, Subcommand, ValueEnum};
use generator::crate_out::{self, CrateOptions};
use generator::grid::{Grid, LawKind, Scalar};
use generator::{export, pipeline, report};

/// A progress bar on stderr for the long, sampled stages, drawn only when stderr is a
/// terminal (so tests, pipes and CI logs stay clean).
struct Bar {
    bar: Option<indicatif::ProgressBar>,
    stage: RefCell<String>,
}

impl Bar {
    fn new() -> Bar {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(0);
            let style = indicatif::ProgressStyle::with_template(
                "{msg:>34} [{bar:30}] {pos}/{len} ({elapsed})",
            )
            .map(|s| s.progress_chars("=> "));
            if let Ok(style) = style {
                b.set_style(style);
            }
            b
        });
        Bar {
            bar,
            stage: RefCell::new(String::new()),
        }
    }

    fn update(&self, stage: &str, done: usize, total: usize) {
        let Some(bar) = &self.bar else { return };
        let mut current = self.stage.borrow_mut();
        if *current != stage {
            *current = stage.to_string();
            bar.set_length(total as u64);
            bar.reset();
            bar.set_message(stage.to_string());
        }
        bar.set_position(done as u64);
    }

    /// A spinner for a stage without progress reports, shown once it has run for a second.
    fn spinner(message: &str) -> Bar {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new_spinner();
            b.set_message(message.to_string());
            b.enable_steady_tick(std::time::Duration::from_millis(1000));
            b
        });
        Bar {
            bar,
            stage: RefCell::new(message.to_string()),
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

fn load(path: &str) -> Result<Grid> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {path}"))?;
    Grid::from_json(&text).with_context(|| format!("{path} is not a usable grid"))
}

/// Write `text` to `path` atomically (the library's [`generator::import::write_atomic`]:
/// a temporary file in the same folder, then a rename; removed again on failure).
fn write_atomic(path: &Path, text: &str) -> Result<()> {
    generator::import::write_atomic(path, text)
        .with_context(|| format!("cannot write {}", path.display()))
}

fn inspect(path: &str, json: bool) -> Result<()> {
    let grid = load(path)?;
    let bar = Bar::new();
    let inspection = report::inspect(grid, &|s, d, t| bar.update(s, d, t));
    let certificate = match &inspection {
        Ok(report::Inspection {
            designed: Some(d), ..
        }) => {
            let solver = &d.grid.controller.solver;
            let cap = generator::cap::certify(
                d,
                generator::cap::certificate_size(d),
                solver.max_iterations,
                &|done, total| bar.update("iteration cap (host solves)", done, total),
            );
            let worst = cap.as_ref().ok().and_then(|cap| {
                generator::cost::worst_case(
                    cap,
                    d.qp.nz,
                    d.qp.nc(),
                    d.discrete.dt_s,
                    solver.cpu_hz,
                    solver.budget_fraction.unwrap_or(1.0),
                )
            });
            Some(cap.map(|cap| certificate_report(&cap, worst.as_ref(), solver.cpu_hz)))
        }
        _ => None,
    };
    bar.finish();
    let inspection = inspection?;
    if json {
        let mut value = inspection.to_json();
        value["certificate"] = match &certificate {
            Some(Ok((c, _))) => c.clone(),
            Some(Err(e)) => serde_json::json!({ "error": e.to_string() }),
            None => serde_json::Value::Null,
        };
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        print!("{}", inspection.to_text());
        if let Some(Ok((_, text))) = &certificate {
            print!("{text}");
        }
    }
    // The model and its modes are printed even when the design fails: they explain it.
    if let Err(e) = &inspection.design {
        bail!("the design failed (the model report above is complete): {e}");
    }
    if let Some(Err(e)) = certificate {
        bail!("the iteration cap's certification failed (the reports above are complete): {e}");
    }
    Ok(())
}

/// The iteration cap's certificate and the certified M4F time, as JSON and as text.
fn certificate_report(
    cap: &generator::cap::IterationCap,
    worst: Option<&generator::cost::WorstCase>,
    cpu_hz: f64,
) -> (serde_json::Value, String) {
    let mut text = format!("Iteration cap {}\n", cap.cap);
    let cert = cap.certificate.as_ref();
    if let (Some(c), Some(w)) = (cert, cap.worst_seen) {
        text.push_str(&format!("  {}\n", c.summary(w)));
        for f in &c.families {
            text.push_str(&format!(
                "  {:<20} {:>7} QPs, worst {:>4}, median {:>3}\n",
                f.family.name(),
                f.solves,
                f.worst,
                f.median
            ));
        }
    }
    if let Some(w) = worst {
        text.push_str(&format!("  {}\n", w.summary(cpu_hz)));
    }
    let value = serde_json::json!({
        "cap": cap.cap,
        "worst_seen": cap.worst_seen,
        "samples": cert.map(|c| c.samples),
        "independent_samples": cert.map(|c| c.independent_samples),
        "epsilon": cert.map(|c| c.epsilon),
        "epsilon_independent": cert.map(|c| c.epsilon_independent),
        "confidence": cert.map(|c| c.confidence),
        "families": cert.map(|c| c.families.iter().map(|f| serde_json::json!({
            "family": f.family.name(),
            "solves": f.solves,
            "worst": f.worst,
            "median": f.median,
        })).collect::<Vec<_>>()),
        "m4f_worst_case": worst.map(|w| serde_json::json!({
            "instructions": w.instructions,
            "cycles": w.cycles,
            "time_s": w.time_s,
            "budget_s": w.budget_s,
        })),
    });
    (value, text)
}

/// hvdc-mpc generator: grid.json → Kron-reduced model → delay-compensated MPC → a
/// self-contained `no_std` controller crate.
#[derive(Debug, Parser)]
#[command(
    name = "generator",
    version,
    arg_required_else_help = true,
    after_help = "`generator GRID [OPTIONS]` is short for `generator generate GRID [OPTIONS]`.\n\
                  Set-up: `cargo run -p generator -- grid.json` regenerates the checked-in `generated/`."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Design the MPC for GRID and write the controller crate (the default subcommand).
    Generate(GenerateArgs),
    /// Print the model (power flow, Kron reduction, modes) and the design report of GRID.
    Inspect(InspectArgs),
    /// Convert a PSS/E RAW (+ DYR) or MATPOWER case into a grid.json.
    Import(import_cmd::ImportArgs),
    /// The iteration cap's evidence: the sampling certificate, and with --exact the exact
    /// cold-start certificate over the same box.
    Certify(certify_cmd::CertifyArgs),
}

/// The scalar type of one emitted module.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum ScalarArg {
    /// Double precision.
    F64,
    /// Single precision (the Cortex-M4F's native one).
    F32,
}

impl ScalarArg {
    fn scalar(self) -> Scalar {
        match self {
            ScalarArg::F64 => Scalar::F64,
            ScalarArg::F32 => Scalar::F32,
        }
    }
}

/// The default controller crate: the checked-in one, for the grid it records.
const DEFAULT_CRATE: &str = "generated";

#[derive(Debug, Args)]
#[command(
    after_help = "Output: without --crate and --out, the crate goes to `generated/`, but only if \
                  `generated/` was generated from this very GRID (its preamble names it); for any \
                  other grid pass --crate DIR (or --force). Files are written only after every \
                  stage succeeded, through a temporary file or folder moved into place."
)]
struct GenerateArgs {
    /// The grid description (grid.json; see docs/grid-json.md).
    #[arg(value_name = "GRID")]
    grid: String,
    /// Write the self-contained no_std controller crate (Cargo.toml, src/lib.rs, solver,
    /// MPC step, f64 and f32 constants) into DIR, replacing the crate there. DIR must be
    /// absent, empty, or a crate this generator emitted.
    #[arg(long = "crate", value_name = "DIR", conflicts_with = "out")]
    crate_dir: Option<String>,
    /// Package name of the crate [default: `generated` for the default output, else derived
    /// from the grid's `name`].
    #[arg(long, value_name = "NAME", conflicts_with = "out")]
    name: Option<String>,
    /// Write `generated/` even though it was generated from another grid.
    #[arg(long, conflicts_with_all = ["crate_dir", "out"])]
    force: bool,
    /// Write only the controller module of this scalar type (needs --out).
    #[arg(long, value_enum, value_name = "TYPE", requires = "out")]
    scalar: Option<ScalarArg>,
    /// Write the one module chosen by --scalar to PATH instead of a crate.
    #[arg(long, value_name = "PATH", requires = "scalar")]
    out: Option<String>,
    /// Write nothing; compare the output (every file of the crate, and no stray file; or
    /// the --out module) with what is on disk and fail if it differs.
    #[arg(long)]
    check: bool,
    /// Also write a batch of 1000 condensed QPs of the design (JSON) to PATH, for solver
    /// comparisons (see `tests/tests/export_qp.rs`).
    #[arg(long, value_name = "PATH")]
    export_qp: Option<String>,
    /// The control law to emit, overriding `controller.law`: `online` (the QP solver) or
    /// `explicit` (critical regions and a point-location tree, the solver as fallback).
    #[arg(long, value_enum, value_name = "LAW")]
    law: Option<LawArg>,
}

/// The control law of `--law`.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum LawArg {
    /// The online dual active-set QP solver.
    Online,
    /// The explicit law where it fits, the online solver outside its regions.
    Explicit,
}

impl LawArg {
    fn kind(self) -> LawKind {
        match self {
            LawArg::Online => LawKind::Online,
            LawArg::Explicit => LawKind::Explicit,
        }
    }
}

#[derive(Debug, Args)]
struct InspectArgs {
    /// The grid description (grid.json).
    #[arg(value_name = "GRID")]
    grid: String,
    /// Print the report as JSON (`{"model": …, "design": …}`) instead of text.
    #[arg(long)]
    json: bool,
}

fn scalar_name(s: Scalar) -> &'static str {
    match s {
        Scalar::F64 => "f64",
        Scalar::F32 => "f32",
    }
}

/// A path as it may appear in a preamble: as given, but never absolute (then its last
/// component only).
fn relative_name(path: &str) -> String {
    let p = Path::new(path);
    if p.is_absolute() {
        p.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    } else {
        path.to_string()
    }
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// Where the output goes.
enum Target {
    /// One module.
    Module { path: String, scalar: Scalar },
    /// A crate folder (`default` = `generated/` chosen without --crate).
    Crate { dir: String, default: bool },
}

/// The no-overwrite rule: the default output `generated/` only for the grid it records.
fn check_default_target(grid: &str) -> Result<()> {
    let dir = Path::new(DEFAULT_CRATE);
    let hint = "pass --crate DIR to write this grid's controller crate elsewhere (or --force to replace generated/)";
    match crate_out::generated_crate_source(dir) {
        Some(recorded) if same_file(&dir.join("..").join(&recorded), Path::new(grid)) => Ok(()),
        Some(recorded) => bail!(
            "{DEFAULT_CRATE}/ holds the controller of `{recorded}`, not of {grid}: not overwritten; {hint}"
        ),
        None => {
            bail!("no {DEFAULT_CRATE}/ generated by this generator in the current folder: {hint}")
        }
    }
}

/// The explicit law's figures, or why the online law is kept.
fn report_explicit(designed: &pipeline::Designed) {
    match &designed.explicit {
        None => {}
        Some(Ok(law)) => println!(
            "Explicit law: {} critical regions, {} distinct laws of u0, tree {} nodes, depth {}, \
             worst case {} hyperplane tests (list leaves included), flash {} bytes (f64) / {} bytes (f32), \
             enumerated in {:.2} s ({} LPs, {} neighbours by QP solve, {} facets unresolved)",
            law.regions.len(),
            law.laws.len(),
            law.tree.nodes.len(),
            law.tree.depth,
            law.tree.worst_tests,
            law.flash_bytes(8),
            law.flash_bytes(4),
            law.enumeration_s,
            law.lps,
            law.fallback_neighbours,
            law.unresolved_facets
        ),
        Some(Err(e)) => eprintln!("warning: {e}"),
    }
}

fn generate(args: &GenerateArgs) -> Result<ExitCode> {
    let target = match (&args.out, args.scalar, &args.crate_dir) {
        (Some(path), Some(s), _) => Target::Module {
            path: path.clone(),
            scalar: s.scalar(),
        },
        (_, _, Some(dir)) => Target::Crate {
            dir: dir.clone(),
            default: false,
        },
        _ => Target::Crate {
            dir: DEFAULT_CRATE.into(),
            default: true,
        },
    };
    let text = std::fs::read_to_string(&args.grid)
        .with_context(|| format!("cannot read {}", args.grid))?;
    if let Target::Crate { default: true, .. } = target
        && !args.force
    {
        // Bad input is reported first (parsing is cheap), then the output rule, before
        // the design's seconds are spent.
        Grid::from_json(&text).with_context(|| format!("{} is not a usable grid", args.grid))?;
        check_default_target(&args.grid)?;
    }
    let bar = Bar::new();
    let designed = pipeline::design_with_progress(&text, &|s, d, t| bar.update(s, d, t));
    bar.finish();
    let designed = designed.with_context(|| format!("{} is not a usable grid", args.grid))?;
    let designed = match args.law.map(LawArg::kind) {
        Some(LawKind::Explicit) if designed.explicit.is_none() => pipeline::with_explicit(designed),
        Some(LawKind::Online) => pipeline::Designed {
            explicit: None,
            ..designed
        },
        _ => designed,
    };
    report_explicit(&designed);
    let d = &designed.design;
    print!("{}", report::design_report(d)?.to_text());
    // The preamble names the input as given, but never an absolute path.
    let source_name = relative_name(&args.grid);
    let mut command = format!("cargo run -p generator -- {source_name}");
    match &target {
        Target::Module { path, scalar } => {
            command.push_str(&format!(" --scalar {} --out {path}", scalar_name(*scalar)));
        }
        Target::Crate { dir, default } => {
            if !default {
                command.push_str(&format!(" --crate {}", relative_name(dir)));
            }
        }
    }
    if let (Some(name), Target::Crate { .. }) = (&args.name, &target) {
        command.push_str(&format!(" --name {name}"));
    }
    if let Some(law) = args.law.map(LawArg::kind) {
        command.push_str(match law {
            LawKind::Online => " --law online",
            LawKind::Explicit => " --law explicit",
        });
    }
    let cap = &designed.cap;
    println!(
        "Solver: iteration cap {} (worst seen {} over {} host solves, median {}, {} not solved)",
        cap.cap,
        cap.worst_seen
            .map(|w| w.to_string())
            .unwrap_or_else(|| "not measured".into()),
        cap.solves,
        cap.median_seen
            .map(|w| w.to_string())
            .unwrap_or_else(|| "-".into()),
        cap.unsolved
    );
    if let (Some(c), Some(w)) = (&cap.certificate, cap.worst_seen) {
        println!("Solver: {} (sampling {:.2} s)", c.summary(w), c.elapsed_s);
        for f in &c.families {
            println!(
                "  {:<20} {:>7} QPs, worst {:>4}, median {:>3} iterations, largest |W| {:>3}, {} not solved, {} by the fast path",
                f.family.name(),
                f.solves,
                f.worst,
                f.median,
                f.max_active,
                f.unsolved,
                f.fast_path
            );
        }
    }
    let solver = &d.grid.controller.solver;
    match generator::cost::worst_case(
        cap,
        d.qp.nz,
        d.qp.nc(),
        d.discrete.dt_s,
        solver.cpu_hz,
        solver.budget_fraction.unwrap_or(1.0),
    ) {
        Some(w) => println!("Solver: {}", w.summary(solver.cpu_hz)),
        None => println!(
            "Solver: no certified M4F time: generator/data/m4f_cost.json was measured for another size (re-run `bash firmware/cost-model.sh` on this design's controller)"
        ),
    }
    let scalars = match &target {
        Target::Module { scalar, .. } => vec![*scalar],
        Target::Crate { .. } => vec![Scalar::F64, Scalar::F32],
    };
    let mut modules = Vec::new();
    for &scalar in &scalars {
        let g = pipeline::emit(
            &designed,
            &text,
            &pipeline::Options {
                scalar,
                source_name: source_name.clone(),
                command: command.clone(),
            },
        )?;
        let path = match &target {
            Target::Module { path, .. } => path.clone(),
            Target::Crate { dir, .. } => format!("{dir}/{}", crate_out::controller_file(scalar)),
        };
        println!(
            "{}: NX = {}, NU = {}, N = {}, NZ = {}, NC = {}; constants {} bytes, state {} bytes -> {path}",
            scalar_name(scalar),
            d.qp.nx,
            d.qp.nu,
            d.qp.horizon,
            d.qp.nz,
            d.qp.nc(),
            g.constant_bytes(),
            pipeline::state_bytes(&designed, scalar)
        );
        modules.push(g.text);
    }
    // (path, bytes) of everything written, for the summary.
    let mut written: Vec<(String, usize)> = Vec::new();
    let mut stale = false;
    match &target {
        Target::Module { path, .. } => {
            let module = modules.concat();
            if args.check {
                let old = std::fs::read_to_string(path)
                    .unwrap_or_default()
                    .replace("\r\n", "\n");
                if old != module {
                    eprintln!("{path} is stale: run `{command}` and commit the result");
                    stale = true;
                } else {
                    println!("{path} is up to date");
                }
            } else {
                write_atomic(Path::new(path), &module)?;
                written.push((path.clone(), module.len()));
            }
        }
        Target::Crate { dir, default } => {
            let name = match (&args.name, default) {
                (Some(n), _) => n.clone(),
                (None, true) => DEFAULT_CRATE.to_string(),
                (None, false) => crate_out::crate_name_from_case(&d.grid.name),
            };
            let opts = CrateOptions {
                name: name.clone(),
                source_name: source_name.clone(),
                command: command.clone(),
            };
            let files = crate_out::crate_files(&designed, &text, &opts)?;
            let dir_path = PathBuf::from(dir);
            if args.check {
                let diffs = crate_out::compare_crate(&dir_path, &files)?;
                for diff in &diffs {
                    eprintln!("{dir}/{diff}: run `{command}` and commit the result");
                }
                stale = !diffs.is_empty();
                if !stale {
                    println!("{dir}/: crate `{name}` up to date ({} files)", files.len());
                }
            } else {
                crate_out::write_crate(&dir_path, &files)?;
                println!("Crate `{name}`: {} files in {dir}/", files.len());
                written.extend(
                    files
                        .iter()
                        .map(|f| (format!("{dir}/{}", f.path), f.text.len())),
                );
            }
        }
    }
    if let Some(path) = &args.export_qp {
        let spinner = Bar::spinner("exporting the QP batch");
        let params = export::export_parameters(d, 1000, 250, 0.1);
        let batch = params.and_then(|p| Ok((export::export_batch(d, &p)?, p.len())));
        spinner.finish();
        let (batch, count) = batch?;
        let json = serde_json::to_string(&batch)?;
        write_atomic(Path::new(path), &json)?;
        println!("QP batch: {count} instances");
        written.push((path.clone(), json.len()));
    }
    if !written.is_empty() {
        println!("Files written:");
        for (path, bytes) in &written {
            println!("  {path} ({bytes} bytes)");
        }
    }
    Ok(if stale {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

/// `generate` is the default subcommand: insert it when the first argument is not a
/// subcommand (nor `help`, `--help`, `--version`).
fn with_default_subcommand(mut args: Vec<OsString>) -> Vec<OsString> {
    let cmd = Cli::command();
    let known = |a: &str| {
        matches!(a, "help" | "-h" | "--help" | "-V" | "--version")
            || cmd
                .get_subcommands()
                .any(|s| s.get_name() == a || s.get_all_aliases().any(|al| al == a))
    };
    if let Some(first) = args.get(1)
        && !known(&first.to_string_lossy())
    {
        args.insert(1, OsString::from("generate"));
    }
    args
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Generate(args) => generate(&args),
        Command::Inspect(args) => {
            inspect(&args.grid, args.json)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Import(args) => {
            import_cmd::run(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Certify(args) => {
            certify_cmd::run(&args)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse_from(with_default_subcommand(std::env::args_os().collect()));
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", error_text(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes joined by ": ", each cause once: a cause whose text the message
/// already contains (an error that prints its source, e.g. `ImportError::Grid`) is skipped.
fn error_text(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

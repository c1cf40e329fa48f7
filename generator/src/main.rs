//! `generator` CLI.
//!
//! - `generator GRID [--export-qp PATH]`: run the pipeline on GRID and print a summary;
//!   with `--export-qp`, also write the QP batch.
//! - `generator inspect GRID [--json]`: the model and design report.
//!
//! Files are written only after everything succeeded, through a temporary file renamed
//! into place, so a failure never leaves a half-written or overwritten output.

use std::cell::RefCell;
use std::io::IsTerminal;
use std::path::Path;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use generator::grid::{Grid, LawKind, Scalar};
use generator::{design, export, linearise, operating_point, pipeline, report};

const USAGE: &str = "usage: generator GRID.json [--law online|explicit] [--export-qp PATH]\n       generator inspect GRID.json [--json]";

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

/// Write `text` to `path` atomically (temporary file in the same folder, then rename).
fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty());
    if let Some(dir) = dir {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    std::fs::write(&tmp, text).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("cannot move {} into place", tmp.display()))?;
    Ok(())
}

fn inspect(path: &str, json: bool) -> Result<()> {
    let grid = load(path)?;
    let op = operating_point::compute(&grid)?;
    let model = linearise::linearise(&op);
    let rep = report::model_report(&grid, &op, &model)?;
    let design = if grid.hvdc.is_empty() {
        None
    } else {
        let bar = Bar::new();
        let d = design::design_with_progress(grid, &|s, d, t| bar.update(s, d, t));
        bar.finish();
        Some(report::design_report(&d?)?)
    };
    if json {
        let value = serde_json::json!({ "model": rep, "design": design });
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        print!("{}", rep.to_text());
        match &design {
            Some(d) => print!("{}", d.to_text()),
            None => println!("No VSC-HVDC link: modal analysis only, no controller."),
        }
    }
    Ok(())
}

struct GenerateArgs {
    grid: String,
    scalar: Option<Scalar>,
    out: Option<String>,
    check: bool,
    export_qp: Option<String>,
    law: Option<LawKind>,
}

fn parse_generate(args: &[String]) -> Result<GenerateArgs> {
    let mut g = GenerateArgs {
        grid: String::new(),
        scalar: None,
        out: None,
        check: false,
        export_qp: None,
        law: None,
    };
    let mut grid = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--export-qp" => {
                g.export_qp = Some(it.next().context("--export-qp needs a PATH")?.clone())
            }
            "--out" => g.out = Some(it.next().context("--out needs a PATH")?.clone()),
            "--check" => g.check = true,
            "--law" => {
                g.law = Some(match it.next().map(String::as_str) {
                    Some("online") => LawKind::Online,
                    Some("explicit") => LawKind::Explicit,
                    other => bail!("--law takes online or explicit, not {other:?}"),
                })
            }
            "--scalar" => {
                g.scalar = Some(match it.next().map(String::as_str) {
                    Some("f64") => Scalar::F64,
                    Some("f32") => Scalar::F32,
                    other => bail!("--scalar takes f64 or f32, not {other:?}"),
                })
            }
            s if s.starts_with('-') => bail!("unknown option {s}\n{USAGE}"),
            s => {
                if grid.replace(s.to_string()).is_some() {
                    bail!("more than one grid file given\n{USAGE}");
                }
            }
        }
    }
    g.grid = grid.context(USAGE)?;
    if g.out.is_some() && g.scalar.is_none() {
        bail!("--out writes one module: say which with --scalar f64 or --scalar f32");
    }
    Ok(g)
}

fn scalar_name(s: Scalar) -> &'static str {
    match s {
        Scalar::F64 => "f64",
        Scalar::F32 => "f32",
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
    let text = std::fs::read_to_string(&args.grid)
        .with_context(|| format!("cannot read {}", args.grid))?;
    let bar = Bar::new();
    let designed = pipeline::design_with_progress(&text, &|s, d, t| bar.update(s, d, t));
    bar.finish();
    let designed = designed.with_context(|| format!("{} is not a usable grid", args.grid))?;
    let designed = match args.law {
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
    let source_name = if Path::new(&args.grid).is_absolute() {
        Path::new(&args.grid)
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    } else {
        args.grid.clone()
    };
    let scalars = match args.scalar {
        Some(s) => vec![s],
        None => vec![Scalar::F64, Scalar::F32],
    };
    let mut command = format!("cargo run -p generator -- {source_name}");
    if let Some(s) = args.scalar {
        command.push_str(&format!(" --scalar {}", scalar_name(s)));
    }
    if let Some(law) = args.law {
        command.push_str(match law {
            LawKind::Online => " --law online",
            LawKind::Explicit => " --law explicit",
        });
    }
    if let Some(out) = &args.out {
        command.push_str(&format!(" --out {out}"));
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
    let mut stale = false;
    let mut outputs = Vec::new();
    for scalar in scalars {
        let options = pipeline::Options {
            scalar,
            source_name: source_name.clone(),
            command: command.clone(),
        };
        let g = pipeline::emit(&designed, &text, &options)?;
        let path = args
            .out
            .clone()
            .unwrap_or_else(|| format!("generated/src/controller_{}.rs", scalar_name(scalar)));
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
        outputs.push((path, g.text));
    }
    if args.check {
        for (path, text) in &outputs {
            let old = std::fs::read_to_string(path)
                .unwrap_or_default()
                .replace("\r\n", "\n");
            if &old != text {
                eprintln!("{path} is stale: run `{command}` and commit the result");
                stale = true;
            } else {
                println!("{path} is up to date");
            }
        }
    } else {
        for (path, text) in &outputs {
            write_atomic(Path::new(path), text)?;
        }
    }
    if let Some(path) = &args.export_qp {
        let params = export::export_parameters(d, 1000, 250, 0.1)?;
        let batch = export::export_batch(d, &params)?;
        write_atomic(Path::new(path), &serde_json::to_string(&batch)?)?;
        println!("QP batch: {} instances written to {path}", params.len());
    }
    Ok(if stale {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

fn run(args: &[String]) -> Result<ExitCode> {
    match args {
        [cmd, path, rest @ ..] if cmd == "inspect" => {
            let json = match rest {
                [] => false,
                [flag] if flag == "--json" => true,
                _ => bail!("{USAGE}"),
            };
            inspect(path, json)?;
            Ok(ExitCode::SUCCESS)
        }
        [] => bail!("{USAGE}"),
        _ => generate(&parse_generate(args)?),
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

//! `generator` CLI: `generator GRID` runs the pipeline; `generator inspect GRID [--json]`
//! prints the model report.

use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use generator::{design, grid::Grid, linearise, operating_point, report};

fn usage() -> &'static str {
    "usage: generator GRID.json\n       generator inspect GRID.json [--json]"
}

fn load(path: &str) -> Result<Grid> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {path}"))?;
    Grid::from_json(&text).with_context(|| format!("{path} is not a usable grid"))
}

fn inspect(path: &str, json: bool) -> Result<()> {
    let grid = load(path)?;
    let op = operating_point::compute(&grid)?;
    let model = linearise::linearise(&op);
    let rep = report::model_report(&grid, &op, &model);
    let design = if grid.hvdc.is_empty() {
        None
    } else {
        Some(report::design_report(&design::design(grid)?))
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

fn run(args: &[String]) -> Result<()> {
    match args {
        [cmd, path, rest @ ..] if cmd == "inspect" => {
            let json = match rest {
                [] => false,
                [flag] if flag == "--json" => true,
                _ => bail!("{}", usage()),
            };
            inspect(path, json)
        }
        [path] if !path.starts_with('-') => inspect(path, false),
        _ => bail!("{}", usage()),
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

//! `generator import FILE [--dyr FILE.dyr] [--machines FILE.json] [--out grid.json]
//! [--link FROM:TO:RATING_MW]… [--controller FILE.json] [--f-hz HZ]`: convert a grid in
//! another format to grid.json.
//!
//! Formats: MATPOWER case files (`.m`, version 2) and PSS/E RAW files (`.raw`, versions 33–35,
//! with `--dyr` for GENCLS/GENROU/GENSAL machine data). The written file is validated as
//! grid.json is, then written atomically (an existing `--out` is never touched on failure).
//! Every dropped, approximated or defaulted element is printed and kept in the file's
//! `import` key.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use generator::grid::limits;
use generator::import::{self, ImportReport, LinkSpec, MachineTable, Settings, matpower};

/// Arguments of `generator import`.
#[derive(clap::Args, Clone, Debug)]
pub struct ImportArgs {
    /// The grid to import: a MATPOWER case file (`.m`, version 2) or a PSS/E RAW file
    /// (`.raw`, versions 33–35).
    pub file: PathBuf,
    /// PSS/E DYR dynamic data for the units (GENCLS, GENROU, GENSAL → classical machines).
    #[arg(long, value_name = "FILE.dyr")]
    pub dyr: Option<PathBuf>,
    /// Machine data supplement: `{"default": {h_s, xd_prime_pu, ra_pu, d_pu, s_mva},
    /// "machines": [{"bus", "id", h_s, …}]}` (docs/import.md); units it does not list get its
    /// default, else the stated defaults.
    #[arg(long, value_name = "FILE.json")]
    pub machines: Option<PathBuf>,
    /// Where to write grid.json (default: the source's name with `.json`, in the current folder).
    #[arg(long, value_name = "grid.json")]
    pub out: Option<PathBuf>,
    /// Add a VSC-HVDC link between two buses with the stated link defaults (repeatable).
    #[arg(long = "link", value_name = "FROM:TO:RATING_MW")]
    pub links: Vec<LinkSpec>,
    /// A JSON file with the `controller` section to write (default: all defaults).
    #[arg(long, value_name = "FILE.json")]
    pub controller: Option<PathBuf>,
    /// Nominal frequency, Hz, when the source has none (default 60).
    #[arg(long, value_name = "HZ")]
    pub f_hz: Option<f64>,
}

fn default_out(file: &Path) -> PathBuf {
    let stem = file
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "grid".into());
    PathBuf::from(format!("{stem}.json"))
}

/// Import `args.file` and write grid.json.
pub fn run(args: &ImportArgs) -> Result<()> {
    let ext = args
        .file
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let machines = match &args.machines {
        Some(p) => MachineTable::from_machines_file(p)?,
        None => MachineTable::stated_defaults(),
    };
    let settings = Settings {
        links: args.links.clone(),
        controller: args
            .controller
            .as_deref()
            .map(Settings::controller_from_file)
            .transpose()?,
        f_hz: args.f_hz,
    };
    let grid = match ext.as_str() {
        "m" => {
            if let Some(dyr) = &args.dyr {
                bail!(
                    "--dyr {}: DYR data goes with PSS/E RAW files; give a MATPOWER case its machines with --machines FILE.json",
                    dyr.display()
                );
            }
            matpower::import(&args.file, Some(&machines), &settings)?
        }
        "raw" => {
            let raw_text = std::fs::read_to_string(&args.file)
                .with_context(|| format!("cannot read {}", args.file.display()))?;
            let raw_name = import::source_name(&args.file);
            let dyr_text = match &args.dyr {
                Some(p) => Some((
                    std::fs::read_to_string(p)
                        .with_context(|| format!("cannot read {}", p.display()))?,
                    import::source_name(p),
                )),
                None => None,
            };
            if args.machines.is_some() {
                bail!("--machines: a PSS/E RAW file takes its machine data from --dyr FILE.dyr");
            }
            import::psse::import(
                &raw_text,
                &raw_name,
                dyr_text.as_ref().map(|(t, n)| (t.as_str(), n.as_str())),
                &settings,
            )?
        }
        _ => bail!(
            "{}: unknown format (expected a MATPOWER case file, .m, or a PSS/E RAW file, .raw)",
            args.file.display()
        ),
    };
    let out = args.out.clone().unwrap_or_else(|| default_out(&args.file));
    let text = import::grid_to_json(&grid)?;
    import::write_atomic(&out, &text).with_context(|| format!("cannot write {}", out.display()))?;
    if let Some(report) = &grid.import {
        print!("{}", report_text(report));
    }
    println!("wrote {}", out.display());
    if grid.buses.len() > limits::MAX_BUSES {
        println!(
            "note: {} buses; the generator takes at most {} (grid::limits::MAX_BUSES)",
            grid.buses.len(),
            limits::MAX_BUSES
        );
    }
    Ok(())
}

/// The import report as text: counts, then every listed element.
pub fn report_text(r: &ImportReport) -> String {
    let mut s = format!("import of {} ({})\n", r.source, r.format);
    let counts: Vec<String> = r.counts.iter().map(|(k, v)| format!("{v} {k}")).collect();
    s.push_str(&format!("  {}\n", counts.join(", ")));
    for (title, list) in [
        ("dropped", &r.dropped),
        ("approximated", &r.approximated),
        ("defaults used", &r.defaults_used),
        ("ignored", &r.ignored),
    ] {
        s.push_str(&format!("{title} ({}):\n", list.len()));
        for item in list {
            s.push_str(&format!("  - {item}\n"));
        }
    }
    if !r.kept_as_given.is_empty() {
        s.push_str(&format!("kept as given ({}):\n", r.kept_as_given.len()));
        for item in &r.kept_as_given {
            s.push_str(&format!("  - {item}\n"));
        }
    }
    s
}

//! `--generator-cost`: wall time and peak memory of the generator binary itself
//! (`target/release/generator`, build excluded) on temp grids of N = 10, 20, 50 and
//! d_max = 0, 5, with `--scalar f64 --out` a temp file (checked-in files untouched).

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use crate::Args;
use crate::timing::{self, DELAYS, HORIZONS};

fn field<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    text.lines()
        .find_map(|l| l.trim().strip_prefix(key))
        .map(str::trim)
}

/// Entry point.
pub fn run(args: &Args) -> Result<(), String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let generator = exe
        .parent()
        .map(|p| p.join("generator"))
        .unwrap_or_else(|| PathBuf::from("target/release/generator"));
    if !generator.exists() {
        return Err(format!(
            "{} not found: run `cargo build --release -p generator` first",
            generator.display()
        ));
    }
    let have_time = std::path::Path::new("/usr/bin/time").exists();
    let base = std::fs::read_to_string(&args.grid).map_err(|e| format!("{}: {e}", args.grid))?;
    let dir = std::env::temp_dir().join(format!("bench-gencost-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    println!(
        "| grid | region_samples | wall s (our clock) | wall (time -v) | user s | max RSS (KiB) | output bytes |"
    );
    println!("|---|---|---|---|---|---|---|");
    let mut variants = vec![(None, None)];
    for h in HORIZONS {
        for d in DELAYS {
            variants.push((Some(h), Some(d)));
        }
    }
    for (h, d) in variants {
        let (label, grid_path, samples) = match (h, d) {
            (Some(h), Some(d)) => {
                let text = timing::variant_grid(&base, h, d, timing::region_samples_for(h))?;
                let p = dir.join(format!("grid-N{h}-d{d}.json"));
                std::fs::write(&p, text).map_err(|e| e.to_string())?;
                (
                    format!("N = {h}, d_max = {d}"),
                    p,
                    timing::region_samples_for(h).unwrap_or(300),
                )
            }
            _ => (
                "shipped grid.json (N = 10, d_max = 5)".to_string(),
                PathBuf::from(&args.grid),
                300,
            ),
        };
        let out = dir.join("controller.rs");
        let mut cmd = if have_time {
            let mut c = Command::new("/usr/bin/time");
            c.arg("-v").arg(&generator);
            c
        } else {
            Command::new(&generator)
        };
        cmd.arg(&grid_path)
            .args(["--scalar", "f64", "--out"])
            .arg(&out);
        let t0 = Instant::now();
        let res = cmd.output().map_err(|e| e.to_string())?;
        let wall = t0.elapsed().as_secs_f64();
        if !res.status.success() {
            return Err(format!(
                "generator failed on {label}: {}",
                String::from_utf8_lossy(&res.stderr)
            ));
        }
        let err = String::from_utf8_lossy(&res.stderr).to_string();
        let bytes = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0);
        println!(
            "| {label} | {samples} | {wall:.2} | {} | {} | {} | {bytes} |",
            field(&err, "Elapsed (wall clock) time (h:mm:ss or m:ss):").unwrap_or("n/a"),
            field(&err, "User time (seconds):").unwrap_or("n/a"),
            field(&err, "Maximum resident set size (kbytes):").unwrap_or("n/a"),
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

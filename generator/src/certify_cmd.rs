//! `generator certify GRID [--exact] [--time-limit-s S]`: the iteration cap's evidence for
//! GRID: the sampling certificate's families (always) and, with `--exact`, the exact
//! cold-start certificate of `generator::ascertain` over the same box.

use anyhow::{Context, Result, bail};
use generator::ascertain::{self, ExactOptions};
use generator::{cap, pipeline};

/// Arguments of `generator certify`.
#[derive(clap::Args, Clone, Debug)]
pub struct CertifyArgs {
    /// The grid description (grid.json).
    #[arg(value_name = "GRID")]
    pub grid: String,
    /// Also run the exact certificate (partition of the box, ASCertain-style).
    #[arg(long)]
    pub exact: bool,
    /// Wall-time limit of the exact certificate, s (past it: a lower bound, no certificate).
    #[arg(long, value_name = "S", default_value_t = 600.0)]
    pub time_limit_s: f64,
    /// Certify over the sampling box scaled by this factor (0 < F ≤ 1 for a sub-box).
    #[arg(long, value_name = "F", default_value_t = 1.0)]
    pub box_scale: f64,
}

/// Run `generator certify`.
pub fn run(args: &CertifyArgs) -> Result<()> {
    if !(args.time_limit_s.is_finite() && args.time_limit_s > 0.0) {
        bail!(
            "--time-limit-s = {}: must be a positive number of seconds",
            args.time_limit_s
        );
    }
    if !(args.box_scale.is_finite() && args.box_scale > 0.0) {
        bail!(
            "--box-scale = {}: must be a positive factor",
            args.box_scale
        );
    }
    let text = std::fs::read_to_string(&args.grid)
        .with_context(|| format!("cannot read {}", args.grid))?;
    let designed =
        pipeline::design(&text).with_context(|| format!("{} is not a usable grid", args.grid))?;
    let d = &designed.design;
    let half = cap::region_half_widths(d);
    let exact_half = &half * args.box_scale;
    println!(
        "QP: NZ = {}, NC = {} (n_eq = {}), NX = {}; box |p_i| <= {:?}",
        d.qp.nz,
        d.qp.nc(),
        d.qp.n_eq,
        d.qp.nx,
        half.as_slice()
    );
    match (&designed.cap.certificate, designed.cap.worst_seen) {
        (Some(c), Some(w)) => {
            println!("{}", c.summary(w));
            for f in &c.families {
                println!(
                    "  {:<20} {:>7} solves, worst {:>4}, median {:>4}, unsolved {}",
                    f.family.name(),
                    f.solves,
                    f.worst,
                    f.median,
                    f.unsolved
                );
            }
        }
        _ => println!("sampling certificate: not measured (the QP fits no host size class)"),
    }
    if args.exact {
        let cert = ascertain::certify_exact(
            &d.qp,
            &exact_half,
            ExactOptions {
                time_limit_s: args.time_limit_s,
                keep_pieces: false,
            },
        )?;
        println!("{}", cert.summary());
        // The witness through the embedded solver itself (the host solve of the sampling).
        match cap::cold_iterations(&d.qp, std::slice::from_ref(&cert.witness)) {
            Some(v) => {
                for (status, iterations) in v {
                    println!(
                        "witness through the embedded solver (cold): {iterations} iterations, {status}"
                    );
                }
            }
            None => println!("witness not re-solved: the QP fits no host size class"),
        }
    }
    Ok(())
}

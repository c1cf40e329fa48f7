//! The explicit control law (`controller.law = "explicit"`) on its checked-in fixture
//! `tests/fixtures/explicit_n1/` (the shipped grid with N = 1, d_max = 0 and the angle bound
//! off: the input box only): the fixture is what the generator emits, deterministically;
//! the table lookup matches the online solver's exact solution to 1e-9 on sampled states of
//! the design box; the enumerated regions' inequalities select exactly one region whose
//! law is the exact QP solution; outside the box the controller falls back to the online
//! solver and says so.
//!
//! The full coverage run (200,000 states) is ignored in CI:
//! `cargo test -p e2e --test explicit_law -- --ignored`.

#![cfg(test)]

use std::sync::OnceLock;

use generated::{estimator, explicit, fast, integrity, mpc, qp};
use generator::design::SplitMix;
use generator::grid::Scalar;
use generator::pipeline::{self, Designed};

#[path = "../fixtures/explicit_n1/controller_f64.rs"]
#[rustfmt::skip]
#[allow(clippy::approx_constant, dead_code)]
mod fixture_f64;

#[path = "../fixtures/explicit_n1/controller_f32.rs"]
#[rustfmt::skip]
#[allow(clippy::approx_constant, dead_code)]
mod fixture_f32;

const FIXTURE: &str = "tests/fixtures/explicit_n1";

/// The fixture's tables (the explicit law's included) have the CRC the generator emitted,
/// and the explicit tables are part of it: the same fixture designed online has another.
#[test]
fn the_fixture_tables_are_intact() {
    assert!(fixture_f64::constants_intact());
    assert!(fixture_f32::constants_intact());
    let g = pipeline::emit(designed(), &grid_text(), &options(Scalar::F32)).expect("emit");
    assert!(g.emitted.explicit.is_some());
    assert_eq!(
        generator::emit::constants_crc32(&g.emitted),
        fixture_f32::CONSTANTS_CRC32
    );
    let mut online = g.emitted.clone();
    online.explicit = None;
    assert_ne!(
        generator::emit::constants_crc32(&online),
        fixture_f32::CONSTANTS_CRC32
    );
}

fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn grid_text() -> String {
    std::fs::read_to_string(root().join(FIXTURE).join("grid.json")).expect("fixture grid.json")
}

fn designed() -> &'static Designed {
    static D: OnceLock<Designed> = OnceLock::new();
    D.get_or_init(|| pipeline::design(&grid_text()).expect("the fixture designs"))
}

fn options(scalar: Scalar) -> pipeline::Options {
    let s = match scalar {
        Scalar::F64 => "f64",
        Scalar::F32 => "f32",
    };
    pipeline::Options {
        scalar,
        source_name: format!("{FIXTURE}/grid.json"),
        command: format!(
            "cargo run -p generator -- {FIXTURE}/grid.json --scalar {s} --out {FIXTURE}/controller_{s}.rs"
        ),
    }
}

#[test]
fn fixture_is_fresh_and_generation_is_deterministic() {
    let text = grid_text();
    for (scalar, file) in [
        (Scalar::F64, "controller_f64.rs"),
        (Scalar::F32, "controller_f32.rs"),
    ] {
        let first = pipeline::emit(designed(), &text, &options(scalar)).expect("emit");
        // A second, independent design and emission gives the same bytes.
        let again = pipeline::generate(&text, &options(scalar)).expect("generate");
        assert_eq!(
            first.text, again.text,
            "{file}: generation is not deterministic"
        );
        assert!(
            first.emitted.explicit.is_some(),
            "{file}: no explicit tables emitted"
        );
        let on_disk = std::fs::read_to_string(root().join(FIXTURE).join(file)).unwrap_or_default();
        assert!(
            on_disk.replace("\r\n", "\n") == first.text,
            "{FIXTURE}/{file} is stale: run `{}`",
            options(scalar).command
        );
    }
}

/// The online solver's exact solution ũ₀ at p (cold start), with the fixture's own data.
fn online_u0(p: &[f64; fixture_f64::NX]) -> ([f64; fixture_f64::NU], qp::Status) {
    use fixture_f64 as c;
    let d = &c::DATA;
    let mut f = [0.0; c::NZ];
    for (i, fi) in f.iter_mut().enumerate() {
        *fi = d.f0[i] + d.f[i].iter().zip(p.iter()).map(|(a, b)| a * b).sum::<f64>();
    }
    let mut w = [0.0; c::NC];
    for (i, wi) in w.iter_mut().enumerate() {
        *wi = d.w0[i] + d.s[i].iter().zip(p.iter()).map(|(a, b)| a * b).sum::<f64>();
    }
    let mut ws: Box<qp::Workspace<f64, { c::NZ }, { c::NC }>> = Box::default();
    let info = qp::solve(&d.qp, &f, &w, d.z_lower, d.z_upper, &d.settings, &mut ws);
    let mut u = [0.0; c::NU];
    u.copy_from_slice(&ws.z()[..c::NU]);
    (u, info.status)
}

fn sample_box(rng: &mut SplitMix) -> [f64; fixture_f64::NX] {
    let mut p = [0.0; fixture_f64::NX];
    for (v, h) in p.iter_mut().zip(fixture_f64::EXPLICIT_HALF_WIDTH.iter()) {
        *v = rng.symmetric() * h;
    }
    p
}

fn coverage(samples: usize) {
    let mut rng = SplitMix(0xC0DE_0013);
    let mut worst = 0.0f64;
    for k in 0..samples {
        let p = sample_box(&mut rng);
        let u = explicit::locate(&fixture_f64::EXPLICIT, &p)
            .unwrap_or_else(|| panic!("sample {k} {p:?} of the design box has no law"));
        let (exact, status) = online_u0(&p);
        assert_eq!(status, qp::Status::Solved, "sample {k}: online solver");
        for (a, b) in u.iter().zip(exact.iter()) {
            worst = worst.max((a - b).abs());
        }
        assert!(
            worst <= 1e-9,
            "sample {k} {p:?}: explicit {u:?} vs online {exact:?} (error {worst:e})"
        );
    }
    println!("{samples} samples: largest |explicit − online| = {worst:e} pu");
}

#[test]
fn explicit_matches_online_solver_on_coverage_samples() {
    coverage(20_000);
}

#[test]
#[ignore = "200,000 samples: run with -- --ignored"]
fn explicit_matches_online_solver_on_200k_samples() {
    coverage(200_000);
}

#[test]
fn region_inequalities_select_one_region_whose_law_is_exact() {
    let d = designed();
    let law = match &d.explicit {
        Some(Ok(law)) => law,
        other => panic!("no explicit law: {other:?}"),
    };
    assert_eq!(law.unresolved_facets, 0);
    let qp_data = &d.design.qp;
    let stacked = generator::explicit::Stacked::new(qp_data);
    let mut rng = SplitMix(0x0E61_0A5E);
    let points: Vec<nalgebra::DVector<f64>> = (0..2000)
        .map(|_| nalgebra::DVector::from_column_slice(&sample_box(&mut rng)))
        .collect();
    let exact = generator::cap::exact_solutions(qp_data, &points).expect("exact solutions");
    for (p, z) in points.iter().zip(exact.iter()) {
        let interior = law
            .regions
            .iter()
            .filter(|r| r.violation(p) < -1e-9)
            .count();
        assert!(interior <= 1, "{p}: inside {interior} regions");
        let containing: Vec<_> = law
            .regions
            .iter()
            .filter(|r| r.violation(p) <= 1e-9)
            .collect();
        assert!(!containing.is_empty(), "{p}: in no region");
        for r in containing {
            let zr = &r.z_gain * p + &r.z_offset;
            let err = (&zr - z).abs().max();
            assert!(
                err <= 1e-9,
                "region {:?} at {p}: law off by {err:e}",
                r.active
            );
            // Its inequalities are the KKT conditions: z(p) primal feasible.
            let slack = &stacked.d + &stacked.e * p - &stacked.c * &zr;
            assert!(
                slack.min() >= -1e-9,
                "region {:?}: z(p) infeasible",
                r.active
            );
        }
    }
}

#[test]
fn outside_the_design_box_the_online_solver_takes_over() {
    use fixture_f64 as c;
    let mut explicit_ctrl = c::Controller::new();
    let mut online_ctrl = c::Controller::new();
    let mut rng = SplitMix(0xFA11_BAC4);
    for k in 0..200 {
        // Every other sample outside the box (speeds at 1.5 × the half-width).
        let outside = k % 2 == 1;
        let mut dev = sample_box(&mut rng);
        if outside {
            for (v, h) in dev
                .iter_mut()
                .zip(c::EXPLICIT_HALF_WIDTH.iter())
                .skip(c::NG)
            {
                *v = 1.5 * h * v.signum();
            }
        }
        let mut m = c::X_SS;
        for (mi, di) in m.iter_mut().zip(dev.iter()) {
            *mi += di;
        }
        let out = c::step(&mut explicit_ctrl, &m, 0.0, true);
        let reference = mpc::step(&c::DATA, &mut online_ctrl, &m, 0.0, true);
        online_ctrl = c::Controller::new();
        explicit_ctrl = c::Controller::new();
        assert_eq!(out.status, mpc::Status::Solved, "sample {k}");
        if outside {
            assert_eq!(out.law, mpc::LawUsed::OutsideRegion, "sample {k}");
            assert_eq!(
                out.command, reference.command,
                "sample {k}: not the online command"
            );
        } else {
            assert_eq!(out.law, mpc::LawUsed::Explicit, "sample {k}");
            assert_eq!(out.iterations, 0);
            for (a, b) in out.command.iter().zip(reference.command.iter()) {
                assert!((a - b).abs() <= 1e-9, "sample {k}: {a} vs {b}");
            }
        }
        assert_eq!(reference.law, mpc::LawUsed::Online);
    }
}

#[test]
fn f32_tables_agree_with_f64() {
    let mut rng = SplitMix(0xF32F_0013);
    let mut worst = 0.0f64;
    for _ in 0..5000 {
        let p = sample_box(&mut rng);
        let p32: [f32; fixture_f32::NX] = core::array::from_fn(|i| p[i] as f32);
        let (Some(u64_), Some(u32_)) = (
            explicit::locate(&fixture_f64::EXPLICIT, &p),
            explicit::locate(&fixture_f32::EXPLICIT, &p32),
        ) else {
            panic!("{p:?}: no law");
        };
        for (a, b) in u64_.iter().zip(u32_.iter()) {
            worst = worst.max((a - f64::from(*b)).abs());
        }
    }
    println!("f32 vs f64 explicit law: {worst:e} pu");
    assert!(worst <= 1e-4, "f32 tables off by {worst:e}");
}

#[allow(dead_code)]
mod sequence {
    include!("../../firmware/data/sequence.rs");
}

/// The host's replay of the firmware's recorded sequence through the f32 fixture, in the
/// firmware's output format (feature `explicit` of `firmware/`): the commands' bits, the
/// statuses, then `law L`. The states are replayed with age 0 (the fixture has d_max = 0).
fn host_replay() -> String {
    use std::fmt::Write;
    let mut c = fixture_f32::Controller::new();
    let mut text = String::new();
    for (k, (x, _age, arrived)) in sequence::INPUTS.iter().enumerate() {
        let out = fixture_f32::step(&mut c, x, 0.0, *arrived);
        let _ = write!(text, "{k}");
        for v in out.command {
            let _ = write!(text, " {:08x}", v.to_bits());
        }
        let _ = writeln!(
            text,
            " {} {} {} {}",
            out.status as u8, out.sample as u8, out.qp_status as u8, out.iterations
        );
        let _ = writeln!(text, "law {}", out.law as u8);
    }
    text
}

/// `firmware/data/expected_explicit_f32.txt` is the host's replay (the emulated target's
/// output is diffed against it: `firmware/README.md`). `UPDATE_GENERATED=1` rewrites it.
#[test]
fn firmware_expected_output_is_the_host_replay() {
    let text = host_replay();
    let path = root().join("firmware/data/expected_explicit_f32.txt");
    if std::env::var_os("UPDATE_GENERATED").is_some() && std::env::var_os("CI").is_none() {
        std::fs::write(&path, &text).expect("write the expected output");
    }
    let on_disk = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        on_disk == text,
        "{} is stale: rerun this test with UPDATE_GENERATED=1",
        path.display()
    );
    // The recorded states stay inside the design box: every step is a lookup.
    assert!(text.contains("law 1"), "no explicit step in the replay");
}

/// The shipped constraints (soft angle bound) at N = 1, d_max = 0: 100,000 states of the
/// design box through the tree against the exact solution. Prints the mismatches (the
/// enumeration reports unresolved facets there; this measures what they cost).
/// `cargo test -p e2e --test explicit_law -- --ignored shipped_n1` (the test profile is optimised)
#[test]
#[ignore = "enumerates the N = 1 shipped design (about a minute) and checks 100,000 states"]
fn shipped_n1_coverage() {
    let mut g: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("grid.json")).expect("grid.json"),
    )
    .expect("json");
    g["controller"]["horizon"] = 1.into();
    g["controller"]["delay"]["max_measurement_delay_samples"] = 0.into();
    g["controller"]["law"] = "explicit".into();
    g["controller"]["explicit"] = serde_json::json!({ "max_flash_bytes": 1u64 << 30 });
    let d = pipeline::design(&g.to_string()).expect("design");
    let law = match &d.explicit {
        Some(Ok(law)) => law,
        other => panic!("no explicit law: {other:?}"),
    };
    let mut rng = SplitMix(0x5A1D_0001);
    let points: Vec<nalgebra::DVector<f64>> = (0..100_000)
        .map(|_| nalgebra::DVector::from_fn(8, |i, _| rng.symmetric() * law.half_width[i]))
        .collect();
    let exact = generator::cap::exact_solutions(&d.design.qp, &points).expect("exact");
    let (mut off, mut uncovered, mut worst) = (0, 0, 0.0f64);
    for (p, z) in points.iter().zip(exact.iter()) {
        if !law.regions.iter().any(|r| r.violation(p) <= 1e-9) {
            uncovered += 1;
        }
        let u = law.evaluate(p).expect("inside the box");
        let e = (0..4).map(|i| (u[i] - z[i]).abs()).fold(0.0, f64::max);
        worst = worst.max(e);
        if e > 1e-9 {
            off += 1;
        }
    }
    println!(
        "N = 1 shipped: {} regions, {} unresolved facets; of 100,000 states {uncovered} in no region, {off} with |u0 − exact| > 1e-9 (worst {worst:e})",
        law.regions.len(),
        law.unresolved_facets
    );
    assert_eq!(
        off, 0,
        "{off} states off by more than 1e-9 (worst {worst:e})"
    );
}

/// A region or flash limit exceeded: the generator keeps the online law and the error
/// names the field and the value; an out-of-range limit is a grid error.
#[test]
fn limits_refuse_and_keep_the_online_law() {
    let base: serde_json::Value = serde_json::from_str(&grid_text()).expect("json");
    for (field, value, needle) in [
        ("max_regions", 3u64, "`max_regions` = 3"),
        ("max_flash_bytes", 1024, "`max_flash_bytes` = 1024"),
    ] {
        let mut g = base.clone();
        g["controller"]["explicit"] = serde_json::json!({ field: value });
        let text = g.to_string();
        let d = pipeline::design(&text).expect("design");
        let err = match &d.explicit {
            Some(Err(e)) => e.to_string(),
            other => panic!("{field} = {value}: expected a refusal, got {other:?}"),
        };
        assert!(
            err.contains(needle) && err.contains("online law is kept"),
            "{err}"
        );
        let emitted = pipeline::emit(&d, &text, &options(Scalar::F64)).expect("emit");
        assert!(emitted.emitted.explicit.is_none());
        assert!(emitted.text.contains("mpc::step(&DATA, controller"));
        assert!(!emitted.text.contains("EXPLICIT_NODES"));
    }
    let mut g = base;
    g["controller"]["explicit"] = serde_json::json!({ "max_regions": 0 });
    let err = generator::grid::Grid::from_json(&g.to_string())
        .map(|_| ())
        .and_then(|_| pipeline::design(&g.to_string()).map(|_| ()));
    let msg = err.expect_err("max_regions = 0 is accepted").to_string();
    assert!(
        msg.contains("controller.explicit") && msg.contains("`max_regions` = 0"),
        "{msg}"
    );
}

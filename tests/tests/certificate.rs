//! The iteration cap's sampling certificate (`generator::cap`, issue 10 item 3a): its
//! families, its scenario bound, its determinism across runs and thread counts, its input
//! range, and its statement in the emitted preamble.
//!
//! `cargo test -p e2e --test certificate -- --nocapture` prints the figures.

#![cfg(test)]

mod common_gen;

use common_gen::{SHIPPED, shipped_design};
use generator::cap::{self, Family};

#[test]
fn the_scenario_bound_is_the_stated_formula() {
    // 1 − (1 − ε)ⁿ = 1 − β, checked with powf rather than the library's log form.
    for n in [100usize, 2000, 100_000, 10_000_000] {
        let eps = cap::scenario_epsilon(n, cap::CERTIFICATE_RISK);
        let miss = (1.0 - eps).powf(n as f64);
        assert!(
            (miss - cap::CERTIFICATE_RISK).abs() < 1e-9,
            "n = {n}: (1 − ε)ⁿ = {miss}"
        );
        assert!(eps > 0.0 && eps < 1.0);
    }
    // ε ≈ ln(1/β)/n for large n: 13.8/n.
    let eps = cap::scenario_epsilon(100_000, 1e-6);
    assert!((eps - 1e-6f64.ln().abs() / 1e5).abs() < 1e-7, "{eps}");
    assert_eq!(cap::scenario_epsilon(0, 1e-6), 1.0);
}

#[test]
fn the_shipped_certificate_covers_every_family_and_is_in_the_preamble() {
    let designed = shipped_design();
    let c = &designed.cap;
    let cert = c
        .certificate
        .as_ref()
        .expect("the shipped design is measured");
    eprintln!(
        "cap {}: {} (sampling {:.2} s)",
        c.cap,
        cert.summary(c.worst_seen.unwrap_or(0)),
        cert.elapsed_s
    );
    for f in &cert.families {
        eprintln!("  {:?}: {:?}", f.family, f);
    }
    assert_eq!(cert.samples, 100_000, "the default n");
    assert_eq!(c.solves, cert.samples);
    assert_eq!(c.unsolved, 0, "every sampled QP is solved");
    assert_eq!(cert.families.len(), 4);
    for (f, family) in cert.families.iter().zip(Family::ALL) {
        assert_eq!(f.family, family);
        assert_eq!(f.solves, 25_000, "{family:?}");
        assert!(f.worst <= c.cap && f.worst > 0, "{family:?}");
    }
    // The cap is the worst case over all of them, with no margin.
    let worst = cert.families.iter().map(|f| f.worst).max();
    assert_eq!(worst, c.worst_seen);
    assert_eq!(Some(c.cap), c.worst_seen);
    assert_eq!(cert.independent_samples, 50_000);
    assert!((cert.confidence - (1.0 - cap::CERTIFICATE_RISK)).abs() < 1e-9);
    // The emitted modules state it: n, ε, the confidence and the worst case.
    for text in [
        include_str!("../../generated/src/controller_f64.rs"),
        include_str!("../../generated/src/controller_f32.rs"),
    ] {
        let preamble: String = text
            .lines()
            .take_while(|l| l.starts_with("//!"))
            .collect::<Vec<_>>()
            .join("\n");
        for needle in [
            format!("`MAX_ITERATIONS` = {}", c.cap),
            "n = 100000 QPs".to_string(),
            format!("ε = {:.2e}", cert.epsilon),
            format!("{:.6}", cert.confidence),
            format!("none above {} iterations", c.cap),
        ] {
            assert!(preamble.contains(&needle), "preamble lacks {needle:?}");
        }
    }
}

#[test]
fn the_certificate_is_the_same_on_any_number_of_threads() {
    let d = &shipped_design().design;
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| cap::certify(d, 4000, None, &|_, _| {}))
            .expect("certify")
    };
    let (mut one, mut three) = (run(1), run(3));
    let again = {
        let mut c = run(3);
        c.certificate.as_mut().expect("measured").elapsed_s = 0.0;
        c
    };
    for c in [&mut one, &mut three] {
        c.certificate.as_mut().expect("measured").elapsed_s = 0.0;
    }
    assert_eq!(one, three);
    assert_eq!(three, again);
    assert_eq!(one.solves, 4000);
    // n not a multiple of the chunk: every solve is counted.
    let odd = cap::certify(d, 1234, None, &|_, _| {}).expect("certify");
    assert_eq!(odd.solves, 1234);
    // A user's cap is taken as given, with the evidence still reported.
    let user = cap::certify(d, 1000, Some(500), &|_, _| {}).expect("certify");
    assert_eq!(user.cap, 500);
    assert!(user.worst_seen.is_some_and(|w| w < 500));
}

#[test]
fn certificate_samples_out_of_range_is_an_error_naming_it() {
    for bad in [0usize, 99, 10_000_001] {
        let mut v: serde_json::Value = serde_json::from_str(SHIPPED).expect("json");
        v["controller"]["solver"]["certificate_samples"] = serde_json::json!(bad);
        let err = generator::pipeline::design(&v.to_string())
            .expect_err("rejected")
            .to_string();
        for needle in ["controller.solver", "certificate_samples", &bad.to_string()] {
            assert!(err.contains(needle), "{bad}: {err}");
        }
    }
    // In range but too much work for the size (6e12 > 2e12): refused before it runs.
    let mut v: serde_json::Value = serde_json::from_str(SHIPPED).expect("json");
    v["controller"]["solver"]["certificate_samples"] = serde_json::json!(10_000_000);
    let start = std::time::Instant::now();
    let err = generator::pipeline::design(&v.to_string())
        .expect_err("rejected")
        .to_string();
    assert!(
        err.contains("certificate_samples") && err.contains("too long"),
        "{err}"
    );
    eprintln!("refused in {:.1} s: {err}", start.elapsed().as_secs_f64());
}

/// The certificate's counts are those of the controller's own code path: the worst chunk
/// of every family, replayed through the checked-in f64 controller (`generated::mpc::
/// solve_qp` on `controller_f64::DATA`: exact size NZ × NC × NX, the emitted Gram table,
/// fast law and setup maps) from the same parameters and the same warm starts, gives the
/// same status, iteration count and working set, and z bit for bit (the host size class of
/// the shipped QP is its exact size (41, 80, 8); see `generator::cap`'s size classes for
/// why padding variables would not be bit-exact). The pinned worst cases per family are
/// the replay's, not the certificate's.
#[test]
fn the_certified_counts_are_the_generated_controllers() {
    use generated::controller_f64 as c64;
    use generated::qp::{Status, Workspace};
    let designed = shipped_design();
    let d = &designed.design;
    let cert = designed
        .cap
        .certificate
        .as_ref()
        .expect("the shipped design is measured");
    // The generated controller with the host's iteration limit instead of the cap.
    let mut data = c64::DATA;
    data.settings.max_iter = cap::host_iteration_limit(d.qp.nz, d.qp.nc());
    let mut replayed_worst = Vec::new();
    for f in &cert.families {
        let trace = cap::trace_chunk(d, cert.samples, f.worst_chunk)
            .expect("tables")
            .expect("fits a size class");
        assert_eq!(trace.len(), cap::CHUNK_SOLVES);
        let mut ws = Box::new(Workspace::<f64, { c64::NZ }, { c64::NC }>::new());
        let mut worst = 0;
        let mut fast = 0;
        for (i, t) in trace.iter().enumerate() {
            if t.cold {
                ws.reset();
            }
            let p: [f64; c64::NX] = std::array::from_fn(|k| t.p[k]);
            let info = generated::mpc::solve_qp(&data, &mut ws, &p);
            let status = format!("{:?}", info.status);
            assert_eq!(
                status,
                format!("{:?}", t.status),
                "{:?} solve {i}",
                f.family
            );
            assert_eq!(info.iterations, t.iterations, "{:?} solve {i}", f.family);
            let active: Vec<(usize, bool)> = (0..ws.active_len())
                .filter_map(|k| ws.active(k))
                .map(|a| (a.index, a.upper))
                .collect();
            assert_eq!(active, t.active, "{:?} solve {i}: working set", f.family);
            for (k, (a, b)) in ws.z().iter().zip(t.z.iter()).enumerate() {
                assert_eq!(
                    a.to_bits(),
                    b.to_bits(),
                    "{:?} solve {i}: z[{k}] {a:e} vs {b:e}",
                    f.family
                );
            }
            if info.status != Status::Solved {
                ws.reset();
            }
            worst = worst.max(info.iterations);
            fast += usize::from(info.iterations == 0 && ws.seeded_len() == 0);
        }
        eprintln!(
            "{:?}: chunk {} replayed, worst {worst}, {fast} by the fast path",
            f.family, f.worst_chunk
        );
        assert_eq!(worst, f.worst, "{:?}", f.family);
        replayed_worst.push(worst);
    }
    // Pinned from the replay above (issue 10 (a), session 6; session 8: the base-guess
    // seed lowered the closed-loop family's worst from 105 to 104, the others unchanged).
    assert_eq!(replayed_worst, [86, 78, 102, 104]);
    assert_eq!(designed.cap.cap, 104);
}

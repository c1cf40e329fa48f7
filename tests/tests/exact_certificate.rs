//! The exact cold-start certificate (`generator::ascertain`, issue 10 item 3d) is exact:
//! on the explicit-law fixture `tests/fixtures/explicit_n1/` (N = 1, input box only) over
//! the sampling certificate's box, and on the same grid with the angle bound on (soft rows
//! with a slack: additions, removals and partial steps) over a smaller box, the embedded
//! solver's own cold-start iteration count at random parameters equals the count of the
//! piece that contains them; the exact worst case is at least the sampled cold worst case;
//! and the witness, solved, takes exactly the worst count.
//!
//! `cargo test -p e2e --test exact_certificate -- --nocapture` prints the figures.

#![cfg(test)]

use generator::ascertain::{self, ExactCertificate, ExactOptions};
use generator::cap::{self, Family};
use generator::condense::CondensedQp;
use generator::design::SplitMix;
use generator::pipeline::{self, Designed};
use nalgebra::DVector;

const FIXTURE: &str = include_str!("../fixtures/explicit_n1/grid.json");

/// Random parameters checked per partition.
const SAMPLES: usize = 400;

/// The fixture, with the angle bound set to `angle_max_rad` (None: as it is, box only).
fn design(angle_max_rad: Option<f64>) -> Designed {
    let mut v: serde_json::Value = serde_json::from_str(FIXTURE).expect("fixture JSON");
    if let Some(a) = angle_max_rad {
        v["controller"]["constraints"]["angle_max_rad"] = serde_json::json!(a);
        if let Some(c) = v["controller"].as_object_mut() {
            c.remove("law");
        }
    }
    pipeline::design(&v.to_string()).expect("the fixture variant designs")
}

fn certify(qp: &CondensedQp, half: &DVector<f64>) -> ExactCertificate {
    let cert = ascertain::certify_exact(
        qp,
        half,
        ExactOptions {
            time_limit_s: 300.0,
            keep_pieces: true,
        },
    )
    .expect("the exact certificate runs");
    println!("{}", cert.summary());
    assert!(cert.complete, "the partition did not finish");
    assert_eq!(cert.pieces, cert.pieces_kept.len());
    cert
}

/// The solver's cold count at SAMPLES random points of the box equals their piece's.
fn check_pieces(qp: &CondensedQp, half: &DVector<f64>, cert: &ExactCertificate, seed: u64) {
    let mut rng = SplitMix(seed);
    let params: Vec<DVector<f64>> = (0..SAMPLES)
        .map(|_| DVector::from_fn(half.len(), |i, _| rng.symmetric() * half[i]))
        .collect();
    let solved = cap::cold_iterations(qp, &params).expect("fits a size class");
    let mut worst_sampled = 0;
    for (p, (status, iterations)) in params.iter().zip(&solved) {
        let piece = cert
            .locate(p)
            .unwrap_or_else(|| panic!("p = {:?} lies in no piece", p.as_slice()));
        assert_eq!(
            piece.iterations,
            *iterations,
            "p = {:?}: the solver took {iterations} iterations ({status}), its piece says {}",
            p.as_slice(),
            piece.iterations
        );
        worst_sampled = worst_sampled.max(*iterations);
    }
    assert!(cert.worst >= worst_sampled);
    // The witness, solved, takes the exact worst count.
    let witness = cap::cold_iterations(qp, std::slice::from_ref(&cert.witness)).expect("fits");
    assert_eq!(
        witness[0].1,
        cert.worst,
        "the witness {:?} ({:?})",
        cert.witness.as_slice(),
        witness[0].0
    );
    assert!(cert.witness_radius >= ascertain::MIN_RADIUS);
    println!(
        "{SAMPLES} random parameters: every count equals its piece's; worst of them {worst_sampled}, exact {}",
        cert.worst
    );
}

#[test]
fn fixture_partition_is_exact_over_the_certificate_box() {
    let d = design(None);
    let qp = &d.design.qp;
    let half = cap::region_half_widths(&d.design);
    let cert = certify(qp, &half);
    check_pieces(qp, &half, &cert, 0xA5CE_0001);
    // At least the sampling certificate's cold worst cases, on the very same box.
    let sampled = d.cap.certificate.as_ref().expect("sampled");
    for f in &sampled.families {
        if matches!(f.family, Family::Interior | Family::Boundary) {
            assert!(
                cert.worst >= f.worst,
                "{}: sampled {} > exact {}",
                f.family.name(),
                f.worst,
                cert.worst
            );
        }
    }
}

#[test]
fn partition_with_soft_rows_is_exact() {
    let d = design(Some(1.0));
    let qp = &d.design.qp;
    assert!(qp.nc() > 0, "the angle bound gives rows");
    // A small box, but the first machine's angle reaching past its bound (1 rad): the
    // slack enters, and blocking steps remove rows again.
    let mut half = cap::region_half_widths(&d.design) * 0.2;
    half[0] = 1.3;
    let cert = certify(qp, &half);
    let removals = cert
        .pieces_kept
        .iter()
        .map(|p| p.removals)
        .max()
        .unwrap_or(0);
    println!("most removals in one piece: {removals}");
    assert!(removals > 0, "no piece exercises a removal");
    check_pieces(qp, &half, &cert, 0xA5CE_0002);
}

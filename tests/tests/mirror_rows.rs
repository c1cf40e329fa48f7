//! The mirrored row pairs of the condensed QP (`condense::find_pairs`, `qp::Mirror`): which
//! rows the generator pairs, where it puts them, and that the emitted controllers'
//! declaration is true of their emitted rows bit for bit (the Gram scan forms the last P
//! rows' values from their partners on the strength of it).

// Test helpers outside #[test] functions may panic on broken fixtures.
#![allow(clippy::expect_used, clippy::panic)]

mod common_design;

use common_design::{design_of, shipped_design, with_controller};
use generated::{controller_f32 as c32, controller_f64 as c64};
use generator::condense::CondensedQp;
use generator::design::Design;
use generator::qp::Mirror;

/// g_b = −g_a + κ e_j for every declared pair (a = NC − 2P + k, b = NC − P + k), entry by
/// entry in the rows' own type: the value, not only to rounding.
fn assert_mirrored<
    T: Copy + PartialEq + core::fmt::Debug + core::ops::Neg<Output = T> + core::ops::Add<Output = T>,
>(
    g: &[[T; c64::NZ]; c64::NC],
    pairs: usize,
    var: usize,
    coef: T,
) {
    let first = c64::NC - 2 * pairs;
    for k in 0..pairs {
        let (a, b) = (&g[first + k], &g[first + pairs + k]);
        for c in 0..c64::NZ {
            if c == var {
                assert_eq!(a[c] + b[c], coef, "pair {k}, shared column {c}");
            } else {
                assert_eq!(b[c], -a[c], "pair {k}, column {c}");
            }
        }
    }
}

#[test]
fn the_emitted_declaration_is_true_of_the_emitted_rows() {
    // The shipped design: the 80 rows are the angle bound's 40 pairs on the one slack.
    assert_eq!(c64::MIRROR_PAIRS, 40);
    assert_eq!(c64::MIRROR_VAR, c64::NZ - 1);
    assert_eq!(c64::MIRROR_COEF, -2.0);
    assert_eq!((c32::MIRROR_PAIRS, c32::MIRROR_VAR), (40, c32::NZ - 1));
    assert_eq!(c32::MIRROR_COEF, -2.0);
    assert_mirrored(
        &c64::CONSTRAINT_MATRIX,
        c64::MIRROR_PAIRS,
        c64::MIRROR_VAR,
        c64::MIRROR_COEF,
    );
    assert_mirrored(
        &c32::CONSTRAINT_MATRIX,
        c32::MIRROR_PAIRS,
        c32::MIRROR_VAR,
        c32::MIRROR_COEF,
    );
    // The controllers hand the declaration to the solver.
    let (m64, m32) = (c64::DATA.qp.mirror, c32::DATA.qp.mirror);
    assert_eq!((m64.pairs, m64.var, m64.coef), (40, 40, -2.0));
    assert_eq!((m32.pairs, m32.var, m32.coef), (40, 40, -2.0));
}

/// The family name of row i.
fn family_of(d: &Design, i: usize) -> &str {
    let o = &d.qp.row_origin[i];
    d.problem.families[o.family].name.as_str()
}

#[test]
fn the_shipped_pairs_are_the_two_sides_of_one_angle_bound() {
    let d = shipped_design();
    let qp: &CondensedQp = &d.qp;
    let p = qp.mirror.pairs;
    assert_eq!(p, 40);
    assert_eq!(qp.mirror.var, qp.nz - 1);
    assert_eq!(qp.mirror.coef, -2.0);
    let first = qp.nc() - 2 * p;
    assert_eq!(first, 0);
    for k in 0..p {
        let (a, b) = (&qp.row_origin[first + k], &qp.row_origin[first + p + k]);
        assert!(family_of(d, first + k).starts_with("angle"));
        // (36) is written per machine i as rows 2i (θᵢ − s ≤ δ) and 2i + 1 (−θᵢ − s ≤ δ).
        assert_eq!((a.family, a.stage), (b.family, b.stage), "pair {k}");
        assert_eq!((a.row % 2, b.row), (0, a.row + 1), "pair {k}");
        assert_eq!(qp.w0[first + k], qp.w0[first + p + k]);
    }
    // The first rows keep the families' order (stage by stage, machine by machine).
    for k in 1..p {
        let (prev, next) = (&qp.row_origin[k - 1], &qp.row_origin[k]);
        assert!((prev.stage, prev.row) < (next.stage, next.row), "row {k}");
    }
}

#[test]
fn rows_without_a_shared_slack_are_not_paired_and_keep_their_order() {
    // The current polygon (10) is hard (no slack): its opposite facets, if they are exact
    // negations, share no variable and are no pair; the DC balance (9) rows are
    // equalities. With the angle bound off nothing is paired and the rows stay in the
    // families' order, equalities first.
    let d = design_of(&with_controller(|c| {
        c["constraints"]["angle_max_rad"] = serde_json::Value::Null;
        c["constraints"]["current_polygon_facets"] = 8.into();
        c["constraints"]["dc_power_balance"] = true.into();
    }));
    let qp = &d.qp;
    assert_eq!(qp.mirror, Mirror::NONE);
    assert!(qp.n_eq > 0 && qp.nc() > qp.n_eq);
    let key = |i: usize| {
        let o = &qp.row_origin[i];
        (i >= qp.n_eq, o.family, o.stage, o.row)
    };
    for i in 1..qp.nc() {
        assert!(key(i - 1) < key(i), "row {i} out of order");
    }
}

#[test]
fn pairs_follow_the_unpaired_rows_and_the_equalities() {
    // Every family at once: equalities (9), then the hard polygon (10) and the soft
    // voltage polygon (11) (own slack, no mirrored pairs), then the angle bound's pairs.
    let d = design_of(&with_controller(|c| {
        c["constraints"]["current_polygon_facets"] = 8.into();
        c["constraints"]["voltage_polygon_facets"] = 8.into();
        c["constraints"]["dc_power_balance"] = true.into();
        c["solver"]["region_samples"] = 40.into();
        c["solver"]["region_speed_rad_s"] = 3.0.into();
    }));
    let qp = &d.qp;
    let p = qp.mirror.pairs;
    let nc = qp.nc();
    let angle_rows = (0..nc)
        .filter(|&i| family_of(&d, i).starts_with("angle"))
        .count();
    assert_eq!(2 * p, angle_rows);
    for i in 0..nc {
        let is_angle = family_of(&d, i).starts_with("angle");
        assert_eq!(is_angle, i >= nc - 2 * p, "row {i} ({})", family_of(&d, i));
    }
    for i in 0..qp.n_eq {
        assert!(
            family_of(&d, i).starts_with("DC"),
            "row {i}: {}",
            family_of(&d, i)
        );
    }
    // The declaration holds on the condensed G (f64) as emitted.
    let (first, j) = (nc - 2 * p, qp.mirror.var);
    for k in 0..p {
        for c in 0..qp.nz {
            let (a, b) = (qp.g[(first + k, c)], qp.g[(first + p + k, c)]);
            if c == j {
                assert_eq!(a + b, qp.mirror.coef);
            } else {
                assert_eq!(b, -a);
            }
        }
    }
}

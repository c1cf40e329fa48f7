//! The exact-penalty property of the soft angle constraint (Kerrigan & Maciejowski): where
//! the hard problem is feasible, the soft problem has zero slack and the same inputs;
//! where it is infeasible, the soft problem is still solved, with a positive slack; and
//! the chosen ρ exceeds the hard problem's largest multiplier sum.

#![cfg(test)]

mod common_design;

use clarabel::solver::SolverStatus;
use common_design::{Rng, daqp, inf_norm, shipped_design, solve_condensed};
use generator::condense::{self, CondensedQp};
use generator::dense_qp;
use generator::design::Design;
use generator::mpc::{FamilyKind, MpcProblem};
use generator::reference::{ReferenceSettings, solve_reference};
use nalgebra::DVector;

/// Interior-point tolerance. The hard problem (angle rows hard) often ends in
/// `InsufficientProgress` at 1e-12, so, like the penalty stage, 1e-10 is used.
const TOL: f64 = 1e-10;

fn angle_family(p: &MpcProblem) -> usize {
    p.families
        .iter()
        .position(|f| f.name.starts_with("angle"))
        .expect("the shipped grid has the angle family")
}

/// The problem with the angle family made hard, exactly as the penalty stage does.
fn hard_problem(d: &Design) -> MpcProblem {
    let mut hard = d.problem.clone();
    let fi = angle_family(&hard);
    hard.families[fi].kind = FamilyKind::Hard;
    hard
}

fn solve_raw(qp: &CondensedQp, p: &DVector<f64>) -> dense_qp::DenseSolution {
    dense_qp::solve(
        &qp.h,
        &qp.linear_term(p),
        &qp.g,
        &qp.rhs(p),
        qp.n_eq,
        &qp.z_lower,
        &qp.z_upper,
        TOL,
    )
    .expect("QP set up")
}

#[test]
fn soft_equals_hard_where_hard_is_feasible() {
    let d = shipped_design();
    let soft = &d.qp;
    assert_eq!(soft.n_slack, 1);
    let hard_pr = hard_problem(d);
    assert_eq!(hard_pr.n_slack(), 0);
    let hard = condense::condense(&hard_pr).expect("hard problem condenses");
    let nuz = soft.horizon * soft.nu;
    let delta = d
        .grid
        .controller
        .constraints
        .angle_max_rad
        .expect("angle bound");
    let rho = match d.problem.families[angle_family(&d.problem)].kind {
        FamilyKind::Soft { penalty_linear, .. } => penalty_linear,
        _ => panic!("the angle family is soft"),
    };
    let mut rng = Rng(0xE7AC);
    let (mut feasible, mut angle_active, mut infeasible, mut undecided) = (0, 0, 0, 0);
    let (mut worst_slack, mut worst_u, mut worst_sum, mut worst_ipm): (f64, f64, f64, f64) =
        (0.0, 0.0, 0.0, 0.0);
    for k in 0..300 {
        // Half from the design's sampled region (angles ±δ, speeds ±1 rad/s), half near
        // the angle bound: one machine at 0.9 … 1.0 δ_max moving outward at up to 1 rad/s, where the hard
        // problem is often feasible only with the bound active.
        let mut x0 = rng.state(soft.nx, delta, 1.0);
        if k % 2 == 1 {
            let ng = soft.nx / 2;
            let i = k / 2 % ng;
            let sign = if rng.sym() < 0.0 { -1.0 } else { 1.0 };
            x0[i] = sign * delta * rng.range(0.9, 1.0);
            x0[ng + i] = sign * rng.range(0.0, 1.0);
        }
        // Feasibility verdict from clarabel; the solutions themselves from the exact
        // active-set solver, since interior-point inputs are only accurate to ~1e-5 where
        // a constraint is weakly active (see mpc_vs_reference.rs).
        let h = solve_raw(&hard, &x0);
        match h.status {
            SolverStatus::Solved => {}
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                infeasible += 1;
                assert!(
                    daqp::<40, 80>(&hard, &x0).is_none(),
                    "sample {k}: clarabel says infeasible, the active-set solver solved it"
                );
                continue;
            }
            // Near the feasibility boundary clarabel may stop without a verdict; such
            // states prove nothing either way and are counted.
            other => {
                println!("sample {k}: hard QP undecided ({other:?})");
                undecided += 1;
                continue;
            }
        }
        feasible += 1;
        let hz = daqp::<40, 80>(&hard, &x0).expect("active-set solver solves the feasible hard QP");
        let sz = daqp::<41, 80>(soft, &x0).expect("active-set solver solves the soft QP");
        let slack = sz[nuz];
        let du = inf_norm(&(sz.rows(0, nuz) - &hz));
        assert!(
            slack <= 1e-8,
            "sample {k}: slack {slack:e} where the hard problem is feasible"
        );
        assert!(du <= 1e-6, "sample {k}: soft and hard U differ by {du:e}");
        // The interior-point soft solution agrees too, to its accuracy.
        let s_ipm = solve_condensed(soft, &x0, TOL);
        assert!(
            s_ipm.z[nuz] <= 1e-8,
            "sample {k}: clarabel soft slack {:e}",
            s_ipm.z[nuz]
        );
        worst_ipm = worst_ipm.max(inf_norm(&(s_ipm.z.rows(0, nuz) - &hz)));
        worst_slack = worst_slack.max(slack);
        worst_u = worst_u.max(du);
        // The hard multipliers, from the independent sparse formulation.
        let r = match solve_reference(
            &hard_pr,
            &x0,
            &ReferenceSettings {
                tol: TOL,
                ..Default::default()
            },
        ) {
            Ok(r) => r,
            Err(e) => {
                println!("sample {k}: hard reference not solved ({e})");
                undecided += 1;
                continue;
            }
        };
        let sum = r.family_multiplier_sums[angle_family(&hard_pr)];
        worst_sum = worst_sum.max(sum);
        if sum > 1e-6 {
            angle_active += 1;
        }
        assert!(sum < rho, "sample {k}: multiplier sum {sum} ≥ ρ = {rho}");
    }
    println!(
        "feasible {feasible}, infeasible {infeasible}, undecided {undecided}, angle active {angle_active}; worst slack {worst_slack:e}, \
         worst ΔU {worst_u:e} (clarabel soft vs exact hard {worst_ipm:e}), largest Σλ {worst_sum} (ρ = {rho})"
    );
    assert!(feasible >= 150, "only {feasible} feasible samples");
    assert!(undecided <= 6, "{undecided} hard QPs undecided");
    assert!(
        angle_active >= 5,
        "only {angle_active} samples have the angle bound active"
    );
}

#[test]
fn soft_problem_uses_its_slack_where_hard_is_infeasible() {
    let d = shipped_design();
    let hard = condense::condense(&hard_problem(d)).expect("hard problem condenses");
    let soft = &d.qp;
    let delta = d
        .grid
        .controller
        .constraints
        .angle_max_rad
        .expect("angle bound");
    let nuz = soft.horizon * soft.nu;
    // θ_1 at 1.5 δ_max, moving outward at 1.5 rad/s: one sample (20 ms) cannot bring it
    // back within δ_max, so the stage-1 angle row cannot hold.
    let mut x0 = DVector::zeros(soft.nx);
    x0[0] = 1.5 * delta;
    x0[soft.nx / 2] = 1.5;
    let h = solve_raw(&hard, &x0);
    assert!(
        matches!(
            h.status,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
        ),
        "hard QP status {:?}",
        h.status
    );
    let s = solve_condensed(soft, &x0, TOL);
    let slack = s.z[nuz];
    // The slack must at least cover the stage-1 violation under the largest possible
    // correction: the smallest θ̃_1,1 reachable inside the input box, computed here.
    let (a, b, pr) = (&d.discrete.a, &d.discrete.b, &d.problem);
    let mut theta1_min = (a * &x0)[0];
    for k in 0..soft.nu {
        theta1_min += (b[(0, k)] * pr.u_lower[k]).min(b[(0, k)] * pr.u_upper[k]);
    }
    let lower = theta1_min - delta;
    assert!(lower > 0.4, "the state is not infeasible enough: {lower}");
    assert!(
        slack >= lower - 1e-9,
        "slack {slack} below the stage-1 violation {lower}"
    );
    let r = solve_reference(
        &d.problem,
        &x0,
        &ReferenceSettings {
            tol: TOL,
            ..Default::default()
        },
    )
    .expect("soft reference solves");
    assert!(
        (r.slacks[0] - slack).abs() <= 1e-6,
        "reference slack {} vs {slack}",
        r.slacks[0]
    );
    println!("infeasible-hard state: soft slack {slack}");
}

#[test]
fn chosen_rho_exceeds_largest_multiplier_sum() {
    let d = shipped_design();
    assert_eq!(d.penalties.len(), 1);
    let pc = &d.penalties[0];
    assert!(pc.family.starts_with("angle"));
    assert!(!pc.user_given);
    assert!(
        pc.max_multiplier_sum > 0.0,
        "no multiplier seen: the family was never active"
    );
    assert!(
        pc.rho > pc.max_multiplier_sum,
        "ρ = {} ≤ Σλ = {}",
        pc.rho,
        pc.max_multiplier_sum
    );
    assert!(pc.feasible_samples > pc.samples / 2);
    let fam = &d.problem.families[angle_family(&d.problem)];
    match fam.kind {
        FamilyKind::Soft {
            penalty_linear,
            penalty_quadratic,
        } => {
            assert_eq!(penalty_linear, pc.rho);
            assert!(penalty_quadratic > 0.0);
            // In the QP: f₀ carries ρ on the slack, H carries 2γ.
            let col = d.qp.horizon * d.qp.nu;
            assert_eq!(d.qp.f0[col], pc.rho);
            assert_eq!(d.qp.h[(col, col)], 2.0 * penalty_quadratic);
        }
        _ => panic!("angle family is not soft"),
    }
}

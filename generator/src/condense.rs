//! Stage 7: the condensed QP and everything the online solver needs, precomputed.
//!
//! In: [`MpcProblem`]. Out: [`CondensedQp`], plain data that the emitter only formats:
//!
//! ```text
//! minimise    ½ zᵀ H z + (F p + f₀)ᵀ z  (+ pᵀ Y p, constant)
//! subject to  z_lo ≤ z ≤ z_hi                         (simple bounds)
//!             G_eq z = w₀,eq + S_eq p                 (first `n_eq` rows)
//!             G z ≤ w₀ + S p                          (the other rows)
//! ```
//!
//! with `z = (ũ_0 … ũ_{N−1}, s_0 … s_{ns−1})` and `p = x̃_0`. With the stacked predictions
//! `X = (x̃_1 … x̃_N) = Φ p + Γ U` and `Q̄ = blkdiag(Q, …, Q, P̄)`:
//! `H = blkdiag(2(ΓᵀQ̄Γ + R̄), 2γ)`, `F = (2ΓᵀQ̄Φ; 0)`, `f₀ = (0; ρ)`, `Y = Q + ΦᵀQ̄Φ`.
//! Offline: the Cholesky factor `H = RᵀR`, `R⁻¹`, `M = G R⁻¹`, the unconstrained gain.

use std::ops::AddAssign;

use nalgebra::{DMatrix, DVector};

use crate::error::GenError;
use crate::linalg;
use crate::mpc::{FamilyKind, MpcProblem};
use crate::qp::Mirror;

/// Where a row of G came from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RowOrigin {
    /// Family index in `MpcProblem::families`.
    pub family: usize,
    /// Stage l.
    pub stage: usize,
    /// Row within the family.
    pub row: usize,
}

/// The condensed, parametric QP and its offline factorisation.
#[derive(Clone, Debug, PartialEq)]
pub struct CondensedQp {
    /// NX, the parameter (state) dimension.
    pub nx: usize,
    /// NU, inputs per stage.
    pub nu: usize,
    /// N, the horizon.
    pub horizon: usize,
    /// Number of slack variables.
    pub n_slack: usize,
    /// NZ = N·NU + n_slack.
    pub nz: usize,
    /// H, NZ × NZ, symmetric positive definite.
    pub h: DMatrix<f64>,
    /// F, NZ × NX: linear term per unit state.
    pub f: DMatrix<f64>,
    /// f₀, NZ: constant linear term (the slack penalties ρ).
    pub f0: DVector<f64>,
    /// Y, NX × NX: constant cost pᵀYp, so that the full cost J = ½zᵀHz + (Fp+f₀)ᵀz + pᵀYp.
    pub y: DMatrix<f64>,
    /// G, NC × NZ: constraint rows, equalities first.
    pub g: DMatrix<f64>,
    /// w₀, NC.
    pub w0: DVector<f64>,
    /// S, NC × NX.
    pub s: DMatrix<f64>,
    /// Number of leading equality rows of G.
    pub n_eq: usize,
    /// Origin of each row of G.
    pub row_origin: Vec<RowOrigin>,
    /// The mirrored pairs among the last rows of G, as the embedded solver takes them
    /// (`qp::Mirror`: with P pairs and NC rows, row NC − P + k is −g_{NC−2P+k} + κ e_j,
    /// exactly, in f64 and so in any rounding of G; [`find_pairs`]).
    pub mirror: Mirror<f64>,
    /// z_lo, NZ (±NO_BOUND where unbounded).
    pub z_lower: DVector<f64>,
    /// z_hi, NZ.
    pub z_upper: DVector<f64>,
    /// R, NZ × NZ upper triangular: H = RᵀR.
    pub r_chol: DMatrix<f64>,
    /// R⁻¹, NZ × NZ upper triangular.
    pub r_inv: DMatrix<f64>,
    /// M = G R⁻¹, NC × NZ.
    pub m: DMatrix<f64>,
    /// K_unc, N·NU × NX: the unconstrained minimiser of the input part, U = K_unc p.
    pub gain_unconstrained: DMatrix<f64>,
    /// cond(H), ratio of its extreme eigenvalues.
    pub condition_number: f64,
}

impl CondensedQp {
    /// NC, the number of general rows.
    pub fn nc(&self) -> usize {
        self.g.nrows()
    }
    /// Linear term f = F p + f₀.
    pub fn linear_term(&self, p: &DVector<f64>) -> DVector<f64> {
        &self.f * p + &self.f0
    }
    /// Right-hand side w = w₀ + S p.
    pub fn rhs(&self, p: &DVector<f64>) -> DVector<f64> {
        &self.w0 + &self.s * p
    }
    /// Full MPC cost J(z; p) including the constant term.
    pub fn cost(&self, z: &DVector<f64>, p: &DVector<f64>) -> f64 {
        0.5 * z.dot(&(&self.h * z)) + self.linear_term(p).dot(z) + p.dot(&(&self.y * p))
    }
}

/// A row before sorting: (is equality, G row, w₀, S row, origin).
type PendingRow = (bool, DVector<f64>, f64, DVector<f64>, RowOrigin);

/// Where a row goes in G: equalities, unpaired inequalities, first rows of the pairs,
/// their partners (in this order; each class keeps the families' order).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum RowClass {
    Equality,
    Single,
    PairFirst,
    PairSecond,
}

/// The mirrored pairs among the inequality rows (`qp::Mirror`): the soft pairs of a
/// family with a shared slack s (rows e z − s ≤ δ and −e z − s ≤ δ, such as the angle
/// bound (36)), with κ = −2 and j the slack's column. Each row is paired
/// with the first earlier unpaired inequality whose negation it equals outside the slack
/// columns `nuz..` and with which its slack entries sum to κ e_j for one column j; the
/// (j, κ) of the most pairs is kept (ties: the first found). Returns the class of every
/// row, the partner (later row) of each first row, and the mirror with P pairs.
fn find_pairs(rows: &[PendingRow], nuz: usize) -> (Vec<RowClass>, Vec<Option<usize>>, Mirror<f64>) {
    use std::collections::BTreeMap;
    let n = rows.len();
    let key = |g: &DVector<f64>, negate: bool| -> Vec<u64> {
        g.iter()
            .take(nuz)
            .map(|v| {
                let x = if negate { -*v } else { *v };
                // +0 and −0 are the same entry.
                if x == 0.0 { 0 } else { x.to_bits() }
            })
            .collect()
    };
    // Unpaired earlier inequality rows by their (non-slack) entries.
    let mut open: BTreeMap<Vec<u64>, Vec<usize>> = BTreeMap::new();
    let mut found: Vec<(usize, usize, usize, u64)> = Vec::new(); // (a, b, j, κ bits)
    for (b, (is_eq, g, ..)) in rows.iter().enumerate() {
        if *is_eq {
            continue;
        }
        let own = key(g, false);
        // A row whose input part is zero equals its own negation: never paired.
        if own.iter().all(|v| *v == 0) {
            continue;
        }
        let neg = key(g, true);
        let mut paired = false;
        if let Some(list) = open.get_mut(&neg) {
            for pos in 0..list.len() {
                let a = list[pos];
                let Some((_, ga, ..)) = rows.get(a) else {
                    continue;
                };
                // The slack part: g_a + g_b nonzero in exactly one column j.
                let mut shared = None;
                let mut ok = true;
                for col in nuz..g.len() {
                    let sum = ga[col] + g[col];
                    if sum != 0.0 {
                        ok &= shared.is_none();
                        shared = Some((col, sum));
                    }
                }
                if let (true, Some((j, coef))) = (ok, shared) {
                    found.push((a, b, j, coef.to_bits()));
                    list.remove(pos);
                    paired = true;
                    break;
                }
            }
        }
        if !paired {
            open.entry(own).or_default().push(b);
        }
    }
    // The (j, κ) shared by the most pairs.
    let mut counts: Vec<((usize, u64), usize)> = Vec::new();
    for &(_, _, j, c) in &found {
        match counts.iter_mut().find(|(k, _)| *k == (j, c)) {
            Some((_, n)) => *n += 1,
            None => counts.push(((j, c), 1)),
        }
    }
    let mut best: Option<((usize, u64), usize)> = None;
    for &(k, c) in &counts {
        if best.is_none_or(|(_, b)| c > b) {
            best = Some((k, c));
        }
    }
    let mut class: Vec<RowClass> = rows
        .iter()
        .map(|r| {
            if r.0 {
                RowClass::Equality
            } else {
                RowClass::Single
            }
        })
        .collect();
    let mut partner = vec![None; n];
    let Some(((var, coef_bits), pairs)) = best else {
        return (class, partner, Mirror::NONE);
    };
    for &(a, b, j, c) in &found {
        if (j, c) == (var, coef_bits) {
            class[a] = RowClass::PairFirst;
            class[b] = RowClass::PairSecond;
            partner[a] = Some(b);
        }
    }
    let mirror = Mirror {
        pairs,
        var,
        coef: f64::from_bits(coef_bits),
    };
    (class, partner, mirror)
}

/// Condense an MPC problem.
pub fn condense(problem: &MpcProblem) -> Result<CondensedQp, GenError> {
    let (nx, nu, n) = (problem.nx(), problem.nu(), problem.horizon);
    let ns = problem.n_slack();
    let nuz = n * nu;
    let nz = nuz + ns;
    let (a, b) = (&problem.a, &problem.b);
    // Φ_l = A^l (l = 0…N), Γ_l (NX × N·NU): x̃_l = Φ_l p + Γ_l U.
    let mut phi = vec![DMatrix::<f64>::identity(nx, nx)];
    let mut gam = vec![DMatrix::<f64>::zeros(nx, nuz)];
    for l in 0..n {
        let (Some(phi_l), Some(gam_l)) = (phi.get(l), gam.get(l)) else {
            break;
        };
        let next_phi = a * phi_l;
        let mut next_gam = a * gam_l;
        next_gam.view_mut((0, l * nu), (nx, nu)).add_assign(b);
        phi.push(next_phi);
        gam.push(next_gam);
    }
    let mut h = DMatrix::<f64>::zeros(nz, nz);
    let mut f = DMatrix::<f64>::zeros(nz, nx);
    let mut y = problem.q.clone();
    for l in 1..=n {
        let w = if l == n { &problem.p } else { &problem.q };
        let (phi_l, gam_l) = (&phi[l], &gam[l]);
        let wg = w * gam_l;
        h.view_mut((0, 0), (nuz, nuz))
            .add_assign(&(gam_l.transpose() * &wg * 2.0));
        f.view_mut((0, 0), (nuz, nx))
            .add_assign(&(wg.transpose() * phi_l * 2.0));
        y += phi_l.transpose() * w * phi_l;
    }
    for l in 0..n {
        h.view_mut((l * nu, l * nu), (nu, nu))
            .add_assign(&(&problem.r * 2.0));
    }
    let mut f0 = DVector::<f64>::zeros(nz);
    let mut z_lower = DVector::from_element(nz, -crate::mpc::NO_BOUND);
    let mut z_upper = DVector::from_element(nz, crate::mpc::NO_BOUND);
    for l in 0..n {
        for k in 0..nu {
            z_lower[l * nu + k] = problem.u_lower[k];
            z_upper[l * nu + k] = problem.u_upper[k];
        }
    }
    // Rows: equalities first, then inequalities; slacks in order of the soft families.
    let mut rows_g: Vec<PendingRow> = Vec::new();
    let mut slack = 0usize;
    for (fi, fam) in problem.families.iter().enumerate() {
        let slack_col = match fam.kind {
            FamilyKind::Soft {
                penalty_linear,
                penalty_quadratic,
            } => {
                let col = nuz + slack;
                f0[col] = penalty_linear;
                h[(col, col)] = 2.0 * penalty_quadratic;
                z_lower[col] = 0.0;
                slack += 1;
                Some(col)
            }
            _ => None,
        };
        let is_eq = matches!(fam.kind, FamilyKind::Equality);
        for l in fam.first_stage..=fam.last_stage.min(n) {
            let (phi_l, gam_l) = (&phi[l], &gam[l]);
            for r in 0..fam.rows() {
                let ex = fam.ex.row(r);
                let g_pred = (ex * gam_l).transpose();
                let mut g_full = DVector::<f64>::zeros(nz);
                g_full.rows_mut(0, nuz).copy_from(&g_pred.column(0));
                if l < n {
                    for k in 0..nu {
                        g_full[l * nu + k] += fam.eu[(r, k)];
                    }
                } else if fam.eu.row(r).iter().any(|v| *v != 0.0) {
                    return Err(GenError::Numerical {
                        stage: "condense",
                        message: format!(
                            "family {} has input terms at stage N = {n}, where there is no input",
                            fam.name
                        ),
                    });
                }
                if let Some(col) = slack_col {
                    g_full[col] = -1.0;
                }
                let s_row = -(ex * phi_l).transpose();
                rows_g.push((
                    is_eq,
                    g_full,
                    fam.e[r],
                    s_row.column(0).into_owned(),
                    RowOrigin {
                        family: fi,
                        stage: l,
                        row: r,
                    },
                ));
            }
        }
    }
    // Equalities first, then the unpaired inequalities, then the mirrored pairs (first
    // rows, then their partners in the same order): see [`find_pairs`].
    let (class, partner, mirror) = find_pairs(&rows_g, nuz);
    let mut order: Vec<usize> = (0..rows_g.len())
        .filter(|&i| class.get(i) != Some(&RowClass::PairSecond))
        .collect();
    order.sort_by_key(|&i| class.get(i).copied());
    let firsts: Vec<usize> = order
        .iter()
        .copied()
        .filter(|&i| class.get(i) == Some(&RowClass::PairFirst))
        .collect();
    for a in firsts {
        if let Some(&Some(b)) = partner.get(a) {
            order.push(b);
        }
    }
    let mut slots: Vec<Option<PendingRow>> = rows_g.into_iter().map(Some).collect();
    let rows_g: Vec<PendingRow> = order
        .iter()
        .filter_map(|&i| slots.get_mut(i).and_then(Option::take))
        .collect();
    let nc = rows_g.len();
    let n_eq = rows_g.iter().filter(|r| r.0).count();
    let mut g = DMatrix::zeros(nc, nz);
    let mut w0 = DVector::zeros(nc);
    let mut s = DMatrix::zeros(nc, nx);
    let mut row_origin = Vec::with_capacity(nc);
    for (i, (_, gr, e, sr, origin)) in rows_g.into_iter().enumerate() {
        g.row_mut(i).copy_from(&gr.transpose());
        w0[i] = e;
        s.row_mut(i).copy_from(&sr.transpose());
        row_origin.push(origin);
    }
    // Symmetrise against rounding.
    let h = (&h + h.transpose()) * 0.5;
    let num = |e: linalg::LinalgError| GenError::Numerical {
        stage: "condense (Hessian factorisation)",
        message: e.to_string(),
    };
    let r_chol = linalg::cholesky_upper(&h).map_err(num)?;
    let r_inv = linalg::upper_triangular_inverse(&r_chol).map_err(num)?;
    let m = &g * &r_inv;
    let condition_number = linalg::condition_number_spd(&h);
    // U_unc = −H_UU⁻¹ F_U p (H is block diagonal between inputs and slacks).
    let h_uu = h.view((0, 0), (nuz, nuz)).into_owned();
    let f_u = f.view((0, 0), (nuz, nx)).into_owned();
    let gain_unconstrained = match h_uu.cholesky() {
        Some(ch) => -ch.solve(&f_u),
        None => {
            return Err(GenError::Numerical {
                stage: "condense",
                message: "input block of H is not positive definite".into(),
            });
        }
    };
    Ok(CondensedQp {
        nx,
        nu,
        horizon: n,
        n_slack: ns,
        nz,
        h,
        f,
        f0,
        y,
        g,
        w0,
        s,
        n_eq,
        row_origin,
        mirror,
        z_lower,
        z_upper,
        r_chol,
        r_inv,
        m,
        gain_unconstrained,
        condition_number,
    })
}

// Copied from mpc-core/src/explicit.rs by the generator; do not edit (edit that file and regenerate).
//! The explicit control law: a lookup of ũ₀ in the multi-parametric solution of the
//! condensed QP, emitted by the generator (`generator/src/explicit.rs`) when
//! `controller.law = "explicit"`.
//!
//! The tables are a binary search tree on hyperplanes over the design box
//! (|θ̃_i| ≤ δ_max, |θ̇_i| ≤ `region_speed_rad_s`): node k sends p to `children[k][0]`
//! when `normals[k] · p ≤ offsets[k]`, otherwise to `children[k][1]`; a child below NN
//! is a node, NN + l is law l, `ũ₀ = gains[l] p + law_offsets[l]`, and NN + NL + k is list
//! k: regions the tree did not separate, whose rows are tested in turn (the first region
//! containing p, else the one it violates least, gives the law). A lookup costs the box
//! test (2·NX comparisons), at most `EXPLICIT_WORST_TESTS` hyperplane tests (NX
//! multiply-adds each) and one NU × NX affine law: no iterations. A parameter outside the box (or a malformed
//! table) finds no law, and [`step`] falls back to the online solver, saying so in
//! [`crate::mpc::Output::law`] ([`crate::mpc::LawUsed::OutsideRegion`]).

use crate::mpc::{self, Controller, ControllerData, Output};
use crate::qp::Real;

/// The explicit tables of one controller: NN tree nodes, NL distinct laws, NLS − 1 list
/// leaves with NLE entries, NSR stored regions (NSR1 = NSR + 1) with NR rows.
#[derive(Clone, Copy, Debug)]
pub struct ExplicitData<
    'a,
    T,
    const NX: usize,
    const NU: usize,
    const NN: usize,
    const NL: usize,
    const NLS: usize,
    const NLE: usize,
    const NSR1: usize,
    const NSR: usize,
    const NR: usize,
> {
    /// Half-widths of the design box, NX: rad (angles), rad/s (speeds).
    pub half_width: &'a [T; NX],
    /// Node hyperplane normals, NN × NX (1/rad, s/rad; unit norm).
    pub normals: &'a [[T; NX]; NN],
    /// Node hyperplane offsets, NN.
    pub offsets: &'a [T; NN],
    /// Node children, NN × 2: below NN a node, NN + l the law l.
    pub children: &'a [[u32; 2]; NN],
    /// The root, encoded as a child.
    pub root: u32,
    /// Law gains, NL × NU × NX: pu per rad (angle columns), pu per rad/s (speed columns).
    pub gains: &'a [[[T; NX]; NU]; NL],
    /// Law offsets, NL × NU, pu.
    pub law_offsets: &'a [[T; NU]; NL],
    /// Start of each list in `list_regions`, NLS.
    pub list_start: &'a [u32; NLS],
    /// The lists' entries: stored-region indices, NLE.
    pub list_regions: &'a [u32; NLE],
    /// Start of each stored region's rows, NSR + 1.
    pub row_start: &'a [u32; NSR1],
    /// Law of each stored region, NSR.
    pub region_law: &'a [u32; NSR],
    /// Stored region rows, NR × NX (unit norm): normal · p ≤ offset inside.
    pub row_normals: &'a [[T; NX]; NR],
    /// Stored region row offsets, NR.
    pub row_offsets: &'a [T; NR],
}

fn dot<T: Real, const NX: usize>(a: &[T; NX], b: &[T; NX]) -> T {
    let mut s = T::ZERO;
    for (x, y) in a.iter().zip(b.iter()) {
        s += *x * *y;
    }
    s
}

/// The law of list `k` at p: the first listed region containing p, else the least violated.
#[allow(clippy::type_complexity)]
fn list_law<
    T: Real,
    const NX: usize,
    const NU: usize,
    const NN: usize,
    const NL: usize,
    const NLS: usize,
    const NLE: usize,
    const NSR1: usize,
    const NSR: usize,
    const NR: usize,
>(
    data: &ExplicitData<'_, T, NX, NU, NN, NL, NLS, NLE, NSR1, NSR, NR>,
    k: usize,
    p: &[T; NX],
) -> Option<usize> {
    let (start, end) = (
        *data.list_start.get(k)? as usize,
        *data.list_start.get(k + 1)? as usize,
    );
    let mut best: Option<(usize, T)> = None;
    for entry in data.list_regions.get(start..end)? {
        let r = *entry as usize;
        let (rs, re) = (
            *data.row_start.get(r)? as usize,
            *data.row_start.get(r + 1)? as usize,
        );
        let law = *data.region_law.get(r)? as usize;
        // The largest row violation (a region without rows contains every p).
        let mut worst = T::ZERO - T::ONE;
        for (n, o) in data
            .row_normals
            .get(rs..re)?
            .iter()
            .zip(data.row_offsets.get(rs..re)?)
        {
            let v = dot(n, p) - *o;
            if v > worst {
                worst = v;
            }
        }
        if worst <= T::ZERO {
            return Some(law);
        }
        if best.is_none_or(|(_, b)| worst < b) {
            best = Some((law, worst));
        }
    }
    best.map(|(l, _)| l)
}

/// ũ₀ of the explicit law at p (deviation from x_ss, rad and rad/s), or `None` outside the
/// design box. At most NN + 1 steps whatever the table holds.
#[allow(clippy::type_complexity)]
pub fn locate<
    T: Real,
    const NX: usize,
    const NU: usize,
    const NN: usize,
    const NL: usize,
    const NLS: usize,
    const NLE: usize,
    const NSR1: usize,
    const NSR: usize,
    const NR: usize,
>(
    data: &ExplicitData<'_, T, NX, NU, NN, NL, NLS, NLE, NSR1, NSR, NR>,
    p: &[T; NX],
) -> Option<[T; NU]> {
    for (v, h) in p.iter().zip(data.half_width.iter()) {
        // NaN fails the comparison: outside.
        if !matches!(
            v.abs().partial_cmp(h),
            Some(core::cmp::Ordering::Less | core::cmp::Ordering::Equal)
        ) {
            return None;
        }
    }
    let mut at = data.root as usize;
    for _ in 0..=NN {
        if at >= NN {
            let law = if at - NN < NL {
                at - NN
            } else {
                list_law(data, at - NN - NL, p)?
            };
            let (gain, offset) = (data.gains.get(law)?, data.law_offsets.get(law)?);
            let mut u = *offset;
            for (ui, row) in u.iter_mut().zip(gain.iter()) {
                for (g, x) in row.iter().zip(p.iter()) {
                    *ui += *g * *x;
                }
            }
            return Some(u);
        }
        let (normal, offset, children) = (
            data.normals.get(at)?,
            *data.offsets.get(at)?,
            data.children.get(at)?,
        );
        at = if dot(normal, p) <= offset {
            children[0]
        } else {
            children[1]
        } as usize;
    }
    None
}

/// One controller sample with the explicit law (same interface and statuses as
/// [`mpc::step`]); outside the design box the online solver computes the command.
#[allow(clippy::too_many_arguments)]
pub fn step<
    T: Real,
    const NX: usize,
    const NU: usize,
    const NZ: usize,
    const NC: usize,
    const NP: usize,
    const NS: usize,
    const NN: usize,
    const NL: usize,
    const NLS: usize,
    const NLE: usize,
    const NSR1: usize,
    const NSR: usize,
    const NR: usize,
>(
    data: &ControllerData<'_, T, NX, NU, NZ, NC, NP, NS>,
    explicit: &ExplicitData<'_, T, NX, NU, NN, NL, NLS, NLE, NSR1, NSR, NR>,
    ctrl: &mut Controller<T, NX, NU, NZ, NC, NP>,
    measurement: &[T; NX],
    age_s: T,
    arrived: bool,
) -> Output<T, NU> {
    let law = |p: &[T; NX]| locate(explicit, p);
    mpc::step_with_law(data, ctrl, measurement, age_s, arrived, Some(&law))
}

//! The grid sizes at which the runtime instantiates the generated MPC
//! (`generated::mpc::step`, whose dimensions are const generics) on a design's constants
//! built in-process ([`crate::data::build_sized`]), beyond the shipped grid's own sizes
//! (those are in [`crate::controllers::GeneratedMpc::from_design`]).
//!
//! One table, [`GRID_SIZES`], written once in the [`grid_sizes!`] invocation below: the
//! shipped grid's with the DC balance (9), and every design of `scenarios/ieee39_2links`,
//! `scenarios/ieee68_3links` and `scenarios/links_sweep` (IEEE 39 and IEEE 68 with 2–5
//! links, N = 10, d_max = 5, c = 0, 4 sub-steps, (9) on: NX = 2·NG, NU = 4·links,
//! NZ = N·NU + 1, NC = N·(2·NG + links)). Another grid's size is added by one line there;
//! a design of a size that is not there is a [`RuntimeError::Dimensions`] naming its size,
//! the table and this file.

use generated::controller_f64 as shipped;
use generator::pipeline::Designed;

use crate::RuntimeError;
use crate::controllers::{self, LoopController, SizedMpc};
use crate::data::build_sized;

/// Makes a fresh generated MPC (`true`: told every sample is fresh, no delay compensation).
pub type Factory = Box<dyn Fn(bool) -> Box<dyn LoopController> + Sync>;

/// A design's (NX, NU, NZ, NC, NP, NS): states, inputs, QP variables, QP rows, delay-table
/// entries, sub-sample steps.
pub type Size = (usize, usize, usize, usize, usize, usize);

/// The size of a design.
pub fn size_of(designed: &Designed) -> Size {
    let d = &designed.design;
    (
        d.qp.nx,
        d.qp.nu,
        d.qp.nz,
        d.qp.nc(),
        d.discrete.a_pow.len(),
        d.discrete.subsample_steps,
    )
}

fn sized_factory<
    const NX: usize,
    const NU: usize,
    const NZ: usize,
    const NC: usize,
    const NP: usize,
    const NS: usize,
>(
    designed: &Designed,
) -> Result<Factory, RuntimeError> {
    let data = build_sized::<f64, NX, NU, NZ, NC, NP, NS>(designed, generator::grid::Scalar::F64)
        .map_err(RuntimeError::Dimensions)?;
    Ok(Box::new(move |ignore_delay| {
        Box::new(SizedMpc::new(data, ignore_delay))
    }))
}

macro_rules! grid_sizes {
    ($( ($nx:expr, $nu:expr, $nz:expr, $nc:expr, $np:expr, $ns:expr) ),+ $(,)?) => {
        /// The sizes (NX, NU, NZ, NC, NP, NS) instantiated here.
        pub const GRID_SIZES: &[Size] = &[$(($nx, $nu, $nz, $nc, $np, $ns)),+];

        /// The generated MPC at the design's size, or `None` if that size is not in
        /// [`GRID_SIZES`].
        fn instantiate(designed: &Designed) -> Option<Result<Factory, RuntimeError>> {
            let s = size_of(designed);
            $(
                if s == ($nx, $nu, $nz, $nc, $np, $ns) {
                    return Some(sized_factory::<{ $nx }, { $nu }, { $nz }, { $nc }, { $np }, { $ns }>(designed));
                }
            )+
            None
        }
    };
}

grid_sizes![
    // The shipped grid (Kundur, one link) with (9).
    (
        shipped::NX,
        shipped::NU,
        shipped::NZ,
        controllers::NC_WITH_BALANCE,
        shipped::NP,
        shipped::NS
    ),
    // IEEE 39 (NG = 10) with 2, 3, 4, 5 links.
    (20, 8, 81, 220, 6, 4),
    (20, 12, 121, 230, 6, 4),
    (20, 16, 161, 240, 6, 4),
    (20, 20, 201, 250, 6, 4),
    // IEEE 68 (NG = 16) with 2, 3, 4, 5 links.
    (32, 8, 81, 340, 6, 4),
    (32, 12, 121, 350, 6, 4),
    (32, 16, 161, 360, 6, 4),
    (32, 20, 201, 370, 6, 4),
];

/// The generated MPC for a design whose size is in [`GRID_SIZES`] (or the shipped one's):
/// the same generated code on the design's constants, as the emitter prints them.
pub fn factory(designed: &Designed) -> Result<Factory, RuntimeError> {
    let s = size_of(designed);
    let shipped_size = (
        shipped::NX,
        shipped::NU,
        shipped::NZ,
        shipped::NC,
        shipped::NP,
        shipped::NS,
    );
    if s == shipped_size {
        return sized_factory::<
            { shipped::NX },
            { shipped::NU },
            { shipped::NZ },
            { shipped::NC },
            { shipped::NP },
            { shipped::NS },
        >(designed);
    }
    instantiate(designed).unwrap_or_else(|| {
        Err(RuntimeError::Dimensions(format!(
            "the runtime has no instance of the generated MPC for (NX, NU, NZ, NC, NP, NS) = {s:?} (it has the shipped {shipped_size:?} and {GRID_SIZES:?}); add this size to the grid_sizes! table in runtime/src/sizes.rs, or run \"clarabel\""
        )))
    })
}

/// Whether the runtime instantiates the generated MPC at `size`.
pub fn has_size(size: Size) -> bool {
    GRID_SIZES.contains(&size)
}

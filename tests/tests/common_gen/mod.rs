//! Shared helpers of the generator/controller e2e tests: the shipped grid, the pipeline run
//! once per test binary (`OnceLock`), grid variants, a deterministic random source, and
//! small vector helpers.
//!
//! The pipeline takes about a second, so each test binary designs the shipped grid at most
//! once and shares the result between its tests.

#![allow(dead_code)]

use std::sync::OnceLock;

use generator::grid::Scalar;
use generator::pipeline::{self, Designed, Generated, Options};
use nalgebra::{DMatrix, DVector};
use serde_json::Value;

/// The shipped `grid.json` text.
pub const SHIPPED: &str = include_str!("../../../grid.json");

/// The shipped grid designed once per test binary.
pub fn shipped_design() -> &'static Designed {
    static CELL: OnceLock<Designed> = OnceLock::new();
    CELL.get_or_init(|| pipeline::design(SHIPPED).expect("the shipped grid designs"))
}

/// The options the CLI uses for `scalar`.
pub fn options(scalar: Scalar) -> Options {
    Options {
        scalar,
        ..Default::default()
    }
}

/// The shipped controller module for `scalar`, emitted from [`shipped_design`].
pub fn shipped_generated(scalar: Scalar) -> &'static Generated {
    static F64: OnceLock<Generated> = OnceLock::new();
    static F32: OnceLock<Generated> = OnceLock::new();
    let cell = match scalar {
        Scalar::F64 => &F64,
        Scalar::F32 => &F32,
    };
    cell.get_or_init(|| {
        pipeline::emit(shipped_design(), SHIPPED, &options(scalar)).expect("the shipped grid emits")
    })
}

/// The shipped grid with another horizon and maximum measurement delay, designed.
pub fn design_variant(horizon: usize, max_delay_samples: usize) -> Designed {
    let mut v: Value = serde_json::from_str(SHIPPED).expect("grid.json is JSON");
    v["controller"]["horizon"] = Value::from(horizon);
    v["controller"]["delay"]["max_measurement_delay_samples"] = Value::from(max_delay_samples);
    // The variants are for comparing solutions (the design's cap is only reported); the
    // 100,000-sample certificate is tested on the shipped grid (`certificate.rs`), so the
    // variants certify on 2,000 samples to keep the suite fast.
    v["controller"]["solver"]["certificate_samples"] = Value::from(2000);
    pipeline::design(&v.to_string()).expect("the variant designs")
}

/// Deterministic SplitMix64 (independent of the generator's sampler).
#[derive(Clone, Debug)]
pub struct Rng(pub u64);

impl Rng {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [−1, 1).
    pub fn sym(&mut self) -> f64 {
        2.0 * self.unit() - 1.0
    }
    /// Uniform integer in 0..n.
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
    /// `true` with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
}

/// A random state deviation: angles uniform in ±`angle`, speeds in ±`speed`.
pub fn random_state(rng: &mut Rng, nx: usize, angle: f64, speed: f64) -> DVector<f64> {
    DVector::from_fn(nx, |i, _| {
        rng.sym() * if i < nx / 2 { angle } else { speed }
    })
}

/// A row-major nested array as a `DMatrix`.
pub fn dmatrix<const R: usize, const C: usize>(m: &[[f64; C]; R]) -> DMatrix<f64> {
    DMatrix::from_fn(R, C, |i, j| m[i][j])
}

/// A `DVector` as a fixed array (length checked).
pub fn array<const N: usize>(v: &DVector<f64>) -> [f64; N] {
    assert_eq!(v.len(), N, "vector length");
    std::array::from_fn(|i| v[i])
}

/// Median and maximum of a list of counts.
pub fn median_max(v: &[u32]) -> (u32, u32) {
    let mut s = v.to_vec();
    s.sort_unstable();
    (
        s.get(s.len() / 2).copied().unwrap_or(0),
        s.last().copied().unwrap_or(0),
    )
}

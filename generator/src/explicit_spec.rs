//! `controller.law` and `controller.explicit` in grid.json: which control law is emitted,
//! and the limits of the explicit law's enumeration (`docs/grid-json.md`).

use serde::{Deserialize, Serialize};

use crate::error::GenError;

/// The control law of the emitted controller.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum LawKind {
    /// The condensed QP solved online every sample (default).
    #[default]
    Online,
    /// The multi-parametric solution over the design region, located by a search tree;
    /// the online solver outside it.
    Explicit,
}

/// Limits of the explicit law (`controller.explicit`).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ExplicitSpec {
    /// Most critical regions before the enumeration gives up (default 20,000).
    pub max_regions: usize,
    /// Largest flash of the explicit tables in f64, bytes (default 1,048,576).
    pub max_flash_bytes: usize,
    /// Sampled states whose coverage is checked after the walk (and seed a new walk when
    /// in no region), default 10,000.
    pub coverage_samples: usize,
}

impl Default for ExplicitSpec {
    fn default() -> Self {
        ExplicitSpec {
            max_regions: 20_000,
            max_flash_bytes: 1 << 20,
            coverage_samples: 10_000,
        }
    }
}

/// Ranges (inclusive) of the `controller.explicit` fields.
pub mod limits {
    /// `max_regions`.
    pub const MAX_REGIONS: (usize, usize) = (1, 1_000_000);
    /// `max_flash_bytes`.
    pub const MAX_FLASH_BYTES: (usize, usize) = (1024, 1 << 30);
    /// `coverage_samples`.
    pub const COVERAGE_SAMPLES: (usize, usize) = (0, 1_000_000);
}

impl ExplicitSpec {
    /// Check every field against [`limits`].
    pub fn validate(&self) -> Result<(), GenError> {
        for (field, v, (lo, hi)) in [
            ("max_regions", self.max_regions, limits::MAX_REGIONS),
            (
                "max_flash_bytes",
                self.max_flash_bytes,
                limits::MAX_FLASH_BYTES,
            ),
            (
                "coverage_samples",
                self.coverage_samples,
                limits::COVERAGE_SAMPLES,
            ),
        ] {
            if !(lo..=hi).contains(&v) {
                return Err(GenError::invalid(
                    "controller.explicit",
                    field,
                    v,
                    format!("must be between {lo} and {hi}"),
                ));
            }
        }
        Ok(())
    }

    /// The enumeration limits.
    pub fn limits(&self) -> crate::explicit::ExplicitLimits {
        crate::explicit::ExplicitLimits {
            max_regions: self.max_regions,
            max_flash_bytes: self.max_flash_bytes,
        }
    }
}

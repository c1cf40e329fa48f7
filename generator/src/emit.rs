//! Stage 9: the emitter. It formats, it computes nothing.
//!
//! In: an [`EmitInput`] (the design's plain data, the iteration cap already chosen, the
//! scalar type, the input's name and hash). Out: the text of a `controller_*.rs` module:
//! a preamble, the dimensions with compile-time checks, the sampling and delay constants,
//! the plant model, the weights, the condensed QP, the bounds, the solver constants, and a
//! thin `step` that calls the hand-written [`generated::mpc::step`]-style code. Built with
//! `quote!`, formatted by prettyplease, deterministic byte for byte; the constant tables
//! are written as text in prettyplease's layout by [`crate::emit_tables`] (megabytes of
//! literals never pass through a token stream). Every float is written
//! in its shortest round-trip form (`{:?}`); a non-finite value is an error naming the
//! matrix and the index.

use nalgebra::{DMatrix, DVector};
use proc_macro2::{Literal, TokenStream};
use quote::{format_ident, quote};

use crate::error::GenError;
use crate::grid::Scalar;

/// Everything the emitter prints; produced by [`crate::pipeline`].
#[derive(Clone, Debug, PartialEq)]
pub struct EmitInput {
    /// The command that regenerates the file (for the preamble).
    pub command: String,
    /// The input file name as given (relative, no absolute path).
    pub source_name: String,
    /// FNV-1a 64 hash of the input bytes.
    pub source_hash: u64,
    /// Case name.
    pub case_name: String,
    /// Scalar type.
    pub scalar: Scalar,
    /// Named matrices and vectors, in emission order.
    pub items: Vec<Item>,
    /// Dimension constants (name, value, doc).
    pub dims: Vec<(String, usize, String)>,
    /// Compile-time checks on the dimensions, as `(lhs, rhs)` constant expressions.
    pub dim_checks: Vec<(String, String)>,
    /// Scalar constants (name, value, doc).
    pub scalars: Vec<(String, f64, String)>,
    /// Integer (u32) constants (name, value, doc).
    pub counts: Vec<(String, u32, String)>,
    /// Solver tolerances (primal, dual, zero) and the no-bound sentinel.
    pub solver_tolerances: (f64, f64, f64, f64),
    /// Index arrays `[usize; DIM]` (name, dimension name, values, doc).
    pub index_arrays: Vec<(String, String, Vec<usize>, String)>,
    /// Paragraphs appended to the preamble (e.g. the iteration cap's certificate).
    pub preamble_notes: Vec<String>,
    /// The explicit law's tables, when `controller.law = "explicit"` (then `step` looks
    /// the command up in them and solves online only outside the design region).
    pub explicit: Option<crate::explicit_emit::ExplicitTables>,
}

/// The shape of an emitted array.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// `[Real; LEN]` where LEN is the named dimension.
    Vector(String),
    /// `[[Real; COLS]; ROWS]`.
    Matrix(String, String),
    /// `[[[Real; COLS]; ROWS]; COUNT]`.
    Stack(String, String, String),
}

/// One emitted constant array.
#[derive(Clone, Debug, PartialEq)]
pub struct Item {
    /// SCREAMING_SNAKE name.
    pub name: String,
    /// Doc comment: symbol, shape, units, stage.
    pub doc: String,
    /// Shape with named dimensions.
    pub shape: Shape,
    /// Values, row-major; for a stack, matrices one after the other.
    pub values: Vec<f64>,
    /// Row length (columns) for matrices and stacks; the vector length otherwise.
    pub cols: usize,
    /// Rows per matrix (stacks) or rows (matrices); 1 for vectors.
    pub rows: usize,
}

impl Item {
    /// A vector item.
    pub fn vector(name: &str, doc: &str, dim: &str, v: &DVector<f64>) -> Item {
        Item {
            name: name.into(),
            doc: doc.into(),
            shape: Shape::Vector(dim.into()),
            values: v.iter().copied().collect(),
            cols: v.len(),
            rows: 1,
        }
    }
    /// A matrix item.
    pub fn matrix(name: &str, doc: &str, rows: &str, cols: &str, m: &DMatrix<f64>) -> Item {
        Item {
            name: name.into(),
            doc: doc.into(),
            shape: Shape::Matrix(rows.into(), cols.into()),
            values: m
                .row_iter()
                .flat_map(|r| r.iter().copied().collect::<Vec<_>>())
                .collect(),
            cols: m.ncols(),
            rows: m.nrows(),
        }
    }
    /// A stack of equally sized matrices.
    pub fn stack(
        name: &str,
        doc: &str,
        count: &str,
        rows: &str,
        cols: &str,
        ms: &[DMatrix<f64>],
    ) -> Item {
        let (r, c) = ms.first().map(|m| m.shape()).unwrap_or((0, 0));
        Item {
            name: name.into(),
            doc: doc.into(),
            shape: Shape::Stack(count.into(), rows.into(), cols.into()),
            values: ms
                .iter()
                .flat_map(|m| {
                    m.row_iter()
                        .flat_map(|row| row.iter().copied().collect::<Vec<_>>())
                        .collect::<Vec<_>>()
                })
                .collect(),
            cols: c,
            rows: r,
        }
    }
}

/// Round a value to the emitted scalar type (f32 rounds to nearest).
pub fn to_scalar(x: f64, scalar: Scalar) -> f64 {
    match scalar {
        Scalar::F64 => x,
        Scalar::F32 => f64::from(x as f32),
    }
}

/// |x| in shortest round-trip form (as `scalar`); a non-finite value is an error naming
/// `what`, `row` and `col`.
fn abs_text(
    x: f64,
    scalar: Scalar,
    what: &str,
    row: usize,
    col: usize,
) -> Result<String, GenError> {
    let non_finite = || GenError::NonFinite {
        matrix: what.to_string(),
        row,
        col,
    };
    if !x.is_finite() {
        return Err(non_finite());
    }
    Ok(match scalar {
        Scalar::F64 => format!("{:?}", x.abs()),
        Scalar::F32 => {
            let y = x as f32;
            if !y.is_finite() {
                return Err(non_finite());
            }
            format!("{:?}", y.abs())
        }
    })
}

/// The text prettyplease writes for [`float_tokens`]`(x, …)`: `-` and the literal.
pub(crate) fn float_text(
    x: f64,
    scalar: Scalar,
    what: &str,
    row: usize,
    col: usize,
) -> Result<String, GenError> {
    let text = abs_text(x, scalar, what, row, col)?;
    Ok(if x.is_sign_negative() {
        format!("-{text}")
    } else {
        text
    })
}

/// One float literal in shortest round-trip form, negative as `-lit`.
pub fn float_tokens(
    x: f64,
    scalar: Scalar,
    what: &str,
    row: usize,
    col: usize,
) -> Result<TokenStream, GenError> {
    let text = abs_text(x, scalar, what, row, col)?;
    let lit: Literal = text.parse().map_err(|_| GenError::Numerical {
        stage: "emit",
        message: format!("cannot write {x} of {what}[{row}][{col}] as a literal"),
    })?;
    let negative = x.is_sign_negative();
    Ok(if negative {
        quote!(-#lit)
    } else {
        quote!(#lit)
    })
}

/// The declaration of `item` with the placeholder of table `k` as its value (see
/// [`crate::emit_tables`]).
fn item_declaration(item: &Item, k: usize) -> TokenStream {
    let name = format_ident!("{}", item.name);
    let doc = &item.doc;
    let id = |s: &str| format_ident!("{}", s);
    let ty = match &item.shape {
        Shape::Vector(len) => {
            let len = id(len);
            quote!([Real; #len])
        }
        Shape::Matrix(rows, cols) => {
            let (rows_id, cols_id) = (id(rows), id(cols));
            quote!([[Real; #cols_id]; #rows_id])
        }
        Shape::Stack(count, rows, cols) => {
            let (count_id, rows_id, cols_id) = (id(count), id(rows), id(cols));
            quote!([[[Real; #cols_id]; #rows_id]; #count_id])
        }
    };
    let value = id(&crate::emit_tables::placeholder(k));
    quote! {
        #[doc = #doc]
        pub static #name: #ty = #value;
    }
}

/// The CRC-32 of the emitted tables as the generator wrote them: every item's values
/// rounded to the scalar type, then every index array, in declaration order, each value's
/// bits little-endian (see `mpc_core::integrity`).
pub fn constants_crc32(input: &EmitInput) -> u32 {
    let mut crc = mpc_core::integrity::Crc32::new();
    // Values as the module holds them: f64, or rounded to the nearest f32 (`to_scalar`, so
    // the cast back is exact).
    let real = |crc: &mut mpc_core::integrity::Crc32, v: &[f64]| match input.scalar {
        Scalar::F64 => crc.update(v),
        Scalar::F32 => {
            let v: Vec<f32> = v
                .iter()
                .map(|x| to_scalar(*x, Scalar::F32) as f32)
                .collect();
            crc.update(&v);
        }
    };
    for item in &input.items {
        real(&mut crc, &item.values);
    }
    for (_, _, values, _) in &input.index_arrays {
        crc.update(values);
    }
    if let Some(t) = &input.explicit {
        real(&mut crc, &t.half_width);
        real(&mut crc, &t.normals.concat());
        real(&mut crc, &t.offsets);
        crc.update(&t.children.concat());
        crc.update(&[t.root]);
        real(&mut crc, &t.gains.concat().concat());
        real(&mut crc, &t.law_offsets.concat());
        crc.update(&t.list_start);
        crc.update(&t.list_regions);
        crc.update(&t.row_start);
        crc.update(&t.region_law);
        real(&mut crc, &t.row_normals.concat());
        real(&mut crc, &t.row_offsets);
    }
    crc.finish()
}

/// `CONSTANTS_CRC32`, `constants_crc32()` (the same CRC over the tables as they are in
/// memory) and `constants_intact()`.
fn integrity_tokens(input: &EmitInput) -> Result<TokenStream, GenError> {
    let crc = constants_crc32(input);
    let crc_lit: TokenStream = format!("0x{crc:08X}")
        .parse()
        .map_err(|_| GenError::Numerical {
            stage: "emit",
            message: format!("cannot write the CRC {crc:#010x} as a literal"),
        })?;
    let feeds = input
        .items
        .iter()
        .map(|it| {
            let name = format_ident!("{}", it.name);
            match it.shape {
                Shape::Vector(_) => quote!(crc.update(core::hint::black_box(&#name));),
                Shape::Matrix(..) => {
                    quote!(crc.update(core::hint::black_box(&#name).as_flattened());)
                }
                Shape::Stack(..) => quote!(
                    crc.update(core::hint::black_box(&#name).as_flattened().as_flattened());
                ),
            }
        })
        .chain(input.index_arrays.iter().map(|(name, ..)| {
            let name = format_ident!("{}", name);
            quote!(crc.update(core::hint::black_box(&#name));)
        }))
        .chain(input.explicit.iter().flat_map(|_| {
            [
                quote!(crc.update(core::hint::black_box(EXPLICIT.half_width));),
                quote!(crc.update(core::hint::black_box(EXPLICIT.normals).as_flattened());),
                quote!(crc.update(core::hint::black_box(EXPLICIT.offsets));),
                quote!(crc.update(core::hint::black_box(EXPLICIT.children).as_flattened());),
                quote!(crc.update(&[core::hint::black_box(EXPLICIT.root)]);),
                quote!(crc.update(core::hint::black_box(EXPLICIT.gains).as_flattened().as_flattened());),
                quote!(crc.update(core::hint::black_box(EXPLICIT.law_offsets).as_flattened());),
                quote!(crc.update(core::hint::black_box(EXPLICIT.list_start));),
                quote!(crc.update(core::hint::black_box(EXPLICIT.list_regions));),
                quote!(crc.update(core::hint::black_box(EXPLICIT.row_start));),
                quote!(crc.update(core::hint::black_box(EXPLICIT.region_law));),
                quote!(crc.update(core::hint::black_box(EXPLICIT.row_normals).as_flattened());),
                quote!(crc.update(core::hint::black_box(EXPLICIT.row_offsets));),
            ]
        }))
        .collect::<Vec<_>>();
    let explicit_note = if input.explicit.is_some() {
        ", then the explicit law's tables as `EXPLICIT` holds them (`EXPLICIT_HALF_WIDTH` … `EXPLICIT_ROW_OFFSETS` and `EXPLICIT_ROOT`, in the struct's field order)"
    } else {
        ""
    };
    let bytes: usize = input.items.iter().map(|it| it.values.len()).sum::<usize>()
        * match input.scalar {
            Scalar::F64 => 8,
            Scalar::F32 => 4,
        }
        + 4 * input
            .index_arrays
            .iter()
            .map(|(_, _, v, _)| v.len())
            .sum::<usize>();
    let doc_const = format!(
        " CRC-32/ISO-HDLC of the constant tables, computed by the generator from the values it wrote: every `pub static` array of this module, in declaration order{explicit_note}, each value's bits little-endian (indices as `u32`); {bytes} bytes of online tables (`crate::integrity`)."
    );
    Ok(quote! {
        #[doc = #doc_const]
        pub const CONSTANTS_CRC32: u32 = #crc_lit;

        #[doc = " The CRC-32 of the tables as they are in memory now (one pass over every table; `black_box` keeps the compiler from folding it)."]
        pub fn constants_crc32() -> u32 {
            let mut crc = crate::integrity::Crc32::new();
            #(#feeds)*
            crc.finish()
        }

        #[doc = " `true` when every table is as generated (`constants_crc32() == CONSTANTS_CRC32`). Call it at boot: on `false` a table is corrupted and the controller must not run."]
        pub fn constants_intact() -> bool {
            constants_crc32() == CONSTANTS_CRC32
        }
    })
}

/// FNV-1a 64-bit hash of the input bytes (for the preamble).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Emit the module text.
pub fn emit(input: &EmitInput) -> Result<String, GenError> {
    let scalar = input.scalar;
    let real = match scalar {
        Scalar::F64 => quote!(f64),
        Scalar::F32 => quote!(f32),
    };
    let scalar_name = match scalar {
        Scalar::F64 => "f64",
        Scalar::F32 => "f32",
    };
    let pre1 = format!(
        " Generated by `{}` (generator {}) from `{}` (FNV-1a 64: {:#018x}). Do not edit by hand.",
        input.command,
        env!("CARGO_PKG_VERSION"),
        input.source_name,
        input.source_hash
    );
    let pre2 =
        " Checked by `tests/tests/generated_is_fresh.rs`; regenerate with the command above."
            .to_string();
    let pre3 = format!(" Case: {}. Scalar type: `{scalar_name}`.", input.case_name);
    let notes = input.preamble_notes.iter().map(|n| format!(" {n}"));
    let pre4 = " All arrays are row-major. States x = (θ₁…θ_NG rad, θ̇₁…θ̇_NG rad/s); inputs u = (Re I_h… , Im I_h…) pu on the system base.".to_string();
    let dims = input
        .dims
        .iter()
        .map(|(name, v, doc)| {
            let n = format_ident!("{}", name);
            let v = Literal::usize_unsuffixed(*v);
            quote! { #[doc = #doc] pub const #n: usize = #v; }
        })
        .collect::<Vec<_>>();
    let checks = input
        .dim_checks
        .iter()
        .map(|(lhs, rhs)| {
            let l: TokenStream = lhs.parse().map_err(|_| GenError::Numerical {
                stage: "emit",
                message: format!("bad dimension expression {lhs}"),
            })?;
            let r: TokenStream = rhs.parse().map_err(|_| GenError::Numerical {
                stage: "emit",
                message: format!("bad dimension expression {rhs}"),
            })?;
            Ok(quote! { const _: () = assert!(#l == #r); })
        })
        .collect::<Result<Vec<_>, GenError>>()?;
    let scalars = input
        .scalars
        .iter()
        .map(|(name, v, doc)| {
            let n = format_ident!("{}", name);
            let lit = float_tokens(*v, scalar, name, 0, 0)?;
            Ok(quote! { #[doc = #doc] pub const #n: Real = #lit; })
        })
        .collect::<Result<Vec<_>, GenError>>()?;
    let counts = input
        .counts
        .iter()
        .map(|(name, v, doc)| {
            let n = format_ident!("{}", name);
            let v = Literal::u32_unsuffixed(*v);
            quote! { #[doc = #doc] pub const #n: u32 = #v; }
        })
        .collect::<Vec<_>>();
    let tables = input
        .items
        .iter()
        .map(|it| crate::emit_tables::item_value(it, scalar))
        .collect::<Result<Vec<_>, _>>()?;
    let items = input
        .items
        .iter()
        .enumerate()
        .map(|(k, it)| item_declaration(it, k))
        .collect::<Vec<_>>();
    let index_arrays = input
        .index_arrays
        .iter()
        .map(|(name, dim, values, doc)| {
            let n = format_ident!("{}", name);
            let d = format_ident!("{}", dim);
            let v = values.iter().map(|x| Literal::usize_unsuffixed(*x));
            quote! { #[doc = #doc] pub static #n: [usize; #d] = [#(#v),*]; }
        })
        .collect::<Vec<_>>();
    let integrity = integrity_tokens(input)?;
    let (tp, td, tz, tinf) = input.solver_tolerances;
    let tp = float_tokens(tp, scalar, "primal_tol", 0, 0)?;
    let td = float_tokens(td, scalar, "dual_tol", 0, 0)?;
    let tz = float_tokens(tz, scalar, "zero_tol", 0, 0)?;
    let tinf = float_tokens(tinf, scalar, "inf_bound", 0, 0)?;
    let hash = Literal::u64_unsuffixed(input.source_hash);
    let step = match &input.explicit {
        Some(tables) => crate::explicit_emit::tokens(tables, scalar)?,
        None => quote! {
            #[doc = " The controller state the firmware owns (warm start, state estimate, input record, last plan)."]
            #[doc = " `Controller::new()` is a `const fn`: `static mut`-free firmware can keep it in a `static` cell or on the stack of the control task."]
            pub type Controller = mpc::Controller<Real, NX, NU, NZ, NC, NP>;

            #[doc = " One sample: `measurement` = (θ rad, θ̇ rad/s) measured `age_s` seconds ago (in the frame of `X_SS`);"]
            #[doc = " `arrived = false` for a lost sample. Returns the command (Re I_h…, Im I_h… in pu), always finite and inside"]
            #[doc = " `[U_MIN, U_MAX]`, with its status."]
            pub fn step(controller: &mut Controller, measurement: &[Real; NX], age_s: Real, arrived: bool) -> Output<Real, NU> {
                mpc::step(&DATA, controller, measurement, age_s, arrived)
            }
        },
    };
    let file = quote! {
        #![doc = #pre1]
        #![doc = ""]
        #![doc = #pre2]
        #![doc = ""]
        #![doc = #pre3]
        #![doc = #pre4]
        #(#![doc = ""] #![doc = #notes])*

        use crate::fast::{FastLaw, SetupMaps};
        use crate::estimator::{self, EstimatorData, EstimatorOutput, Frame};
        use crate::mpc::{self, ControllerData, Output};
        use crate::qp::{Mirror, QpData, Settings};

        #[doc = " The scalar type of this controller."]
        pub type Real = #real;

        #[doc = " FNV-1a 64 hash of the grid file this controller was generated from."]
        pub const SOURCE_FNV1A64: u64 = #hash;

        #(#dims)*
        #(#checks)*
        #(#scalars)*
        #(#counts)*
        #(#items)*
        #(#index_arrays)*

        #integrity

        #[doc = " Solver settings: tolerances scaled to `Real`, the iteration cap, and the no-bound sentinel (bounds at or beyond it are absent)."]
        pub const SETTINGS: Settings<Real> = Settings {
            primal_tol: #tp,
            dual_tol: #td,
            zero_tol: #tz,
            inf_bound: #tinf,
            max_iter: MAX_ITERATIONS,
        };

        #[doc = " All constants, as the hand-written `mpc::step` takes them."]
        pub static DATA: ControllerData<'static, Real, NX, NU, NZ, NC, NP, NS> = ControllerData {
            dt_s: DT_S,
            horizon: N_HORIZON,
            max_delay_samples: MAX_DELAY_SAMPLES,
            control_delay_samples: CONTROL_DELAY_SAMPLES,
            max_lost_samples: MAX_LOST_SAMPLES,
            x_ss: &X_SS,
            u_ss: &U_SS,
            u_min: &U_MIN,
            u_max: &U_MAX,
            du_lower: &DU_LOWER,
            du_upper: &DU_UPPER,
            angle_plausible_rad: ANGLE_PLAUSIBLE_RAD,
            speed_plausible_rad_s: SPEED_PLAUSIBLE_RAD_S,
            a: &A_DISCRETE,
            b: &B_DISCRETE,
            a_pow: &DELAY_A_POW,
            a_pow_b: &DELAY_A_POW_B,
            frac_a: &DELAY_FRAC_A,
            frac_b: &DELAY_FRAC_B,
            f: &LINEAR_TERM_FROM_STATE,
            f0: &LINEAR_TERM_CONSTANT,
            w0: &CONSTRAINT_BOUND,
            s: &CONSTRAINT_FROM_STATE,
            z_lower: &Z_LOWER,
            z_upper: &Z_UPPER,
            h: &HESSIAN,
            g: &CONSTRAINT_MATRIX,
            qp: QpData {
                r_inv: &HESSIAN_CHOL_INV,
                m: &CONSTRAINT_MATRIX_SCALED,
                n_eq: N_EQ,
                gram: Some(&CONSTRAINT_GRAM),
                mirror: Mirror {
                    pairs: MIRROR_PAIRS,
                    var: MIRROR_VAR,
                    coef: MIRROR_COEF,
                },
            },
            fast: FastLaw {
                gain: &FAST_GAIN,
                offset: &FAST_OFFSET,
                row_margin_gain: &FAST_ROW_MARGIN_GAIN,
                row_margin_offset: &FAST_ROW_MARGIN_OFFSET,
                pinned_first: FAST_PINNED_FIRST,
                dual_gain: &FAST_DUAL_GAIN,
                dual_offset: &FAST_DUAL_OFFSET,
            },
            setup: SetupMaps {
                v_gain: &SETUP_V_GAIN,
                v_offset: &SETUP_V_OFFSET,
                bound_gain: &SETUP_BOUND_GAIN,
                bound_offset: &SETUP_BOUND_OFFSET,
                row_gain: &SETUP_ROW_GAIN,
                row_offset: &SETUP_ROW_OFFSET,
                bound_weight: &SETUP_BOUND_WEIGHT,
                row_weight: &SETUP_ROW_WEIGHT,
                bound_norm: &SETUP_BOUND_NORM,
                row_norm: &SETUP_ROW_NORM,
                v_gain_abs_colsum: &SETUP_V_ABS_COLSUM,
            },
            settings: SETTINGS,
        };

        #step

        #[doc = " The state estimator's constants, as the hand-written `estimator::estimate` takes them."]
        pub static ESTIMATOR_DATA: EstimatorData<'static, Real, NX, NU, NG, NH, N_PMU, NY> = EstimatorData {
            dt_us: DT_US,
            pdc_wait_samples: PDC_WAIT_SAMPLES,
            x_ss: &X_SS,
            u_ss: &U_SS,
            a: &A_DISCRETE,
            b: &B_DISCRETE,
            c: &ESTIMATOR_C,
            gain: &ESTIMATOR_GAIN,
            pmu_target: &PMU_TARGET,
            machine_r_pu: &MACHINE_R_PU,
            machine_x_pu: &MACHINE_X_PU,
            emf_pu: &EMF_MAGNITUDE_PU,
            mh2_re: &CONVERTER_MH2_RE,
            mh2_im: &CONVERTER_MH2_IM,
            r_ss_re: &CONVERTER_R_SS_RE,
            r_ss_im: &CONVERTER_R_SS_IM,
            nominal_frequency_hz: NOMINAL_FREQUENCY_HZ,
            emf_tolerance: EMF_TOLERANCE,
            voltage_plausible_pu: VOLTAGE_PLAUSIBLE_PU,
            current_plausible_pu: CURRENT_PLAUSIBLE_PU,
            frequency_plausible_hz: FREQUENCY_PLAUSIBLE_HZ,
        };

        #[doc = " The estimator state the firmware owns (the estimate, the time-stamp slots, the input record); `Estimator::new()` is a `const fn`."]
        pub type Estimator = estimator::Estimator<Real, NX, NU, N_PMU, N_SLOTS>;

        #[doc = " One period at `now_us` (µs, the GPS time base): the PMU frames that arrived since the last call and the input"]
        #[doc = " (pu) that acted over the last period. Returns the estimate at its time stamp and its age, for `step`."]
        pub fn estimate(estimator: &mut Estimator, now_us: u64, frames: &[Frame<Real>], u_prev: &[Real; NU]) -> EstimatorOutput<Real, NX> {
            estimator::estimate(&ESTIMATOR_DATA, estimator, now_us, frames, u_prev)
        }
    };
    let parsed: syn::File = syn::parse2(file).map_err(|e| GenError::Numerical {
        stage: "emit",
        message: format!("the emitted tokens do not parse: {e}"),
    })?;
    crate::emit_tables::splice(&prettyplease::unparse(&parsed), &tables)
}

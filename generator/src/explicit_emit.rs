//! Emission of the explicit law's tables and its `step` (appended to the controller
//! module when `controller.law = "explicit"`): plain data from [`ExplicitLaw`], printed
//! with the emitter's float literals (shortest round-trip form).

use proc_macro2::{Literal, TokenStream};
use quote::quote;

use crate::emit::float_tokens;
use crate::error::GenError;
use crate::explicit::{Child, ExplicitLaw};
use crate::grid::Scalar;

/// The explicit tables as the emitter prints them.
#[derive(Clone, Debug, PartialEq)]
pub struct ExplicitTables {
    /// Design-box half-widths, NX.
    pub half_width: Vec<f64>,
    /// Node normals, NN × NX, row-major.
    pub normals: Vec<Vec<f64>>,
    /// Node offsets, NN.
    pub offsets: Vec<f64>,
    /// Node children, NN × 2 (below NN a node, NN + l law l).
    pub children: Vec<[u32; 2]>,
    /// The root (encoded as a child).
    pub root: u32,
    /// Law gains, NL × NU × NX.
    pub gains: Vec<Vec<Vec<f64>>>,
    /// Law offsets, NL × NU.
    pub law_offsets: Vec<Vec<f64>>,
    /// List leaves: start of each list in `list_regions` (NLISTS + 1 entries).
    pub list_start: Vec<u32>,
    /// The lists' entries: indices of stored regions.
    pub list_regions: Vec<u32>,
    /// Stored regions: start of each region's rows (NSR + 1 entries).
    pub row_start: Vec<u32>,
    /// Stored regions: their law.
    pub region_law: Vec<u32>,
    /// Stored region rows (normal · p ≤ offset): normals, NROWS × NX.
    pub row_normals: Vec<Vec<f64>>,
    /// Stored region rows: offsets, NROWS.
    pub row_offsets: Vec<f64>,
    /// Critical regions enumerated (for the documentation).
    pub regions: usize,
    /// Tree depth: the most node hyperplane tests of one lookup.
    pub depth: usize,
    /// The most hyperplane tests of one lookup, list leaves' region rows included.
    pub worst_tests: usize,
}

impl ExplicitTables {
    /// The tables of an enumerated law.
    pub fn new(law: &ExplicitLaw) -> ExplicitTables {
        let nn = law.tree.nodes.len();
        let nl = law.laws.len();
        let u = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
        let code = |c: Child| -> u32 {
            u(match c {
                Child::Node(n) => n,
                Child::Leaf(l) => nn + l,
                Child::List(k) => nn + nl + k,
            })
        };
        let stored = law.stored_regions();
        let mut list_start = vec![0u32];
        let mut list_regions = Vec::new();
        for list in &law.tree.lists {
            for r in list {
                list_regions.push(u(stored.binary_search(r).unwrap_or(0)));
            }
            list_start.push(u(list_regions.len()));
        }
        let mut row_start = vec![0u32];
        let mut region_law = Vec::new();
        let mut row_normals = Vec::new();
        let mut row_offsets = Vec::new();
        for r in &stored {
            if let (Some(reg), Some(l)) = (law.regions.get(*r), law.region_law.get(*r)) {
                for i in 0..reg.a.nrows() {
                    row_normals.push(reg.a.row(i).iter().copied().collect());
                    row_offsets.push(reg.b[i]);
                }
                region_law.push(u(*l));
            }
            row_start.push(u(row_offsets.len()));
        }
        ExplicitTables {
            half_width: law.half_width.iter().copied().collect(),
            normals: law
                .tree
                .nodes
                .iter()
                .map(|n| n.normal.iter().copied().collect())
                .collect(),
            offsets: law.tree.nodes.iter().map(|n| n.offset).collect(),
            children: law
                .tree
                .nodes
                .iter()
                .map(|n| [code(n.children[0]), code(n.children[1])])
                .collect(),
            root: code(law.tree.root),
            gains: law
                .laws
                .iter()
                .map(|l| {
                    l.gain
                        .row_iter()
                        .map(|r| r.iter().copied().collect())
                        .collect()
                })
                .collect(),
            law_offsets: law
                .laws
                .iter()
                .map(|l| l.offset.iter().copied().collect())
                .collect(),
            list_start,
            list_regions,
            row_start,
            region_law,
            row_normals,
            row_offsets,
            regions: law.regions.len(),
            depth: law.tree.depth,
            worst_tests: law.tree.worst_tests,
        }
    }
}

fn row(values: &[f64], scalar: Scalar, what: &str, r: usize) -> Result<TokenStream, GenError> {
    let lits = values
        .iter()
        .enumerate()
        .map(|(c, v)| float_tokens(*v, scalar, what, r, c))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(quote!([#(#lits),*]))
}

/// The tables, the `EXPLICIT` data and the explicit `step`.
pub fn tokens(t: &ExplicitTables, scalar: Scalar) -> Result<TokenStream, GenError> {
    let nn = Literal::usize_unsuffixed(t.normals.len());
    let nl = Literal::usize_unsuffixed(t.gains.len());
    let nr = Literal::usize_unsuffixed(t.regions);
    let depth = Literal::usize_unsuffixed(t.depth);
    let worst = Literal::usize_unsuffixed(t.worst_tests);
    let n_lists = Literal::usize_unsuffixed(t.list_start.len().saturating_sub(1));
    let n_entries = Literal::usize_unsuffixed(t.list_regions.len());
    let n_stored = Literal::usize_unsuffixed(t.region_law.len());
    let n_rows = Literal::usize_unsuffixed(t.row_offsets.len());
    let ints = |v: &[u32]| {
        let l = v.iter().map(|x| Literal::u32_unsuffixed(*x));
        quote!([#(#l),*])
    };
    let list_start = ints(&t.list_start);
    let list_regions = ints(&t.list_regions);
    let row_start = ints(&t.row_start);
    let region_law = ints(&t.region_law);
    let row_normals = t
        .row_normals
        .iter()
        .enumerate()
        .map(|(r, n)| row(n, scalar, "EXPLICIT_ROW_NORMALS", r))
        .collect::<Result<Vec<_>, _>>()?;
    let row_offsets = row(&t.row_offsets, scalar, "EXPLICIT_ROW_OFFSETS", 0)?;
    let root = Literal::u32_unsuffixed(t.root);
    let half = row(&t.half_width, scalar, "EXPLICIT_HALF_WIDTH", 0)?;
    let normals = t
        .normals
        .iter()
        .enumerate()
        .map(|(r, n)| row(n, scalar, "EXPLICIT_NORMALS", r))
        .collect::<Result<Vec<_>, _>>()?;
    let offsets = row(&t.offsets, scalar, "EXPLICIT_OFFSETS", 0)?;
    let children = t.children.iter().map(|[a, b]| {
        let (a, b) = (Literal::u32_unsuffixed(*a), Literal::u32_unsuffixed(*b));
        quote!([#a, #b])
    });
    let gains = t
        .gains
        .iter()
        .enumerate()
        .map(|(l, g)| {
            let rows = g
                .iter()
                .map(|r| row(r, scalar, "EXPLICIT_GAINS", l))
                .collect::<Result<Vec<_>, _>>()?;
            Ok(quote!([#(#rows),*]))
        })
        .collect::<Result<Vec<_>, GenError>>()?;
    let law_offsets = t
        .law_offsets
        .iter()
        .enumerate()
        .map(|(l, o)| row(o, scalar, "EXPLICIT_LAW_OFFSETS", l))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(quote! {
        #[doc = " Critical regions of the condensed QP over the design box (informational)."]
        pub const EXPLICIT_REGIONS: usize = #nr;
        #[doc = " NN: nodes of the point-location tree."]
        pub const EXPLICIT_NODES: usize = #nn;
        #[doc = " NL: distinct affine laws of ũ₀."]
        pub const EXPLICIT_LAWS: usize = #nl;
        #[doc = " Tree depth: the most node hyperplane tests of one lookup."]
        pub const EXPLICIT_DEPTH: usize = #depth;
        #[doc = " The most hyperplane tests of one lookup, the region rows of a list leaf included."]
        pub const EXPLICIT_WORST_TESTS: usize = #worst;
        #[doc = " List leaves (regions the tree does not separate, tested row by row)."]
        pub const EXPLICIT_LISTS: usize = #n_lists;
        #[doc = " Entries of all lists."]
        pub const EXPLICIT_LIST_ENTRIES: usize = #n_entries;
        #[doc = " Regions stored with their rows (those in lists)."]
        pub const EXPLICIT_STORED: usize = #n_stored;
        #[doc = " Rows of the stored regions."]
        pub const EXPLICIT_ROWS: usize = #n_rows;
        #[doc = " Design-box half-widths (NX): δ_max rad (angles), region_speed_rad_s rad/s (speeds)."]
        pub const EXPLICIT_HALF_WIDTH: [Real; NX] = #half;
        #[doc = " Node hyperplane normals (EXPLICIT_NODES × NX, unit norm): normal · p ≤ offset goes left."]
        pub const EXPLICIT_NORMALS: [[Real; NX]; EXPLICIT_NODES] = [#(#normals),*];
        #[doc = " Node hyperplane offsets (EXPLICIT_NODES)."]
        pub const EXPLICIT_OFFSETS: [Real; EXPLICIT_NODES] = #offsets;
        #[doc = " Node children (EXPLICIT_NODES × 2): below EXPLICIT_NODES a node, EXPLICIT_NODES + l the law l."]
        pub const EXPLICIT_CHILDREN: [[u32; 2]; EXPLICIT_NODES] = [#(#children),*];
        #[doc = " The root, encoded as a child."]
        pub const EXPLICIT_ROOT: u32 = #root;
        #[doc = " Law gains (EXPLICIT_LAWS × NU × NX): ũ₀ = gain p + offset, pu per rad and per rad/s."]
        pub const EXPLICIT_GAINS: [[[Real; NX]; NU]; EXPLICIT_LAWS] = [#(#gains),*];
        #[doc = " Law offsets (EXPLICIT_LAWS × NU), pu."]
        pub const EXPLICIT_LAW_OFFSETS: [[Real; NU]; EXPLICIT_LAWS] = [#(#law_offsets),*];
        #[doc = " Start of each list in EXPLICIT_LIST_REGIONS (EXPLICIT_LISTS + 1)."]
        pub const EXPLICIT_LIST_START: [u32; EXPLICIT_LISTS + 1] = #list_start;
        #[doc = " The lists' entries: stored-region indices."]
        pub const EXPLICIT_LIST_REGIONS: [u32; EXPLICIT_LIST_ENTRIES] = #list_regions;
        #[doc = " Start of each stored region's rows (EXPLICIT_STORED + 1)."]
        pub const EXPLICIT_ROW_START: [u32; EXPLICIT_STORED + 1] = #row_start;
        #[doc = " Law of each stored region."]
        pub const EXPLICIT_REGION_LAW: [u32; EXPLICIT_STORED] = #region_law;
        #[doc = " Stored region rows (EXPLICIT_ROWS × NX, unit norm): normal · p ≤ offset inside."]
        pub const EXPLICIT_ROW_NORMALS: [[Real; NX]; EXPLICIT_ROWS] = [#(#row_normals),*];
        #[doc = " Stored region row offsets (EXPLICIT_ROWS)."]
        pub const EXPLICIT_ROW_OFFSETS: [Real; EXPLICIT_ROWS] = #row_offsets;
        #[doc = " The explicit tables, as `explicit::step` takes them."]
        pub static EXPLICIT: crate::explicit::ExplicitData<'static, Real, NX, NU, EXPLICIT_NODES, EXPLICIT_LAWS, { EXPLICIT_LISTS + 1 }, EXPLICIT_LIST_ENTRIES, { EXPLICIT_STORED + 1 }, EXPLICIT_STORED, EXPLICIT_ROWS> = crate::explicit::ExplicitData {
            half_width: &EXPLICIT_HALF_WIDTH,
            normals: &EXPLICIT_NORMALS,
            offsets: &EXPLICIT_OFFSETS,
            children: &EXPLICIT_CHILDREN,
            root: EXPLICIT_ROOT,
            gains: &EXPLICIT_GAINS,
            law_offsets: &EXPLICIT_LAW_OFFSETS,
            list_start: &EXPLICIT_LIST_START,
            list_regions: &EXPLICIT_LIST_REGIONS,
            row_start: &EXPLICIT_ROW_START,
            region_law: &EXPLICIT_REGION_LAW,
            row_normals: &EXPLICIT_ROW_NORMALS,
            row_offsets: &EXPLICIT_ROW_OFFSETS,
        };

        #[doc = " The controller state the firmware owns (warm start, state estimate, input record, last plan)."]
        pub type Controller = mpc::Controller<Real, NX, NU, NZ, NC, NP>;

        #[doc = " One sample with the explicit law: `measurement` = (θ rad, θ̇ rad/s) measured `age_s` seconds ago;"]
        #[doc = " `arrived = false` for a lost sample. Inside the design box the command is a table lookup"]
        #[doc = " (`Output::law` = `Explicit`), outside it the online solver's (`OutsideRegion`); always finite"]
        #[doc = " and inside `[U_MIN, U_MAX]`."]
        pub fn step(controller: &mut Controller, measurement: &[Real; NX], age_s: Real, arrived: bool) -> Output<Real, NU> {
            crate::explicit::step(&DATA, &EXPLICIT, controller, measurement, age_s, arrived)
        }
    })
}

//! The sparse path (faer's sparse LU: Newton power flow with a sparse Jacobian, Kron
//! reduction by solving Y_rr X = [Y_rg | E_h]) and the dense path (full Jacobian LU,
//! inverse of Y_rr) give the same power flow and reduced network, on the shipped grid,
//! IEEE 39 with two links and IEEE 68 with three links (both checked in under scenarios/).

#![cfg(test)]

mod common;

use generator::grid::Grid;
use generator::network::{C64, ReducedNetwork, Topology};
use generator::operating_point::{self, OperatingPoint, Path};
use generator::sparse;
use nalgebra::DMatrix;

const TOL: f64 = 1e-10;

fn repo_file(rel: &str) -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(rel);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn rel_diff(a: &DMatrix<C64>, b: &DMatrix<C64>) -> f64 {
    assert_eq!(a.shape(), b.shape());
    let scale = common::max_abs(a).max(common::max_abs(b)).max(1.0);
    common::max_abs(&(a - b)) / scale
}

fn assert_same_network(dense: &ReducedNetwork, sparse: &ReducedNetwork, name: &str) {
    for (what, a, b) in [
        ("M_g1", &dense.mg1, &sparse.mg1),
        ("M_g2", &dense.mg2, &sparse.mg2),
        ("M_h1", &dense.mh1, &sparse.mh1),
        ("M_h2", &dense.mh2, &sparse.mh2),
    ] {
        let d = rel_diff(a, b);
        assert!(d < TOL, "{name}: {what} differs by {d:e} (relative)");
    }
}

fn assert_same_point(dense: &OperatingPoint, sparse: &OperatingPoint, name: &str) {
    let (pd, ps) = (&dense.power_flow, &sparse.power_flow);
    assert!(pd.mismatch_pu < 1e-10 && ps.mismatch_pu < 1e-10, "{name}");
    for (k, (a, b)) in pd.v.iter().zip(ps.v.iter()).enumerate() {
        assert!(
            (a - b).norm() < TOL,
            "{name}: V of bus index {k}: {a} vs {b}"
        );
    }
    for (a, b) in pd
        .gen_p_pu
        .iter()
        .zip(&ps.gen_p_pu)
        .chain(pd.gen_q_pu.iter().zip(&ps.gen_q_pu))
    {
        assert!((a - b).abs() < TOL, "{name}: machine power {a} vs {b}");
    }
    assert_same_network(&dense.plant.network, &sparse.plant.network, name);
    let dx = (&dense.x_ss - &sparse.x_ss).amax();
    assert!(dx < TOL, "{name}: x_ss differs by {dx:e}");
}

fn check(text: &str, name: &str) -> Grid {
    let grid = Grid::from_json(text).expect("grid");
    let dense = operating_point::compute_with(&grid, Path::Dense).expect("dense path");
    let sparse = operating_point::compute_with(&grid, Path::Sparse).expect("sparse path");
    assert_same_point(&dense, &sparse, name);
    grid
}

#[test]
fn sparse_and_dense_paths_agree_on_the_shipped_grid() {
    check(common::SHIPPED, "shipped grid (explicit point)");
    check(
        &common::shipped_power_flow().to_string(),
        "shipped grid (power flow point)",
    );
}

#[test]
fn sparse_and_dense_paths_agree_on_ieee39_with_two_links() {
    let grid = check(
        &repo_file("scenarios/ieee39_2links/grid.json"),
        "IEEE 39, 2 links",
    );
    // The sparse Y_bus holds exactly the dense one's entries, and only O(branches) of them.
    let ys = sparse::bus_admittance(&grid, &Topology::default()).expect("sparse Y");
    let yd = generator::network::bus_admittance(&grid, &Topology::default());
    assert_eq!(ys.to_dense(), yd);
    let nnz = ys.entries().len();
    assert!(nnz <= grid.buses.len() + 2 * (grid.lines.len() + grid.transformers.len()));
}

#[test]
fn sparse_and_dense_paths_agree_on_ieee68_with_three_links() {
    check(
        &repo_file("scenarios/ieee68_3links/grid.json"),
        "IEEE 68, 3 links",
    );
}

#[test]
fn both_paths_report_a_singular_eliminated_network() {
    // Y_rr singular by structure (bus 3 without any entry) and by value (the block of
    // buses 2 and 3 of rank one): both paths return the Kron-reduction error, no panic.
    let v = serde_json::json!({
        "system": {"base_mva": 100, "f_hz": 50},
        "buses": [{"id": 1}, {"id": 2}, {"id": 3}],
        "lines": [
            {"from": 1, "to": 2, "r_pu": 0.0, "x_pu": 0.1},
            {"from": 2, "to": 3, "r_pu": 0.0, "x_pu": 0.1}
        ],
        "generators": [
            {"id": "G1", "bus": 1, "s_mva": 100, "h_s": 5, "xd_prime_pu": 0.3, "v_set_pu": 1, "slack": true}
        ]
    });
    let grid = Grid::from_json(&v.to_string()).expect("grid");
    let y = C64::new(0.0, -10.0);
    let structural = vec![(0, 0, y), (0, 1, -y), (1, 0, -y), (1, 1, y)];
    // Rows of buses 2 and 3 equal: (y, y, 0)... rank one in the eliminated block.
    let rank_one = vec![(0, 0, y), (1, 1, y), (1, 2, y), (2, 1, y), (2, 2, y)];
    for (name, entries) in [("structural", structural), ("rank one", rank_one)] {
        let ybus = sparse::SparseY::from_entries(3, &entries).expect("Y");
        let e = sparse::reduce(&grid, &ybus).expect_err(name);
        assert!(e.to_string().contains("Kron reduction"), "{name}: {e}");
        let ed = generator::network::reduce(&grid, &ybus.to_dense()).expect_err(name);
        assert!(ed.to_string().contains("Kron reduction"), "{name}: {ed}");
    }
}

#[test]
fn kron_in_column_panels_gives_the_network_of_x_held_whole() {
    // case118 (MATPOWER's, 118 buses, 54 machines with the stated default data) and IEEE 68
    // with three links (16 machines, 6 converter columns): X = Y_rr⁻¹ [Y_rg | E_h] solved
    // one column, 7 columns (a last panel narrower than the others) and the default 64 at
    // a time, against X held whole (the path before panels) and the dense inverse.
    let case118 = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/matpower/case118.m");
    let imported = generator::import::matpower::import(&case118, None, &Default::default())
        .expect("case118 imports");
    let ieee68 = Grid::from_json(&repo_file("scenarios/ieee68_3links/grid.json")).expect("grid");
    for (grid, name) in [(imported, "case118"), (ieee68, "IEEE 68, 3 links")] {
        let op = operating_point::compute_with(&grid, Path::Sparse).expect("operating point");
        let load_y = operating_point::load_admittances(&grid, &op.power_flow);
        let y = sparse::bus_admittance(&grid, &Topology::default())
            .and_then(|y| y.with_diagonal(&load_y))
            .expect("Y with loads");
        let whole = sparse::reduce_in_panels(&grid, &y, usize::MAX).expect("X whole");
        let dense = generator::network::reduce(&grid, &y.to_dense()).expect("dense");
        assert_same_network(&dense, &whole, name);
        let columns = grid.generators.len() + grid.n_converters();
        assert!(columns > 7, "{name}: {columns} columns");
        for width in [1, 7, sparse::KRON_PANEL_COLUMNS] {
            let panels = sparse::reduce_in_panels(&grid, &y, width).expect("panels");
            for (what, a, b) in [
                ("M_g1", &whole.mg1, &panels.mg1),
                ("M_g2", &whole.mg2, &panels.mg2),
                ("M_h1", &whole.mh1, &panels.mh1),
                ("M_h2", &whole.mh2, &panels.mh2),
            ] {
                let d = rel_diff(a, b);
                assert!(
                    d <= 1e-12,
                    "{name}, panels of {width}: {what} differs by {d:e}"
                );
            }
        }
        // The panels are shared among worker threads: two runs, and any number of
        // workers, give the same bits.
        let (a, b) = (sparse::reduce(&grid, &y), sparse::reduce(&grid, &y));
        let a = a.expect("reduce");
        assert_eq!(a, b.expect("reduce"), "{name}: not deterministic");
        for workers in [1, 3, 64] {
            let w = sparse::reduce_with_workers(&grid, &y, sparse::KRON_PANEL_COLUMNS, workers)
                .expect("reduce");
            assert_eq!(a, w, "{name}: {workers} workers change the result");
            let w7 = sparse::reduce_with_workers(&grid, &y, 7, workers).expect("reduce");
            let one7 = sparse::reduce_with_workers(&grid, &y, 7, 1).expect("reduce");
            assert_eq!(one7, w7, "{name}: panels of 7, {workers} workers");
        }
    }
}

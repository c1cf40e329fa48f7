//! cargo-fuzz target `grid_parse`: see `hvdc_mpc_fuzz::grid_parse`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| hvdc_mpc_fuzz::grid_parse(data));

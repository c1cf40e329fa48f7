//! cargo-fuzz target `grid_numbers`: see `hvdc_mpc_fuzz::grid_numbers`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| hvdc_mpc_fuzz::grid_numbers(data));

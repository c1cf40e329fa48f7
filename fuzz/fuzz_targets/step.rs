//! cargo-fuzz target `step`: see `hvdc_mpc_fuzz::step`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| hvdc_mpc_fuzz::step(data));

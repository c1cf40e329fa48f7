//! cargo-fuzz target `pipeline`: see `hvdc_mpc_fuzz::pipeline`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| hvdc_mpc_fuzz::pipeline(data));

//! libFuzzer on [`facetalk_fuzz::motion_json`].

#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| facetalk_fuzz::motion_json::check(data));

//! libFuzzer on [`facetalk_fuzz::model_load`].

#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| facetalk_fuzz::model_load::check(data));

//! libFuzzer on [`facetalk_fuzz::obj_import`].

#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| facetalk_fuzz::obj_import::check(data));

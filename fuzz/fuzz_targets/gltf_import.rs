//! libFuzzer on [`facetalk_fuzz::gltf_import`].

#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| facetalk_fuzz::gltf_import::check(data));

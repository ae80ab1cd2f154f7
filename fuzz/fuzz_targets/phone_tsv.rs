//! libFuzzer on [`facetalk_fuzz::phone_tsv`].

#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| facetalk_fuzz::phone_tsv::check(data));

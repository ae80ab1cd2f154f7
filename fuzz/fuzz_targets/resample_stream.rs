//! libFuzzer on [`facetalk_fuzz::resample_stream`].

#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| facetalk_fuzz::resample_stream::check(data));

//! libFuzzer on [`facetalk_fuzz::audio_decode`].

#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| facetalk_fuzz::audio_decode::check(data));

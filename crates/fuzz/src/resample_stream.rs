//! The streaming resampler at any input rate, fed in chunks of any sizes: it accepts the rate or
//! refuses it, and then gives exactly `ceil(n · 16000 / rate)` samples, the same to the bit
//! however the input is split.

use facetalk::resample::Resampler;

/// Input samples at most per case.
const MAX_SAMPLES: usize = 1 << 15;

/// Input: the rate (u32 LE), chunk lengths (a byte each, ×37 samples) up to a zero byte, then
/// bytes the samples are made from.
pub fn check(data: &[u8]) {
    let Some((rate, rest)) = data.split_first_chunk::<4>() else {
        return;
    };
    let rate = u32::from_le_bytes(*rate);
    let split = rest.iter().position(|&b| b == 0).unwrap_or(rest.len());
    let (chunks, seed) = (&rest[..split], rest.get(split + 1..).unwrap_or(&[]));
    let n = (seed.len() * 16).min(MAX_SAMPLES);
    let samples: Vec<f32> = (0..n)
        .map(|i| f32::from(seed[i % seed.len()] as i8) / 128.0 * ((i % 7) as f32 / 7.0))
        .collect();

    let Ok(mut whole) = Resampler::new(rate) else {
        return;
    };
    whole.push(samples.iter().copied()).expect("push");
    let mut expected = whole.take();
    expected.extend(whole.finish().expect("finish"));
    assert_eq!(
        expected.len() as u64,
        (n as u64 * 16_000).div_ceil(u64::from(rate)),
        "output length at {rate} Hz"
    );

    let mut streamed = Resampler::new(rate).expect("the same rate is accepted twice");
    let mut out = Vec::new();
    let mut at = 0;
    for &len in chunks.iter().cycle() {
        if at >= n {
            break;
        }
        let end = (at + usize::from(len) * 37).min(n);
        streamed
            .push(samples[at..end].iter().copied())
            .expect("push");
        out.extend(streamed.take());
        at = end;
    }
    streamed.push(samples[at..].iter().copied()).expect("push");
    out.extend(streamed.take());
    out.extend(streamed.finish().expect("finish"));
    assert!(
        out.iter()
            .map(|s| s.to_bits())
            .eq(expected.iter().map(|s| s.to_bits())),
        "streamed output differs from one push at {rate} Hz"
    );
}

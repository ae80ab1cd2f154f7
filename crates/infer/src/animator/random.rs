//! The animator's seeded random numbers.
//!
//! The animator generates ground-truth training motion, so a seed must give the same motion on every
//! platform and after dependency updates. PCG64 (`rand_pcg::Pcg64`, the XSL-RR 128/64 generator)
//! is a fixed, published algorithm with a reference output stream, small and fast. The conversion
//! of its 64-bit outputs to floats and Gaussians is done here rather than with `rand`'s
//! distributions, whose sampling algorithms are only value-stable within one minor version.
//!
//! Each use (blinks, accents, gaze, style) draws from its own PCG stream, so that for example a
//! change to the blink model does not reshuffle the brow accents of the same seed.

use rand_pcg::Pcg64;
use rand_pcg::rand_core::Rng;

/// Independent random streams, one per use.
#[derive(Clone, Copy)]
pub(crate) enum Stream {
    /// Blink times, durations and amplitudes.
    Blinks = 1,
    /// Brow/squint accents chosen on stressed vowels, and their strengths.
    Accents = 2,
    /// Eye saccades.
    Gaze = 3,
    /// The utterance-level asymmetry.
    Asymmetry = 4,
    /// [`super::Style::from_seed`].
    Style = 5,
}

/// A seeded generator of uniform and normal variates.
pub(crate) struct Random(Pcg64);

impl Random {
    /// The generator of `stream` for `seed`.
    pub(crate) fn new(seed: u64, stream: Stream) -> Self {
        // SplitMix64 finaliser, so that nearby seeds start from unrelated states.
        let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        let state = (u128::from(z) << 64) | u128::from(seed);
        Self(Pcg64::new(state, stream as u128))
    }

    /// Uniform in [0, 1), with 53 random bits.
    pub(crate) fn uniform(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub(crate) fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box–Muller).
    pub(crate) fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]: the logarithm stays finite
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// `true` with probability `p`.
    pub(crate) fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }

    /// −1 or +1 with equal probability.
    pub(crate) fn sign(&mut self) -> f64 {
        if self.chance(0.5) { 1.0 } else { -1.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_deterministic_and_distinct() {
        let draw = |seed, stream| {
            let mut r = Random::new(seed, stream);
            (0..4).map(|_| r.uniform()).collect::<Vec<_>>()
        };
        assert_eq!(draw(7, Stream::Blinks), draw(7, Stream::Blinks));
        assert_ne!(draw(7, Stream::Blinks), draw(8, Stream::Blinks));
        assert_ne!(draw(7, Stream::Blinks), draw(7, Stream::Gaze));
    }

    #[test]
    fn variates_have_the_right_moments() {
        let mut r = Random::new(1, Stream::Style);
        let n = 20_000;
        let u: Vec<f64> = (0..n).map(|_| r.uniform()).collect();
        assert!(u.iter().all(|x| (0.0..1.0).contains(x)));
        let mean = u.iter().sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.01, "{mean}");
        let z: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = z.iter().sum::<f64>() / n as f64;
        let var = z.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
        let signs: f64 = (0..n).map(|_| r.sign()).sum();
        assert!(signs.abs() < 400.0);
        assert!((r.range(2.0, 3.0) - 2.5).abs() <= 0.5);
    }
}

//! Seeded byte-level mutations of seed inputs — bit flips, boundary bytes, inserted, deleted and
//! repeated runs, truncation, splices of two seeds — for replaying many mutants through the
//! checks in the ordinary test suite. Unlike libFuzzer (`scripts/fuzz.sh`) it is blind to
//! coverage; it is what CI can afford on every run, and the same seed gives the same mutants on
//! every machine.

use rand_pcg::Pcg64;
use rand_pcg::rand_core::Rng;

/// Bytes that sit on the edges of the values parsers read.
const INTERESTING: [u8; 8] = [0x00, 0x01, 0x7F, 0x80, 0xFF, b'0', b'-', b'.'];

/// A deterministic source of mutants.
pub struct Mutator(Pcg64);

impl Mutator {
    /// The mutator for `seed`.
    pub fn new(seed: u64) -> Self {
        Self(Pcg64::new(
            u128::from(seed) << 64 | 0x853c_49e6_748f_ea9b,
            0xda3e_39cb_94b9_5bdb,
        ))
    }

    /// A number in `0..n` (`n` > 0).
    fn below(&mut self, n: usize) -> usize {
        (self.0.next_u64() % n as u64) as usize
    }

    /// `input` with one to four mutations applied; `other` is spliced in by one of them.
    pub fn mutate(&mut self, input: &[u8], other: &[u8]) -> Vec<u8> {
        let mut out = input.to_vec();
        for _ in 0..1 + self.below(4) {
            self.mutate_once(&mut out, other);
        }
        out
    }

    fn mutate_once(&mut self, out: &mut Vec<u8>, other: &[u8]) {
        let len = out.len();
        match self.below(7) {
            0 if len > 0 => {
                let at = self.below(len);
                out[at] ^= 1 << self.below(8);
            }
            1 if len > 0 => {
                let at = self.below(len);
                out[at] = INTERESTING[self.below(INTERESTING.len())];
            }
            2 if len >= 4 => {
                // A little-endian u32 at an edge: 0, 1, the largest, or the top bit.
                let at = self.below(len - 3);
                let value = [0u32, 1, u32::MAX, 1 << 31][self.below(4)];
                out[at..at + 4].copy_from_slice(&value.to_le_bytes());
            }
            3 if len > 0 => {
                let at = self.below(len);
                let n = 1 + self.below((len - at).min(64));
                out.drain(at..at + n);
            }
            4 => {
                let at = self.below(len + 1);
                let n = 1 + self.below(64);
                let byte = INTERESTING[self.below(INTERESTING.len())];
                out.splice(at..at, std::iter::repeat_n(byte, n));
            }
            5 if len > 0 => out.truncate(self.below(len)),
            _ if !other.is_empty() => {
                // The head of this input with the tail of the other.
                let at = self.below(len + 1);
                let from = self.below(other.len());
                out.truncate(at);
                out.extend_from_slice(&other[from..]);
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_mutants_and_they_differ() {
        let input = b"0.00\t0.10\tsil\n0.10\t0.20\tM\n".to_vec();
        let (mut a, mut b) = (Mutator::new(7), Mutator::new(7));
        let mutants: Vec<_> = (0..50).map(|_| a.mutate(&input, b"xyz")).collect();
        let again: Vec<_> = (0..50).map(|_| b.mutate(&input, b"xyz")).collect();
        assert_eq!(mutants, again);
        assert!(mutants.iter().filter(|m| **m != input).count() > 40);
    }
}

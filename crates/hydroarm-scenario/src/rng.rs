//! Portable, reproducible random streams.
//!
//! [`ScenarioRng`] is ChaCha8 (`rand_chacha`), whose output is fixed by the
//! algorithm: the same key and stream give the same bits on every platform and
//! version. [`stream_rng`] expands a `u64` seed into the 256-bit key with
//! splitmix64 and selects one of the 2⁶⁴ ChaCha streams of that key, so the
//! environments of one batch (`stream = 0, 1, 2, …`) draw from independent
//! keystreams of one seed.

use rand::{Rng, RngExt, SeedableRng};

use crate::range::UniformRange;

/// The generator every scenario draws from: ChaCha8, portable and reproducible.
pub type ScenarioRng = rand_chacha::ChaCha8Rng;

/// One step of splitmix64 (Steele, Lea & Flood 2014): advances `state` and
/// returns a well-mixed 64-bit value.
#[inline(always)]
pub(crate) fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The generator of stream `stream` of seed `seed`.
///
/// The key is four successive splitmix64 outputs of `seed`; `stream` is the
/// ChaCha stream (nonce). Different streams of one seed are independent
/// keystreams; the same `(seed, stream)` always gives the same sequence.
pub fn stream_rng(seed: u64, stream: u64) -> ScenarioRng {
    let mut key = [0u8; 32];
    let mut state = seed;
    for chunk in key.chunks_exact_mut(8) {
        chunk.copy_from_slice(&splitmix64(&mut state).to_le_bytes());
    }
    let mut rng = ScenarioRng::from_seed(key);
    rng.set_stream(stream);
    rng
}

/// A new generator keyed by 256 bits drawn from `rng`: a component that keeps
/// drawing while it is sampled (Ornstein–Uhlenbeck noise) owns one, so its
/// realisation does not depend on what else is drawn from `rng` later.
pub(crate) fn child_rng(rng: &mut ScenarioRng) -> ScenarioRng {
    let mut key = [0u8; 32];
    rng.fill_bytes(&mut key);
    ScenarioRng::from_seed(key)
}

/// A uniform draw from `[range.lo, range.hi]` (53-bit resolution).
pub(crate) fn uniform(rng: &mut ScenarioRng, range: UniformRange) -> f64 {
    let u: f64 = rng.random();
    range.lo + (range.hi - range.lo) * u
}

/// A uniform draw from `[-half_width, half_width]`.
pub(crate) fn symmetric(rng: &mut ScenarioRng, half_width: f64) -> f64 {
    uniform(rng, UniformRange::new(-half_width, half_width))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_reference_values() {
        // First outputs of splitmix64 from state 0 (the published test vector).
        let mut s = 0u64;
        assert_eq!(splitmix64(&mut s), 0xE220_A839_7B1D_CDAF);
        assert_eq!(splitmix64(&mut s), 0x6E78_9E6A_A1B9_65F4);
    }

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let draw = |seed, stream| {
            let mut r = stream_rng(seed, stream);
            (0..8).map(|_| r.next_u64()).collect::<Vec<_>>()
        };
        assert_eq!(draw(7, 3), draw(7, 3));
        assert_ne!(draw(7, 3), draw(7, 4));
        assert_ne!(draw(7, 3), draw(8, 3));
        assert_ne!(draw(0, 0), draw(0, 1));
    }

    #[test]
    fn bits_are_pinned() {
        // Regression guard for portability: these bits must never change.
        let mut r = stream_rng(42, 5);
        let got = [r.next_u64(), r.next_u64()];
        assert_eq!(got, PINNED);
    }

    /// The first block of ChaCha8 with the splitmix64(42) key, counter 0 and
    /// nonce 5, as computed by an independent implementation of the ChaCha
    /// block function (8 rounds, 64-bit counter, 64-bit nonce).
    const PINNED: [u64; 2] = [14_797_089_756_927_734_760, 13_668_938_261_625_749_490];

    #[test]
    fn uniform_stays_in_range() {
        let mut r = stream_rng(1, 0);
        let range = UniformRange::new(-2.0, 3.0);
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for _ in 0..10_000 {
            let x = uniform(&mut r, range);
            assert!((-2.0..=3.0).contains(&x));
            lo = lo.min(x);
            hi = hi.max(x);
        }
        assert!(lo < -1.99 && hi > 2.99);
        assert_eq!(uniform(&mut r, UniformRange::new(1.5, 1.5)), 1.5);
    }

    #[test]
    fn child_is_independent_of_later_draws() {
        let mut a = stream_rng(9, 0);
        let mut b = stream_rng(9, 0);
        let mut ca = child_rng(&mut a);
        let mut cb = child_rng(&mut b);
        let _ = b.next_u64();
        assert_eq!(ca.next_u64(), cb.next_u64());
        assert_ne!(ca.next_u64(), a.next_u64());
    }
}

//! The random draws of one FCIT run: SplitMix64 streams and Fisher-Yates
//! permutations, written out here so that a seed gives the same test on every
//! platform and every version of the `rand` crates.

/// SplitMix64 (Steele, Lea, Flood 2014): a 64-bit generator with a 64-bit
/// state, good enough for shuffles and cheap to split into streams.
#[derive(Clone, Debug)]
pub(crate) struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// The stream for `(seed, purpose, index)`: distinct tuples give
    /// unrelated streams.
    pub(crate) fn stream(seed: u64, purpose: u64, index: u64) -> Self {
        let mut mix = Self { state: seed };
        let a = mix.next_u64();
        let mut mix = Self {
            state: a ^ purpose.wrapping_mul(0xD1B5_4A32_D192_ED03),
        };
        let b = mix.next_u64();
        let mut mix = Self {
            state: b ^ index.wrapping_mul(0xAEF1_7502_108E_F2D9),
        };
        Self { state: mix.next_u64() }
    }

    pub(crate) fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..bound` (`bound > 0`), unbiased (Lemire's
    /// multiply-and-reject).
    pub(crate) fn below(&mut self, bound: u64) -> u64 {
        debug_assert!(bound > 0);
        let threshold = bound.wrapping_neg() % bound;
        loop {
            let m = u128::from(self.next_u64()) * u128::from(bound);
            // Truncation keeps the low 64 bits on purpose.
            #[allow(clippy::cast_possible_truncation)]
            let low = m as u64;
            if low >= threshold {
                return (m >> 64) as u64;
            }
        }
    }

    /// A uniformly random permutation of `0..n` (Fisher-Yates).
    pub(crate) fn permutation(&mut self, n: usize) -> Vec<u32> {
        let mut out: Vec<u32> = (0..n as u32).collect();
        for i in (1..n).rev() {
            let j = self.below(i as u64 + 1) as usize;
            out.swap(i, j);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permutation_is_a_permutation_and_seeded() {
        let a = SplitMix64::stream(7, 1, 2).permutation(1000);
        let b = SplitMix64::stream(7, 1, 2).permutation(1000);
        let c = SplitMix64::stream(7, 1, 3).permutation(1000);
        assert_eq!(a, b);
        assert_ne!(a, c);
        let mut sorted = a.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..1000).collect::<Vec<u32>>());
    }

    #[test]
    fn below_is_roughly_uniform() {
        let mut rng = SplitMix64::stream(1, 0, 0);
        let mut counts = [0usize; 3];
        for _ in 0..30_000 {
            counts[rng.below(3) as usize] += 1;
        }
        for c in counts {
            assert!((9_500..10_500).contains(&c), "{counts:?}");
        }
    }
}

//! numpy-compatible seeding: `SeedSequence` and the `PCG64` bit generator,
//! with the few `numpy.random.Generator` methods the environments draw from.
//!
//! gymnasium seeds every environment with
//! `Generator(PCG64(SeedSequence(seed)))`; [`Pcg64::from_seed`] reproduces that
//! generator bit for bit, so `reset(seed=s)` gives gymnasium's start state.
//! The generator's full state (including numpy's buffered 32-bit half word) is
//! readable and writable, which lets the Python bindings expose it as a real
//! `numpy.random.Generator` (`env.np_random`).

use serde::{Deserialize, Serialize};

const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
const XSHIFT: u32 = 16;
const POOL_SIZE: usize = 4;

/// PCG64's 128-bit LCG multiplier (`PCG_DEFAULT_MULTIPLIER_128`).
const PCG_MULT: u128 = 0x2360_ed05_1fc6_5da4_4385_df64_9fcc_f645;

/// A non-negative integer seed of any size, as numpy's `SeedSequence` takes
/// it: little-endian 32-bit words, without high zero words (zero is `[0]`).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Seed {
    words: Vec<u32>,
}

impl Seed {
    /// A seed from little-endian 32-bit words (high zero words are dropped).
    pub fn from_words(mut words: Vec<u32>) -> Self {
        while words.len() > 1 && words.last() == Some(&0) {
            words.pop();
        }
        if words.is_empty() {
            words.push(0);
        }
        Self { words }
    }

    /// The little-endian 32-bit words.
    pub fn words(&self) -> &[u32] {
        &self.words
    }

    /// `self + k`, as Python's `seed + i` in `SyncVectorEnv.reset`.
    pub fn plus(&self, k: u64) -> Self {
        let mut words = self.words.clone();
        let mut carry = u128::from(k);
        let mut i = 0;
        while carry > 0 {
            if i == words.len() {
                words.push(0);
            }
            let v = u128::from(words[i]) + (carry & 0xffff_ffff);
            words[i] = v as u32;
            carry = (carry >> 32) + (v >> 32);
            i += 1;
        }
        Self::from_words(words)
    }
}

impl From<u64> for Seed {
    fn from(v: u64) -> Self {
        Self::from_words(int_to_words(u128::from(v)))
    }
}

impl From<u128> for Seed {
    fn from(v: u128) -> Self {
        Self::from_words(int_to_words(v))
    }
}

/// numpy's `SeedSequence`: turns entropy (and an optional spawn key) into a
/// well-mixed pool of four 32-bit words.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SeedSequence {
    pool: [u32; POOL_SIZE],
}

fn hashmix(value: u32, hash_const: &mut u32) -> u32 {
    let mut v = value ^ *hash_const;
    *hash_const = hash_const.wrapping_mul(MULT_A);
    v = v.wrapping_mul(*hash_const);
    v ^ (v >> XSHIFT)
}

fn mix(x: u32, y: u32) -> u32 {
    let r = MIX_MULT_L.wrapping_mul(x).wrapping_sub(MIX_MULT_R.wrapping_mul(y));
    r ^ (r >> XSHIFT)
}

/// Splits a non-negative integer into little-endian 32-bit words, as numpy's
/// `_int_to_uint32_array` does (zero becomes `[0]`).
fn int_to_words(mut n: u128) -> Vec<u32> {
    if n == 0 {
        return vec![0];
    }
    let mut words = Vec::with_capacity(4);
    while n > 0 {
        words.push(n as u32);
        n >>= 32;
    }
    words
}

impl SeedSequence {
    /// `SeedSequence(entropy)` for an integer entropy.
    pub fn new(entropy: u128) -> Self {
        Self::with_spawn_key(entropy, &[])
    }

    /// `SeedSequence(entropy, spawn_key=spawn_key)`.
    pub fn with_spawn_key(entropy: u128, spawn_key: &[u128]) -> Self {
        Self::from_seed(&Seed::from(entropy), spawn_key)
    }

    /// `SeedSequence(seed, spawn_key=spawn_key)` for a seed of any size.
    pub fn from_seed(seed: &Seed, spawn_key: &[u128]) -> Self {
        let mut words = seed.words().to_vec();
        if !spawn_key.is_empty() {
            if words.len() < POOL_SIZE {
                words.resize(POOL_SIZE, 0);
            }
            for &k in spawn_key {
                words.extend(int_to_words(k));
            }
        }
        Self::from_entropy_words(&words)
    }

    /// A sequence over already-assembled 32-bit entropy words.
    pub fn from_entropy_words(entropy: &[u32]) -> Self {
        let mut pool = [0u32; POOL_SIZE];
        let mut hash_const = INIT_A;
        for (i, slot) in pool.iter_mut().enumerate() {
            let v = entropy.get(i).copied().unwrap_or(0);
            *slot = hashmix(v, &mut hash_const);
        }
        for src in 0..POOL_SIZE {
            for dst in 0..POOL_SIZE {
                if src != dst {
                    let h = hashmix(pool[src], &mut hash_const);
                    pool[dst] = mix(pool[dst], h);
                }
            }
        }
        for &e in entropy.iter().skip(POOL_SIZE) {
            for slot in pool.iter_mut() {
                let h = hashmix(e, &mut hash_const);
                *slot = mix(*slot, h);
            }
        }
        Self { pool }
    }

    /// `generate_state(n, np.uint32)`.
    pub fn generate_state_u32(&self, n: usize) -> Vec<u32> {
        let mut hash_const = INIT_B;
        (0..n)
            .map(|i| {
                let mut v = self.pool[i % POOL_SIZE] ^ hash_const;
                hash_const = hash_const.wrapping_mul(MULT_B);
                v = v.wrapping_mul(hash_const);
                v ^ (v >> XSHIFT)
            })
            .collect()
    }

    /// `generate_state(n, np.uint64)`: pairs of u32 words, little-endian.
    pub fn generate_state_u64(&self, n: usize) -> Vec<u64> {
        self.generate_state_u32(2 * n)
            .chunks_exact(2)
            .map(|w| u64::from(w[0]) | (u64::from(w[1]) << 32))
            .collect()
    }
}

/// The complete state of a [`Pcg64`], laid out as numpy's
/// `PCG64().state` dictionary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Pcg64State {
    /// The 128-bit LCG state.
    #[serde(with = "u128_string")]
    pub state: u128,
    /// The 128-bit LCG increment (always odd).
    #[serde(with = "u128_string")]
    pub inc: u128,
    /// Whether a buffered upper half word is pending (`has_uint32`).
    pub has_uint32: bool,
    /// The buffered half word (`uinteger`).
    pub uinteger: u32,
}

/// 128-bit integers as decimal strings: JSON numbers (and `serde_json::Value`)
/// cannot hold them.
mod u128_string {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &u128, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(v)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u128, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// numpy's `PCG64` bit generator with the `Generator` methods used here.
///
/// The output function is XSL-RR on the state *after* advancing, exactly as
/// numpy's `pcg64_next64`; `next_u32` keeps numpy's buffered half word.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Pcg64 {
    s: Pcg64State,
}

impl Pcg64 {
    /// `Generator(PCG64(SeedSequence(seed)))`, gymnasium's `seeding.np_random(seed)`.
    pub fn from_seed(seed: u64) -> Self {
        Self::from_seed_sequence(&SeedSequence::new(u128::from(seed)))
    }

    /// [`Pcg64::from_seed`] for a seed of any size.
    pub fn from_big_seed(seed: &Seed) -> Self {
        Self::from_seed_sequence(&SeedSequence::from_seed(seed, &[]))
    }

    /// A generator seeded from operating-system entropy, as
    /// `np_random(None)` does (128 bits, like numpy's `SeedSequence()`).
    pub fn from_os_entropy() -> Self {
        Self::from_seed_sequence(&SeedSequence::new(rand::random::<u128>()))
    }

    /// `PCG64(seed_seq)`.
    pub fn from_seed_sequence(seq: &SeedSequence) -> Self {
        let v = seq.generate_state_u64(4);
        let initstate = (u128::from(v[0]) << 64) | u128::from(v[1]);
        let initseq = (u128::from(v[2]) << 64) | u128::from(v[3]);
        let mut s = Pcg64State {
            state: 0,
            inc: (initseq << 1) | 1,
            has_uint32: false,
            uinteger: 0,
        };
        s.state = s.state.wrapping_mul(PCG_MULT).wrapping_add(s.inc);
        s.state = s.state.wrapping_add(initstate);
        s.state = s.state.wrapping_mul(PCG_MULT).wrapping_add(s.inc);
        Self { s }
    }

    /// The full state, as numpy reports it.
    pub fn state(&self) -> Pcg64State {
        self.s
    }

    /// Replaces the full state (numpy's `bit_generator.state = ...`).
    /// The increment is forced odd, as PCG requires.
    pub fn set_state(&mut self, state: Pcg64State) {
        self.s = state;
        self.s.inc |= 1;
    }

    /// The next 64 random bits (`next_uint64`).
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        s.state = s.state.wrapping_mul(PCG_MULT).wrapping_add(s.inc);
        let hi = (s.state >> 64) as u64;
        let lo = s.state as u64;
        (hi ^ lo).rotate_right((s.state >> 122) as u32)
    }

    /// The next 32 random bits (`next_uint32`): the low half of a fresh
    /// 64-bit draw, then its buffered high half.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        if self.s.has_uint32 {
            self.s.has_uint32 = false;
            return self.s.uinteger;
        }
        let next = self.next_u64();
        self.s.has_uint32 = true;
        self.s.uinteger = (next >> 32) as u32;
        next as u32
    }

    /// `Generator.random()`: a double in [0, 1) from the top 53 bits.
    #[inline]
    pub fn random(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    /// `Generator.uniform(low, high)`: `low + (high - low) * random()`.
    #[inline]
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        let range = high - low;
        low + range * self.random()
    }

    /// `Generator.integers(low, high)` (high exclusive, int64 dtype), with
    /// numpy's bounded Lemire sampler on 32 or 64 bits.
    ///
    /// Returns `low` when the range is empty or inverted: callers validate.
    pub fn integers(&mut self, low: i64, high: i64) -> i64 {
        if high <= low {
            return low;
        }
        let rng = (high as i128 - low as i128 - 1) as u64;
        let off = if rng == 0 {
            0
        } else if rng <= u64::from(u32::MAX) {
            if rng == u64::from(u32::MAX) {
                u64::from(self.next_u32())
            } else {
                u64::from(self.bounded_lemire_u32(rng as u32))
            }
        } else if rng == u64::MAX {
            self.next_u64()
        } else {
            self.bounded_lemire_u64(rng)
        };
        (low as i128 + off as i128) as i64
    }

    fn bounded_lemire_u32(&mut self, rng: u32) -> u32 {
        let rng_excl = rng.wrapping_add(1);
        let mut m = u64::from(self.next_u32()) * u64::from(rng_excl);
        let mut leftover = m as u32;
        if leftover < rng_excl {
            let threshold = (u32::MAX - rng) % rng_excl;
            while leftover < threshold {
                m = u64::from(self.next_u32()) * u64::from(rng_excl);
                leftover = m as u32;
            }
        }
        (m >> 32) as u32
    }

    fn bounded_lemire_u64(&mut self, rng: u64) -> u64 {
        let rng_excl = rng.wrapping_add(1);
        let mut m = u128::from(self.next_u64()) * u128::from(rng_excl);
        let mut leftover = m as u64;
        if leftover < rng_excl {
            let threshold = (u64::MAX - rng) % rng_excl;
            while leftover < threshold {
                m = u128::from(self.next_u64()) * u128::from(rng_excl);
                leftover = m as u64;
            }
        }
        (m >> 64) as u64
    }

    /// A standard normal draw by the Box-Muller transform on two `random()`
    /// draws. This is *not* numpy's ziggurat: it is used only for noise that
    /// has no gymnasium counterpart (the spurious dims), where reproducibility
    /// matters and bit-parity with numpy does not.
    #[inline]
    pub fn standard_normal(&mut self) -> f64 {
        // 1 - random() lies in (0, 1], so the log is finite.
        let u1 = 1.0 - self.random();
        let u2 = self.random();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Reference values printed by numpy 2.x:
    // np.random.SeedSequence(42).generate_state(4)
    #[test]
    fn seed_sequence_matches_numpy() {
        let words = SeedSequence::new(42).generate_state_u32(4);
        assert_eq!(words, vec![3_444_837_047, 2_669_555_309, 2_046_530_742, 3_581_440_988]);
    }

    // np.random.PCG64(42).random_raw() == 14276969152011380360, a seeding
    // check value of docs/guarantees.md.
    #[test]
    fn pcg64_first_output_matches_numpy() {
        let mut g = Pcg64::from_seed(42);
        assert_eq!(g.next_u64(), 14_276_969_152_011_380_360);
    }

    // The seeding check value of docs/guarantees.md: CartPole's
    // reset(seed=42), four uniform(-0.05, 0.05) draws.
    #[test]
    fn uniform_reproduces_cartpole_reset() {
        let mut g = Pcg64::from_seed(42);
        let s: Vec<f64> = (0..4).map(|_| g.uniform(-0.05, 0.05)).collect();
        assert_eq!(
            s,
            vec![
                0.027395604855596334,
                -0.006112156024794771,
                0.03585979199113824,
                0.019736802905936393
            ]
        );
    }

    #[test]
    fn big_seeds_match_numpy_and_add_with_carry() {
        // np.random.SeedSequence(2**64 + 5).generate_state(2) and the
        // u64 path agree on seeds below 2**64.
        let s = Seed::from_words(vec![5, 0, 1, 0]);
        assert_eq!(s.words(), &[5, 0, 1]);
        assert_eq!(
            SeedSequence::from_seed(&s, &[]).generate_state_u32(4),
            vec![3_598_628_658, 1_002_794_727, 830_655_469, 2_018_478_785]
        );
        assert_eq!(SeedSequence::from_seed(&Seed::from(42u64), &[]), SeedSequence::new(42));
        assert_eq!(Seed::from(u64::MAX).plus(1), Seed::from(1u128 << 64));
        assert_eq!(Seed::from(7u64).plus(3), Seed::from(10u64));
        assert_eq!(Seed::from_words(vec![]), Seed::from(0u64));
        assert_eq!(
            SeedSequence::from_seed(&Seed::from(5u64), &[7]),
            SeedSequence::with_spawn_key(5, &[7])
        );
    }

    #[test]
    fn next_u32_buffers_the_high_half() {
        let mut a = Pcg64::from_seed(7);
        let mut b = a.clone();
        let full = a.next_u64();
        assert_eq!(b.next_u32(), full as u32);
        assert_eq!(b.next_u32(), (full >> 32) as u32);
        assert_eq!(b.next_u64(), a.next_u64());
    }

    #[test]
    fn matches_rand_pcg_lcg128xsl64() {
        use rand::Rng;
        let seq = SeedSequence::new(12345);
        let v = seq.generate_state_u64(4);
        let initstate = (u128::from(v[0]) << 64) | u128::from(v[1]);
        let initseq = (u128::from(v[2]) << 64) | u128::from(v[3]);
        let mut reference = rand_pcg::Lcg128Xsl64::new(initstate, initseq);
        let mut ours = Pcg64::from_seed_sequence(&seq);
        for _ in 0..1000 {
            assert_eq!(ours.next_u64(), reference.next_u64());
        }
    }

    #[test]
    fn state_round_trips_through_json_value() {
        let mut g = Pcg64::from_seed(8);
        g.next_u32();
        let v = serde_json::to_value(g.state()).unwrap();
        let back: Pcg64State = serde_json::from_value(v).unwrap();
        assert_eq!(back, g.state());
    }

    #[test]
    fn state_round_trips() {
        let mut g = Pcg64::from_seed(3);
        g.next_u32();
        let st = g.state();
        let mut h = Pcg64::from_seed(99);
        h.set_state(st);
        for _ in 0..10 {
            assert_eq!(g.next_u32(), h.next_u32());
        }
    }

    #[test]
    fn integers_stay_in_range() {
        let mut g = Pcg64::from_seed(1);
        for _ in 0..10_000 {
            let v = g.integers(-9999, 9999);
            assert!((-9999..9999).contains(&v));
        }
        assert_eq!(g.integers(5, 5), 5);
        let big = g.integers(i64::MIN, i64::MAX);
        assert!(big < i64::MAX);
    }

    #[test]
    fn standard_normal_has_unit_moments() {
        let mut g = Pcg64::from_seed(5);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| g.standard_normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.01, "var {var}");
    }
}

#[cfg(test)]
mod numpy_recorded {
    use super::*;

    // Recorded with numpy 2.x:
    // g = Generator(PCG64(SeedSequence(11)))
    // [g.integers(0, 2) for 5], [g.integers(-9999, 9999) for 3], g.integers(0, 2**40), g.random()
    #[test]
    fn integers_match_numpy() {
        let mut g = Pcg64::from_seed(11);
        let a: Vec<i64> = (0..5).map(|_| g.integers(0, 2)).collect();
        assert_eq!(a, vec![0, 0, 1, 0, 1]);
        let b: Vec<i64> = (0..3).map(|_| g.integers(-9999, 9999)).collect();
        assert_eq!(b, vec![2029, 4243, -9426]);
        assert_eq!(g.integers(0, 1 << 40), 162646450044);
        assert_eq!(g.random(), 0.9282110229603695);
    }

    // SeedSequence(5, spawn_key=(7,)).generate_state(4)
    #[test]
    fn spawn_key_matches_numpy() {
        assert_eq!(
            SeedSequence::with_spawn_key(5, &[7]).generate_state_u32(4),
            vec![4037575360, 475697274, 2445172038, 1042379297]
        );
    }
}

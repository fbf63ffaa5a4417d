//! `Box` and `Discrete` spaces, as gymnasium defines them.

use serde::{Deserialize, Serialize};

use crate::seeding::Pcg64;

/// A box in R^n with float32 bounds (gymnasium's `Box(low, high, dtype=float32)`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoxSpace {
    /// Lower bounds, one per element (may be `-inf`).
    pub low: Vec<f32>,
    /// Upper bounds, one per element (may be `inf`).
    pub high: Vec<f32>,
    /// The shape; its product equals `low.len()`.
    pub shape: Vec<usize>,
}

impl BoxSpace {
    /// A one-dimensional box. `low` and `high` must have the same length.
    pub fn new(low: Vec<f32>, high: Vec<f32>) -> Self {
        debug_assert_eq!(low.len(), high.len());
        let shape = vec![low.len()];
        Self { low, high, shape }
    }

    /// Number of elements.
    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// `x in space`: the right length and every element within the bounds
    /// (NaN is never contained).
    pub fn contains(&self, x: &[f32]) -> bool {
        x.len() == self.low.len()
            && x.iter()
                .zip(self.low.iter().zip(&self.high))
                .all(|(v, (lo, hi))| *v >= *lo && *v <= *hi)
    }

    /// Draws a sample into `out` like gymnasium's `Box.sample`: bounded
    /// elements are `uniform(low, high)` (bit-identical to numpy when every
    /// element is bounded); unbounded ones use standard normal or shifted
    /// exponential draws from [`Pcg64`]'s own transforms, not numpy's ziggurat.
    pub fn sample_into(&self, rng: &mut Pcg64, out: &mut [f32]) {
        let n = self.dim().min(out.len());
        // gymnasium draws unbounded, then lower-bounded, then upper-bounded,
        // then bounded elements; keep that order.
        let kind = |i: usize| -> u8 {
            match (self.low[i].is_finite(), self.high[i].is_finite()) {
                (false, false) => 0,
                (true, false) => 1,
                (false, true) => 2,
                (true, true) => 3,
            }
        };
        for pass in 0..4u8 {
            for (i, o) in out.iter_mut().enumerate().take(n) {
                if kind(i) != pass {
                    continue;
                }
                let v = match pass {
                    0 => rng.standard_normal(),
                    1 => f64::from(self.low[i]) - (1.0 - rng.random()).ln(),
                    2 => f64::from(self.high[i]) + (1.0 - rng.random()).ln(),
                    _ => rng.uniform(f64::from(self.low[i]), f64::from(self.high[i])),
                };
                *o = v as f32;
            }
        }
    }

    /// A sample as a new vector.
    pub fn sample(&self, rng: &mut Pcg64) -> Vec<f32> {
        let mut out = vec![0.0; self.dim()];
        self.sample_into(rng, &mut out);
        out
    }
}

/// A finite set `{start, ..., start + n - 1}` (gymnasium's `Discrete(n, start)`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Discrete {
    /// Number of elements.
    pub n: i64,
    /// The smallest element.
    pub start: i64,
}

impl Discrete {
    /// `Discrete(n)` starting at 0.
    pub fn new(n: i64) -> Self {
        Self { n, start: 0 }
    }

    /// `a in space`.
    pub fn contains(&self, a: i64) -> bool {
        a >= self.start && a - self.start < self.n
    }

    /// `start + np_random.integers(n)`, bit-identical to gymnasium.
    pub fn sample(&self, rng: &mut Pcg64) -> i64 {
        self.start + rng.integers(0, self.n)
    }
}

/// An action space: discrete or a box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Space {
    /// `Discrete(n, start)`.
    Discrete(Discrete),
    /// `Box(low, high)`.
    Box(BoxSpace),
}

impl std::fmt::Display for BoxSpace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Box({:?}, {:?}, {:?}, float32)", self.low, self.high, self.shape)
    }
}

impl std::fmt::Display for Discrete {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.start == 0 {
            write!(f, "Discrete({})", self.n)
        } else {
            write!(f, "Discrete({}, start={})", self.n, self.start)
        }
    }
}

impl std::fmt::Display for Space {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Space::Discrete(d) => d.fmt(f),
            Space::Box(b) => b.fmt(f),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn discrete_contains_and_samples() {
        let d = Discrete { n: 3, start: -1 };
        assert!(d.contains(-1) && d.contains(1));
        assert!(!d.contains(2) && !d.contains(-2));
        let mut rng = Pcg64::from_seed(0);
        for _ in 0..100 {
            assert!(d.contains(d.sample(&mut rng)));
        }
    }

    #[test]
    fn box_rejects_nan_and_wrong_length() {
        let b = BoxSpace::new(vec![-1.0, f32::NEG_INFINITY], vec![1.0, f32::INFINITY]);
        assert!(b.contains(&[0.5, 1e30]));
        assert!(!b.contains(&[f32::NAN, 0.0]));
        assert!(!b.contains(&[0.0]));
        assert!(!b.contains(&[1.5, 0.0]));
        let mut rng = Pcg64::from_seed(0);
        for _ in 0..100 {
            assert!(b.contains(&b.sample(&mut rng)));
        }
    }
}

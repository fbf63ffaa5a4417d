//! The terrain of a LunarLander episode: gymnasium's 11 chunks from 12
//! height draws, smoothed, with the flat helipad between the flags.

use serde::{Deserialize, Serialize};

use super::{CHUNKS, H, W};

/// The terrain of an episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Terrain {
    /// x of the chunk boundaries (m).
    pub chunk_x: [f64; CHUNKS],
    /// Smoothed heights at the chunk boundaries (m).
    pub smooth_y: [f64; CHUNKS],
    /// Left flag (m).
    pub helipad_x1: f64,
    /// Right flag (m).
    pub helipad_x2: f64,
    /// Helipad height (m).
    pub helipad_y: f64,
}

impl Terrain {
    /// gymnasium's terrain from its 12 height draws.
    pub fn from_heights(mut height: [f64; CHUNKS + 1]) -> Self {
        let mut chunk_x = [0.0; CHUNKS];
        for (i, x) in chunk_x.iter_mut().enumerate() {
            *x = W / (CHUNKS - 1) as f64 * i as f64;
        }
        let helipad_y = H / 4.0;
        for h in &mut height[CHUNKS / 2 - 2..=CHUNKS / 2 + 2] {
            *h = helipad_y;
        }
        let mut smooth_y = [0.0; CHUNKS];
        for (i, y) in smooth_y.iter_mut().enumerate() {
            // Python's height[-1] is height[CHUNKS].
            let prev = if i == 0 { height[CHUNKS] } else { height[i - 1] };
            *y = 0.33 * (prev + height[i] + height[i + 1]);
        }
        Self {
            chunk_x,
            smooth_y,
            helipad_x1: chunk_x[CHUNKS / 2 - 1],
            helipad_x2: chunk_x[CHUNKS / 2 + 1],
            helipad_y,
        }
    }

    /// Terrain height at `x` (linear between chunk boundaries), for tests and
    /// diagnostics.
    pub fn height_at(&self, x: f64) -> f64 {
        let last = CHUNKS - 1;
        if x <= self.chunk_x[0] {
            return self.smooth_y[0];
        }
        for i in 0..last {
            let (x0, x1) = (self.chunk_x[i], self.chunk_x[i + 1]);
            if x <= x1 {
                let t = (x - x0) / (x1 - x0);
                return self.smooth_y[i] + t * (self.smooth_y[i + 1] - self.smooth_y[i]);
            }
        }
        self.smooth_y[last]
    }

    /// The steepest |slope| of the terrain line: a point `c` above the line
    /// is at least `c / sqrt(1 + slope^2)` from it.
    pub fn steepest_slope(&self) -> f64 {
        (0..CHUNKS - 1)
            .map(|i| ((self.smooth_y[i + 1] - self.smooth_y[i]) / (self.chunk_x[i + 1] - self.chunk_x[i])).abs())
            .fold(0.0, f64::max)
    }
}

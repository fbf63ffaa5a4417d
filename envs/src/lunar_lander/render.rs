//! LunarLander frames (600x400), the scene of gymnasium's `render()` in
//! `rgb_array` mode: a black sky above the terrain line on a white moon, the
//! lander and legs filled (128, 102, 230) with a (77, 77, 128) outline, and
//! two white flag poles with (204, 204, 0) flags on top of everything. The
//! engine particles gymnasium simulates are drawn as flames at the impulse
//! points of the last step.

use rapier2d::prelude::*;

use super::{Episode, LANDER_POLY, LEG_H, LEG_W, SCALE, VIEWPORT_H, VIEWPORT_W};
use crate::error::EnvError;
use crate::render::{Canvas, RgbImage};

const SKY: [u8; 3] = [0, 0, 0];
const MOON: [u8; 3] = [255, 255, 255];
const BODY: [u8; 3] = [128, 102, 230];
const OUTLINE: [u8; 3] = [77, 77, 128];
const FLAG: [u8; 3] = [204, 204, 0];
const POLE: [u8; 3] = [255, 255, 255];

/// Vertices of a body's polygon (local metres) in pixels.
fn to_pixels(pose: &Pose, local: &[(f64, f64)]) -> Vec<(f32, f32)> {
    let (s, c) = (f64::from(pose.rotation.angle())).sin_cos();
    let (tx, ty) = (f64::from(pose.translation.x), f64::from(pose.translation.y));
    local
        .iter()
        .map(|&(x, y)| {
            let wx = tx + c * x - s * y;
            let wy = ty + s * x + c * y;
            ((wx * SCALE) as f32, (wy * SCALE) as f32)
        })
        .collect()
}

fn polygon(canvas: &mut Canvas, pts: &[(f32, f32)], fill: [u8; 3], outline: [u8; 3]) {
    canvas.fill_polygon(pts, fill);
    for (&a, &b) in pts.iter().zip(pts.iter().cycle().skip(1)) {
        canvas.line(a, b, 1.0, outline);
    }
}

/// gymnasium's particle colour for a particle of remaining life `ttl`.
fn particle_color(ttl: f64) -> [u8; 3] {
    let r = (0.2f64.max(0.15 + ttl) * 255.0) as u8;
    let g = (0.2f64.max(0.5 * ttl) * 255.0) as u8;
    [r, g, g]
}

pub(super) fn render(e: &Episode) -> Result<RgbImage, EnvError> {
    let mut canvas = Canvas::new(VIEWPORT_W, VIEWPORT_H, MOON).map_err(|err| EnvError::Render(err.to_string()))?;
    let t = &e.terrain;
    let top = f64::from(VIEWPORT_H) as f32;
    for i in 0..t.chunk_x.len() - 1 {
        let (x1, y1) = ((t.chunk_x[i] * SCALE) as f32, (t.smooth_y[i] * SCALE) as f32);
        let (x2, y2) = ((t.chunk_x[i + 1] * SCALE) as f32, (t.smooth_y[i + 1] * SCALE) as f32);
        polygon(&mut canvas, &[(x1, y1), (x2, y2), (x2, top), (x1, top)], SKY, SKY);
    }

    // Flames: a freshly emitted particle (life = power, less the 0.15 decay
    // of the render call) and a fading trail behind it along the exhaust.
    let w = &e.world;
    if let Some(lander) = w.bodies.get(w.lander) {
        let c = lander.translation();
        for f in e.flames.iter().flatten() {
            let (dx, dy) = (f.x - f64::from(c.x), f.y - f64::from(c.y));
            let norm = (dx * dx + dy * dy).sqrt().max(1e-9);
            for k in 0..4 {
                let ttl = f.power - 0.15 * f64::from(k + 1);
                let d = 4.0 * f64::from(k) / SCALE;
                let (x, y) = (f.x + dx / norm * d, f.y + dy / norm * d);
                canvas.fill_circle((x * SCALE) as f32, (y * SCALE) as f32, 2.0, particle_color(ttl));
            }
        }
    }

    let lander_poly: Vec<(f64, f64)> = LANDER_POLY.iter().map(|&(x, y)| (x / SCALE, y / SCALE)).collect();
    let (hw, hh) = (LEG_W / SCALE, LEG_H / SCALE);
    let leg_poly = [(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)];
    if let Some(b) = w.bodies.get(w.lander) {
        polygon(&mut canvas, &to_pixels(b.position(), &lander_poly), BODY, OUTLINE);
    }
    for h in w.legs {
        if let Some(b) = w.bodies.get(h) {
            polygon(&mut canvas, &to_pixels(b.position(), &leg_poly), BODY, OUTLINE);
        }
    }

    for x in [t.helipad_x1, t.helipad_x2] {
        let x = (x * SCALE) as f32;
        let flagy1 = (t.helipad_y * SCALE) as f32;
        let flagy2 = flagy1 + 50.0;
        canvas.line((x, flagy1), (x, flagy2), 1.0, POLE);
        polygon(
            &mut canvas,
            &[(x, flagy2), (x, flagy2 - 10.0), (x + 25.0, flagy2 - 5.0)],
            FLAG,
            FLAG,
        );
    }
    Ok(canvas.finish())
}

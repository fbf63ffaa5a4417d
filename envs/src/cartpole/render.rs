//! CartPole-v1 frames (600x400), the scene of gymnasium's
//! `CartPoleEnv.render()` in `rgb_array` mode, drawn with the pygame-like
//! primitives of [`crate::render`].

use super::{HALF_LENGTH, X_THRESHOLD};
use crate::render::{BACKGROUND_COLOR, Canvas, RgbImage, gfx_circle, gfx_polygon, pixel_centre, rotate_rad};

/// Width of a CartPole-v1 frame in pixels (`CartPoleEnv.screen_width`).
pub const SCREEN_WIDTH: u32 = 600;
/// Height of a CartPole-v1 frame in pixels (`CartPoleEnv.screen_height`).
pub const SCREEN_HEIGHT: u32 = 400;
/// Horizontal pixels per metre (`600 / 4.8 = 125`): the visible world is
/// twice [`X_THRESHOLD`] wide.
pub const SCALE: f64 = SCREEN_WIDTH as f64 / (2.0 * X_THRESHOLD);
/// Width of the drawn pole in pixels.
pub const POLE_WIDTH: f64 = 10.0;
/// Width of the drawn cart in pixels.
pub const CART_WIDTH: f64 = 50.0;
/// Height of the drawn cart in pixels.
pub const CART_HEIGHT: f64 = 30.0;
/// Height (y-up, in pixels) of the cart's centre and of the track line.
pub const CART_Y: f64 = 100.0;
/// Colour of the cart and of the track line.
pub const CART_COLOR: [u8; 3] = [0, 0, 0];
/// Colour of the pole.
pub const POLE_COLOR: [u8; 3] = [202, 152, 101];
/// Colour of the axle disc at the pole's pivot.
pub const AXLE_COLOR: [u8; 3] = [129, 132, 203];

/// CartPole-v1 frame (600x400) for state [x, x_dot, theta, theta_dot].
///
/// Same scene as gymnasium's `CartPoleEnv.render()` in `rgb_array` mode: a
/// black 50x30 px cart centred 100 px above the bottom edge at
/// `x * 125 + 300` px, a 10 px wide pole of colour (202, 152, 101) pivoting
/// 7.5 px above the cart's centre and leaning right for positive `theta`, a
/// (129, 132, 203) axle disc, and a black track line through the cart's
/// centre, all on white.
pub fn render_cartpole(state: &[f64; 4]) -> RgbImage {
    render_cartpole_scene(state, X_THRESHOLD, HALF_LENGTH)
}

/// [`render_cartpole`] with gymnasium's `x_threshold` and `length`
/// attributes as they stand (the visible world is `2 * x_threshold` wide,
/// the pole `2 * length` long), as its `render` reads them.
pub fn render_cartpole_scene(state: &[f64; 4], x_threshold: f64, length: f64) -> RgbImage {
    let (width, height) = (SCREEN_WIDTH, SCREEN_HEIGHT);
    let scale = f64::from(width) / (x_threshold * 2.0);
    let Ok(mut canvas) = Canvas::new(width, height, BACKGROUND_COLOR) else {
        return RgbImage::new(width, height, BACKGROUND_COLOR);
    };
    let x = state[0];
    let theta = state[2];

    let pole_len = scale * (2.0 * length);
    let axle_offset = CART_HEIGHT / 4.0;
    let cart_x = x * scale + f64::from(width) / 2.0;
    let cart_y = CART_Y;

    let (l, r) = (-CART_WIDTH / 2.0, CART_WIDTH / 2.0);
    let (t, b) = (CART_HEIGHT / 2.0, -CART_HEIGHT / 2.0);
    let cart = [(l, b), (l, t), (r, t), (r, b)].map(|(px, py)| (px + cart_x, py + cart_y));
    gfx_polygon(&mut canvas, &cart, CART_COLOR);

    let half = POLE_WIDTH / 2.0;
    let (l, r, t, b) = (-half, half, pole_len - half, -half);
    let pole = [(l, b), (l, t), (r, t), (r, b)].map(|corner| {
        let (px, py) = rotate_rad(corner, -theta);
        (px + cart_x, py + cart_y + axle_offset)
    });
    gfx_polygon(&mut canvas, &pole, POLE_COLOR);

    gfx_circle(&mut canvas, cart_x, cart_y + axle_offset, half, AXLE_COLOR);

    // gfxdraw.hline(surf, 0, screen_width, carty): both ends inclusive.
    let (x0, y0) = pixel_centre(0.0, cart_y);
    let (x1, _) = pixel_centre(f64::from(width), cart_y);
    canvas.line((x0, y0), (x1, y0), 1.0, CART_COLOR);

    canvas.finish()
}

//! Acrobot-v1 frames (500x500), the scene of gymnasium's
//! `AcrobotEnv.render()` in `rgb_array` mode, drawn with the pygame-like
//! primitives of [`crate::render`].

use super::{LINK_LENGTH_1, LINK_LENGTH_2};
use crate::render::{BACKGROUND_COLOR, Canvas, RgbImage, gfx_circle, gfx_polygon, pixel_centre, rotate_rad};

/// Side of the (square) Acrobot-v1 frame in pixels (`AcrobotEnv.SCREEN_DIM`).
pub const SCREEN_DIM: u32 = 500;
/// Colour of the links.
pub const LINK_COLOR: [u8; 3] = [0, 204, 204];
/// Colour of the joints.
pub const JOINT_COLOR: [u8; 3] = [204, 204, 0];
/// Colour of the target line.
pub const TARGET_COLOR: [u8; 3] = [0, 0, 0];

/// Acrobot-v1 frame (500x500) for state [theta1, theta2, dtheta1, dtheta2].
///
/// Same scene as gymnasium's `AcrobotEnv.render()` in `rgb_array` mode: the
/// pivot at the image centre, both links (colour (0, 204, 204), 0.2 m wide)
/// hanging straight down at `theta1 = theta2 = 0`, a (204, 204, 0) joint
/// disc at the pivot and at the elbow, and a black target line one link
/// length above the pivot, all on white, at `500 / 4.4` px per metre.
pub fn render_acrobot(state: &[f64; 4]) -> RgbImage {
    render_acrobot_scene(state, LINK_LENGTH_1, LINK_LENGTH_2)
}

/// [`render_acrobot`] with gymnasium's `LINK_LENGTH_1` and `LINK_LENGTH_2`
/// attributes as they stand, as its `render` reads them (the scale is
/// `500 / (2 (l1 + l2 + 0.2))` px per metre; the target line keeps its
/// ±2.2 m ends and its height of one metre).
pub fn render_acrobot_scene(state: &[f64; 4], link_length_1: f64, link_length_2: f64) -> RgbImage {
    let dim = SCREEN_DIM;
    let Ok(mut canvas) = Canvas::new(dim, dim, BACKGROUND_COLOR) else {
        return RgbImage::new(dim, dim, BACKGROUND_COLOR);
    };
    let (theta1, theta2) = (state[0], state[1]);

    let bound = link_length_1 + link_length_2 + 0.2;
    let scale = f64::from(dim) / (bound * 2.0);
    let offset = f64::from(dim) / 2.0;

    // pygame.draw.line, width 1, both end points inclusive.
    let target_y = 1.0 * scale + offset;
    let a = pixel_centre(-2.2 * scale + offset, target_y);
    let b = pixel_centre(2.2 * scale + offset, target_y);
    canvas.line(a, b, 1.0, TARGET_COLOR);

    // Joint positions with x and y swapped, exactly as gymnasium builds them;
    // together with the final flip this makes the links hang down at 0.
    let elbow = (
        link_length_1 * theta1.sin() * scale,
        -link_length_1 * theta1.cos() * scale,
    );
    let joints = [(0.0, 0.0), elbow];
    let angles = [
        theta1 - std::f64::consts::FRAC_PI_2,
        theta1 + theta2 - std::f64::consts::FRAC_PI_2,
    ];
    let lengths = [link_length_1 * scale, link_length_2 * scale];

    for ((&(jx, jy), &angle), &len) in joints.iter().zip(&angles).zip(&lengths) {
        let (x, y) = (jx + offset, jy + offset);
        let (l, r, t, b) = (0.0, len, 0.1 * scale, -0.1 * scale);
        let link = [(l, b), (l, t), (r, t), (r, b)].map(|corner| {
            let (px, py) = rotate_rad(corner, angle);
            (px + x, py + y)
        });
        gfx_polygon(&mut canvas, &link, LINK_COLOR);
        gfx_circle(&mut canvas, x, y, 0.1 * scale, JOINT_COLOR);
    }

    canvas.finish()
}

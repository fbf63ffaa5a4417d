//! The drawing primitives of the gymnasium-lookalike `rgb_array` frames,
//! drawn with tiny-skia instead of pygame: [`RgbImage`] (with a PNG
//! encoder), [`Canvas`] and the pygame-like rasterizing helpers the scenes
//! use. Each task draws its own scene in its own module
//! ([`crate::cartpole::render`], [`crate::acrobot::render`],
//! `lunar_lander::render`); the scene functions and constants of CartPole
//! and Acrobot are also re-exported here under their `CARTPOLE_`/`ACROBOT_`
//! names.
//!
//! gymnasium (1.x) draws its classic-control scenes with `pygame.gfxdraw` on a
//! surface whose y axis points *down*, using coordinates written as if y
//! pointed *up*, and then flips the surface vertically. [`Canvas`] works in
//! exactly those y-up coordinates, so the scene code reads like
//! gymnasium's.
//!
//! To come out pixel-close to pygame, the scene functions also mimic pygame's
//! pixel conventions (the helpers below):
//!
//! * every vertex handed to `gfxdraw` is truncated to an integer pixel index
//!   and that index names a pixel *centre* (`i + 0.5` in continuous
//!   coordinates);
//! * `gfxdraw.filled_polygon` + `gfxdraw.aapolygon` fill the polygon and also
//!   paint a one-pixel wide outline on its edges, which is reproduced by a
//!   fill plus a one-pixel stroke along each edge;
//! * `gfxdraw.filled_circle(x, y, r)` lights every pixel whose centre lies
//!   within `r` of pixel `(x, y)`, i.e. a disc of radius `r + 0.5` around that
//!   pixel's centre;
//! * `pygame.math.Vector2.rotate_rad` snaps angles within `1e-6` of a
//!   multiple of 90 degrees to the exact rotation.
//!
//! Frames are `(height, width, 3)` row-major RGB, like gymnasium's.

use tiny_skia::{Color, FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Stroke, Transform};

/// Background colour of the CartPole and Acrobot scenes.
pub const BACKGROUND_COLOR: [u8; 3] = [255, 255, 255];

// The scenes and their constants, defined in the tasks' modules, under
// prefixed names (`CARTPOLE_X_THRESHOLD` is `cartpole::X_THRESHOLD`).
pub use crate::acrobot::render::{
    JOINT_COLOR as ACROBOT_JOINT_COLOR, LINK_COLOR as ACROBOT_LINK_COLOR, SCREEN_DIM as ACROBOT_SCREEN_DIM,
    TARGET_COLOR as ACROBOT_TARGET_COLOR, render_acrobot,
};
pub use crate::acrobot::{LINK_LENGTH_1 as ACROBOT_LINK_LENGTH_1, LINK_LENGTH_2 as ACROBOT_LINK_LENGTH_2};
pub use crate::cartpole::render::{
    AXLE_COLOR as CARTPOLE_AXLE_COLOR, CART_COLOR as CARTPOLE_CART_COLOR, CART_HEIGHT as CARTPOLE_CART_HEIGHT,
    CART_WIDTH as CARTPOLE_CART_WIDTH, CART_Y as CARTPOLE_CART_Y, POLE_COLOR as CARTPOLE_POLE_COLOR,
    POLE_WIDTH as CARTPOLE_POLE_WIDTH, SCALE as CARTPOLE_SCALE, SCREEN_HEIGHT as CARTPOLE_SCREEN_HEIGHT,
    SCREEN_WIDTH as CARTPOLE_SCREEN_WIDTH, render_cartpole,
};
pub use crate::cartpole::{HALF_LENGTH as CARTPOLE_POLE_HALF_LENGTH, X_THRESHOLD as CARTPOLE_X_THRESHOLD};

/// An RGB image, row-major, 3 bytes per pixel, (height, width, 3) like
/// gymnasium's `rgb_array` frames.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `height * width * 3` bytes: rows top to bottom, pixels left to right,
    /// channels R, G, B.
    pub pixels: Vec<u8>,
}

impl RgbImage {
    /// An image of the given size with every pixel set to `rgb`.
    pub fn new(width: u32, height: u32, rgb: [u8; 3]) -> Self {
        let count = (width as usize).saturating_mul(height as usize);
        let mut pixels = Vec::with_capacity(count.saturating_mul(3));
        for _ in 0..count {
            pixels.extend_from_slice(&rgb);
        }
        Self { width, height, pixels }
    }

    /// The colour of pixel `(x, y)` (`x` to the right, `y` down from the top
    /// row), or `None` outside the image or past the end of `pixels`.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let index = ((y as usize) * (self.width as usize) + x as usize) * 3;
        match self.pixels.get(index..index + 3) {
            Some(&[r, g, b]) => Some([r, g, b]),
            _ => None,
        }
    }

    /// Encode as PNG bytes (8-bit truecolour, no interlacing).
    ///
    /// The encoder is minimal and dependency-free: one `IDAT` chunk holding a
    /// zlib stream of stored (uncompressed) deflate blocks, every scanline
    /// with filter type 0. If `pixels` is shorter than `width * height * 3`
    /// the missing bytes are written as zeros; extra bytes are ignored.
    pub fn to_png(&self) -> Vec<u8> {
        let row_len = (self.width as usize).saturating_mul(3);
        let mut raw = Vec::with_capacity((row_len + 1).saturating_mul(self.height as usize));
        for y in 0..self.height as usize {
            raw.push(0); // filter type: None
            let start = y.saturating_mul(row_len);
            let end = start.saturating_add(row_len).min(self.pixels.len());
            let row = self.pixels.get(start..end).unwrap_or(&[]);
            raw.extend_from_slice(row);
            raw.resize(raw.len() + (row_len - row.len()), 0);
        }

        let mut ihdr = Vec::with_capacity(13);
        ihdr.extend_from_slice(&self.width.to_be_bytes());
        ihdr.extend_from_slice(&self.height.to_be_bytes());
        // Bit depth 8, colour type 2 (RGB), deflate, adaptive filtering, no interlace.
        ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);

        let idat = zlib_stored(&raw);

        let mut out = Vec::with_capacity(idat.len() + 64);
        out.extend_from_slice(&PNG_SIGNATURE);
        write_chunk(&mut out, *b"IHDR", &ihdr);
        write_chunk(&mut out, *b"IDAT", &idat);
        write_chunk(&mut out, *b"IEND", &[]);
        out
    }
}

/// The eight bytes every PNG file starts with.
const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];

/// Largest payload of one stored deflate block.
const STORED_BLOCK_MAX: usize = 65_535;

/// Appends one PNG chunk (length, type, data, CRC-32 of type and data).
fn write_chunk(out: &mut Vec<u8>, kind: [u8; 4], data: &[u8]) {
    // A chunk longer than 2^31 - 1 bytes is not valid PNG; saturate rather than wrap.
    let len = u32::try_from(data.len()).unwrap_or(u32::MAX);
    out.extend_from_slice(&len.to_be_bytes());
    out.extend_from_slice(&kind);
    out.extend_from_slice(data);
    let crc = crc32_update(crc32_update(0xffff_ffff, &kind), data) ^ 0xffff_ffff;
    out.extend_from_slice(&crc.to_be_bytes());
}

/// A zlib stream (RFC 1950) wrapping `data` in stored deflate blocks (RFC 1951).
fn zlib_stored(data: &[u8]) -> Vec<u8> {
    let blocks = data.len().div_ceil(STORED_BLOCK_MAX).max(1);
    let mut out = Vec::with_capacity(data.len() + 5 * blocks + 6);
    // CMF: deflate with a 32 KiB window; FLG: no dictionary, fastest level,
    // FCHECK so that (CMF * 256 + FLG) % 31 == 0.
    out.extend_from_slice(&[0x78, 0x01]);
    let mut chunks = data.chunks(STORED_BLOCK_MAX).peekable();
    if chunks.peek().is_none() {
        // An empty final stored block.
        out.extend_from_slice(&[0x01, 0x00, 0x00, 0xff, 0xff]);
    }
    while let Some(chunk) = chunks.next() {
        let last = chunks.peek().is_none();
        out.push(u8::from(last)); // BFINAL bit, BTYPE = 00 (stored)
        let len = u16::try_from(chunk.len()).unwrap_or(u16::MAX);
        out.extend_from_slice(&len.to_le_bytes());
        out.extend_from_slice(&(!len).to_le_bytes());
        out.extend_from_slice(chunk);
    }
    out.extend_from_slice(&adler32(data).to_be_bytes());
    out
}

/// Adler-32 checksum (RFC 1950).
fn adler32(data: &[u8]) -> u32 {
    const MOD: u32 = 65_521;
    // 5552 is the largest run for which the sums cannot overflow a u32.
    let (mut a, mut b) = (1u32, 0u32);
    for chunk in data.chunks(5552) {
        for &byte in chunk {
            a += u32::from(byte);
            b += a;
        }
        a %= MOD;
        b %= MOD;
    }
    (b << 16) | a
}

/// CRC-32 (ISO 3309, as used by PNG) lookup table.
const CRC_TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut n = 0;
    while n < 256 {
        let mut c = n as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { 0xedb8_8320 ^ (c >> 1) } else { c >> 1 };
            k += 1;
        }
        table[n] = c;
        n += 1;
    }
    table
};

/// Feeds `data` into a running (pre-inverted) CRC-32 register.
fn crc32_update(mut crc: u32, data: &[u8]) -> u32 {
    for &byte in data {
        // The index is a single byte, always inside the 256-entry table.
        crc = CRC_TABLE[usize::from(crc.to_le_bytes()[0] ^ byte)] ^ (crc >> 8);
    }
    crc
}

/// Errors from building a [`Canvas`].
#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
pub enum RenderError {
    /// The requested size is zero in some dimension or too large for tiny-skia.
    #[error("invalid canvas size {width}x{height}")]
    InvalidSize {
        /// Requested width in pixels.
        width: u32,
        /// Requested height in pixels.
        height: u32,
    },
}

/// A small drawing surface over a [`tiny_skia::Pixmap`].
///
/// Coordinates are continuous pixel coordinates with the origin at the
/// *bottom-left* corner and y pointing *up*: the point `(x, y)` lands in image
/// column `floor(x)` and row `height - 1 - floor(y)`, so pixel `(i, j)`
/// (counting rows from the bottom) has its centre at `(i + 0.5, j + 0.5)`.
/// This is how gymnasium's pygame code is written before its vertical flip.
///
/// All drawing is anti-aliased and opaque. Shapes with non-finite
/// coordinates, fewer than three vertices, zero area or non-positive sizes
/// are silently skipped.
pub struct Canvas {
    /// The backing RGBA surface (rows top to bottom, as tiny-skia stores them).
    pixmap: Pixmap,
    /// Height in pixels, for flipping y-up coordinates into tiny-skia's y-down.
    height: f32,
}

impl std::fmt::Debug for Canvas {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Canvas")
            .field("width", &self.pixmap.width())
            .field("height", &self.pixmap.height())
            .finish()
    }
}

impl Canvas {
    /// A canvas of `width` x `height` pixels filled with `background`.
    ///
    /// # Errors
    ///
    /// [`RenderError::InvalidSize`] if either side is zero or the pixmap
    /// would be too large for tiny-skia.
    pub fn new(width: u32, height: u32, background: [u8; 3]) -> Result<Self, RenderError> {
        let mut pixmap = Pixmap::new(width, height).ok_or(RenderError::InvalidSize { width, height })?;
        let [r, g, b] = background;
        pixmap.fill(Color::from_rgba8(r, g, b, 255));
        Ok(Self {
            pixmap,
            height: height as f32,
        })
    }

    /// Canvas width in pixels.
    pub fn width(&self) -> u32 {
        self.pixmap.width()
    }

    /// Canvas height in pixels.
    pub fn height(&self) -> u32 {
        self.pixmap.height()
    }

    /// Fills the closed polygon through `pts` (non-zero winding rule).
    pub fn fill_polygon(&mut self, pts: &[(f32, f32)], rgb: [u8; 3]) {
        let [first, rest @ ..] = pts else {
            return;
        };
        if rest.len() < 2 {
            return;
        }
        let mut pb = PathBuilder::new();
        pb.move_to(first.0, self.height - first.1);
        for &(x, y) in rest {
            pb.line_to(x, self.height - y);
        }
        pb.close();
        if let Some(path) = pb.finish() {
            self.pixmap
                .fill_path(&path, &paint(rgb), FillRule::Winding, Transform::identity(), None);
        }
    }

    /// Fills the disc of radius `r` centred on `(cx, cy)`.
    pub fn fill_circle(&mut self, cx: f32, cy: f32, r: f32, rgb: [u8; 3]) {
        if r.is_nan() || r <= 0.0 {
            return;
        }
        if let Some(path) = PathBuilder::from_circle(cx, self.height - cy, r) {
            self.pixmap
                .fill_path(&path, &paint(rgb), FillRule::Winding, Transform::identity(), None);
        }
    }

    /// Strokes the segment from `a` to `b` with the given `width`.
    ///
    /// The stroke has square caps: it extends `width / 2` past both ends,
    /// like pygame's end-point-inclusive lines.
    pub fn line(&mut self, a: (f32, f32), b: (f32, f32), width: f32, rgb: [u8; 3]) {
        if width.is_nan() || width <= 0.0 {
            return;
        }
        let mut pb = PathBuilder::new();
        pb.move_to(a.0, self.height - a.1);
        pb.line_to(b.0, self.height - b.1);
        let Some(path) = pb.finish() else {
            return;
        };
        let stroke = Stroke {
            width,
            line_cap: LineCap::Square,
            line_join: LineJoin::Miter,
            ..Stroke::default()
        };
        self.pixmap
            .stroke_path(&path, &paint(rgb), &stroke, Transform::identity(), None);
    }

    /// Converts the canvas into an [`RgbImage`] (top row first).
    pub fn finish(self) -> RgbImage {
        let width = self.pixmap.width();
        let height = self.pixmap.height();
        let mut pixels = Vec::with_capacity(self.pixmap.pixels().len() * 3);
        for px in self.pixmap.pixels() {
            let c = px.demultiply();
            pixels.extend_from_slice(&[c.red(), c.green(), c.blue()]);
        }
        RgbImage { width, height, pixels }
    }
}

/// An opaque, anti-aliased solid paint.
fn paint(rgb: [u8; 3]) -> Paint<'static> {
    let mut paint = Paint::default();
    let [r, g, b] = rgb;
    paint.set_color_rgba8(r, g, b, 255);
    paint.anti_alias = true;
    paint
}

/// The canvas point at the centre of the pixel pygame addresses with the
/// (truncated) coordinates `(x, y)`.
pub(crate) fn pixel_centre(x: f64, y: f64) -> (f32, f32) {
    ((x.trunc() + 0.5) as f32, (y.trunc() + 0.5) as f32)
}

/// `gfxdraw.aapolygon` followed by `gfxdraw.filled_polygon` with the same
/// vertices: a fill plus a one-pixel outline through the pixel centres.
pub(crate) fn gfx_polygon(canvas: &mut Canvas, pts: &[(f64, f64)], rgb: [u8; 3]) {
    let centres: Vec<(f32, f32)> = pts.iter().map(|&(x, y)| pixel_centre(x, y)).collect();
    canvas.fill_polygon(&centres, rgb);
    for (&a, &b) in centres.iter().zip(centres.iter().cycle().skip(1)) {
        canvas.line(a, b, 1.0, rgb);
    }
}

/// `gfxdraw.aacircle` followed by `gfxdraw.filled_circle` at the integer
/// pixel `(x, y)` with integer radius `r`.
pub(crate) fn gfx_circle(canvas: &mut Canvas, x: f64, y: f64, r: f64, rgb: [u8; 3]) {
    let (cx, cy) = pixel_centre(x, y);
    canvas.fill_circle(cx, cy, (r.trunc() + 0.5) as f32, rgb);
}

/// `pygame.math.Vector2(v).rotate_rad(angle)`: counter-clockwise rotation in
/// the drawing coordinates, with pygame's exact handling of angles within
/// `1e-6` of a multiple of 90 degrees.
pub(crate) fn rotate_rad(v: (f64, f64), angle: f64) -> (f64, f64) {
    const EPSILON: f64 = 1e-6;
    use std::f64::consts::{FRAC_PI_2, TAU};
    let mut angle = angle % TAU;
    if angle < 0.0 {
        angle += TAU;
    }
    let (x, y) = v;
    if (angle + EPSILON) % FRAC_PI_2 < 2.0 * EPSILON {
        // `angle` is in [0, 2*pi), so the quadrant is 0..=4 (4 wraps to 0).
        let quadrant = ((angle + EPSILON) / FRAC_PI_2) as u8;
        return match quadrant {
            1 => (-y, x),
            2 => (-x, -y),
            3 => (y, -x),
            _ => (x, y),
        };
    }
    let (sin, cos) = angle.sin_cos();
    (cos * x - sin * y, sin * x + cos * y)
}

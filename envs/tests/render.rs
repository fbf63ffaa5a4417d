//! Tests for the gymnasium-lookalike CartPole / Acrobot renderers.
//!
//! Expected pixel positions follow gymnasium's drawing code: a pygame vertex
//! at y-up height `h` (truncated to an integer) lands in image row
//! `screen_height - 1 - h` after gymnasium's vertical flip.

use ibc_envs::render::*;

const WHITE: [u8; 3] = [255, 255, 255];
const BLACK: [u8; 3] = [0, 0, 0];

/// Image row holding the pixels pygame addresses with y-up row `y_up`.
fn row(height: u32, y_up: u32) -> u32 {
    height - 1 - y_up
}

fn px(img: &RgbImage, x: u32, y: u32) -> [u8; 3] {
    img.pixel(x, y)
        .unwrap_or_else(|| panic!("pixel ({x}, {y}) outside {}x{}", img.width, img.height))
}

fn count(img: &RgbImage, rgb: [u8; 3]) -> usize {
    img.pixels.chunks_exact(3).filter(|p| *p == rgb).count()
}

fn columns_with(img: &RgbImage, y: u32, rgb: [u8; 3]) -> Vec<u32> {
    (0..img.width).filter(|&x| px(img, x, y) == rgb).collect()
}

#[test]
fn frame_sizes() {
    let cart = render_cartpole(&[0.0; 4]);
    assert_eq!((cart.width, cart.height), (600, 400));
    assert_eq!(
        (cart.width, cart.height),
        (CARTPOLE_SCREEN_WIDTH, CARTPOLE_SCREEN_HEIGHT)
    );
    assert_eq!(cart.pixels.len(), 600 * 400 * 3);

    let acro = render_acrobot(&[0.0; 4]);
    assert_eq!((acro.width, acro.height), (500, 500));
    assert_eq!(acro.width, ACROBOT_SCREEN_DIM);
    assert_eq!(acro.pixels.len(), 500 * 500 * 3);
}

#[test]
fn background_is_white_at_the_corners() {
    for img in [
        render_cartpole(&[0.5, 0.0, -0.1, 0.0]),
        render_acrobot(&[0.3, -0.4, 0.0, 0.0]),
    ] {
        let (w, h) = (img.width, img.height);
        for (x, y) in [(0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1)] {
            assert_eq!(px(&img, x, y), WHITE, "corner ({x}, {y})");
        }
    }
}

#[test]
fn cartpole_scale_is_125_px_per_metre() {
    assert!((CARTPOLE_SCALE - 125.0).abs() < 1e-12);
    assert!((CARTPOLE_SCALE - 600.0 / 4.8).abs() < 1e-12);
}

#[test]
fn cart_is_black_at_its_centre_and_moves_125_px_per_metre() {
    // A cart row between the cart's bottom (y-up 85) and the track (y-up 100),
    // clear of the pole and axle.
    let y = row(CARTPOLE_SCREEN_HEIGHT, 92);

    let at0 = render_cartpole(&[0.0, 0.0, 0.0, 0.0]);
    // Cart centre: x = 300, y-up = 100 (on the track line, also black).
    assert_eq!(px(&at0, 300, row(CARTPOLE_SCREEN_HEIGHT, 100)), BLACK);
    assert_eq!(px(&at0, 300, y), BLACK);
    // gfxdraw fills both end pixels: columns 275..=325.
    assert_eq!(columns_with(&at0, y, BLACK), (275..=325).collect::<Vec<_>>());

    let at1 = render_cartpole(&[1.0, 0.0, 0.0, 0.0]);
    assert_eq!(px(&at1, 425, y), BLACK);
    assert_eq!(columns_with(&at1, y, BLACK), (400..=450).collect::<Vec<_>>());
    assert_eq!(px(&at1, 300, y), WHITE);

    let at_neg = render_cartpole(&[-1.0, 0.0, 0.0, 0.0]);
    assert_eq!(columns_with(&at_neg, y, BLACK), (150..=200).collect::<Vec<_>>());
}

#[test]
fn cart_spans_its_height_and_track_line_spans_the_width() {
    let img = render_cartpole(&[0.0; 4]);
    let h = CARTPOLE_SCREEN_HEIGHT;
    // Cart from y-up 85 to 115 inclusive, at a column clear of the pole.
    assert_eq!(px(&img, 280, row(h, 85)), BLACK);
    assert_eq!(px(&img, 280, row(h, 115)), BLACK);
    assert_eq!(px(&img, 280, row(h, 84)), WHITE);
    assert_eq!(px(&img, 280, row(h, 116)), WHITE);
    // Track line at y-up 100 across the whole frame.
    let track = row(h, 100);
    assert!((0..img.width).all(|x| px(&img, x, track) == BLACK));
    assert_eq!(px(&img, 10, track - 1), WHITE);
    assert_eq!(px(&img, 10, track + 1), WHITE);
}

#[test]
fn pole_stands_above_the_cart_and_leans_with_theta() {
    let h = CARTPOLE_SCREEN_HEIGHT;
    // y-up 180: above the cart top (115) and below the pole tip (227).
    let y = row(h, 180);
    // Pivot at y-up 107.5; the pole axis at y-up 180.5 is 73 px above it.
    let lean = (73.0_f64 * 0.2_f64.tan()).round() as u32;

    let upright = render_cartpole(&[0.0, 0.0, 0.0, 0.0]);
    assert_eq!(px(&upright, 300, y), CARTPOLE_POLE_COLOR);
    assert_eq!(
        columns_with(&upright, y, CARTPOLE_POLE_COLOR),
        (295..=305).collect::<Vec<_>>()
    );
    // Pole tip at y-up trunc(107.5 + 125 - 5) = 227, nothing above it.
    assert_eq!(px(&upright, 300, row(h, 227)), CARTPOLE_POLE_COLOR);
    assert_eq!(px(&upright, 300, row(h, 228)), WHITE);
    // Axle disc at the pivot.
    assert_eq!(px(&upright, 300, row(h, 107)), CARTPOLE_AXLE_COLOR);

    let right = render_cartpole(&[0.0, 0.0, 0.2, 0.0]);
    assert_ne!(px(&right, 300, y), CARTPOLE_POLE_COLOR);
    assert_eq!(px(&right, 300 + lean, y), CARTPOLE_POLE_COLOR);

    let left = render_cartpole(&[0.0, 0.0, -0.2, 0.0]);
    assert_ne!(px(&left, 300, y), CARTPOLE_POLE_COLOR);
    assert_eq!(px(&left, 300 - lean, y), CARTPOLE_POLE_COLOR);
}

#[test]
fn acrobot_links_joints_and_target_line() {
    let dim = ACROBOT_SCREEN_DIM;
    let scale = f64::from(dim) / 4.4;
    let img = render_acrobot(&[0.0, 0.0, 0.0, 0.0]);

    assert!(count(&img, ACROBOT_LINK_COLOR) > 4_000);
    // Pivot joint at pygame pixel (250, 250), i.e. image row 249.
    assert_eq!(px(&img, 250, row(dim, 250)), ACROBOT_JOINT_COLOR);
    for (dx, dy) in [(-5, 0), (5, 0), (0, -5), (0, 5)] {
        let (x, y) = (250_i32 + dx, 249_i32 + dy);
        assert_eq!(px(&img, x as u32, y as u32), ACROBOT_JOINT_COLOR);
    }
    // At theta1 = 0 the elbow hangs one link length below the pivot.
    let elbow = (250.0 - scale).trunc() as u32;
    assert_eq!(px(&img, 250, row(dim, elbow)), ACROBOT_JOINT_COLOR);
    // Both links below the pivot, none above it.
    assert_eq!(px(&img, 250, row(dim, 200)), ACROBOT_LINK_COLOR);
    assert_eq!(px(&img, 250, row(dim, 60)), ACROBOT_LINK_COLOR);
    assert_eq!(px(&img, 250, row(dim, 300)), WHITE);

    // Target line one link length above the pivot: y-up trunc(250 + scale).
    let target = row(dim, (250.0 + scale).trunc() as u32);
    assert_eq!(target, 136);
    assert!((0..dim).all(|x| px(&img, x, target) == ACROBOT_TARGET_COLOR));
    assert_eq!(px(&img, 10, target - 1), WHITE);
    assert_eq!(px(&img, 10, target + 1), WHITE);
    assert_eq!(count(&img, BLACK), dim as usize);
}

#[test]
fn acrobot_links_follow_the_angles() {
    let dim = ACROBOT_SCREEN_DIM;
    // theta1 = pi: both links point straight up, through the target line.
    let up = render_acrobot(&[std::f64::consts::PI, 0.0, 0.0, 0.0]);
    assert_eq!(px(&up, 250, row(dim, 300)), ACROBOT_LINK_COLOR);
    assert_eq!(px(&up, 250, row(dim, 450)), ACROBOT_LINK_COLOR);
    assert_eq!(px(&up, 250, row(dim, 200)), WHITE);

    // theta1 = pi/2: first link points right (+x), elbow at x = 250 + scale.
    let right = render_acrobot(&[std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
    assert_eq!(px(&right, 300, row(dim, 250)), ACROBOT_LINK_COLOR);
    assert_eq!(px(&right, 200, row(dim, 250)), WHITE);
    let elbow_x = (250.0 + f64::from(dim) / 4.4).trunc() as u32;
    assert_eq!(px(&right, elbow_x, row(dim, 250)), ACROBOT_JOINT_COLOR);
    // theta2 = pi/2 on top of that turns the second link a further quarter
    // turn, to point straight up from the elbow.
    let folded = render_acrobot(&[std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2, 0.0, 0.0]);
    assert_eq!(px(&folded, elbow_x, row(dim, 330)), ACROBOT_LINK_COLOR);
    assert_eq!(px(&folded, elbow_x, row(dim, 170)), WHITE);
    assert_eq!(px(&folded, elbow_x + 60, row(dim, 250)), WHITE);
}

#[test]
fn non_finite_states_do_not_panic() {
    let cart = render_cartpole(&[f64::NAN, 0.0, f64::INFINITY, 0.0]);
    assert_eq!((cart.width, cart.height), (600, 400));
    let acro = render_acrobot(&[f64::NAN, f64::NEG_INFINITY, 0.0, 0.0]);
    assert_eq!((acro.width, acro.height), (500, 500));
}

#[test]
fn canvas_rejects_empty_sizes() {
    assert_eq!(
        Canvas::new(0, 10, WHITE).err(),
        Some(RenderError::InvalidSize { width: 0, height: 10 })
    );
    assert!(Canvas::new(10, 0, WHITE).is_err());
    assert_eq!(
        RenderError::InvalidSize { width: 0, height: 10 }.to_string(),
        "invalid canvas size 0x10"
    );
}

#[test]
fn canvas_uses_y_up_coordinates() -> Result<(), RenderError> {
    let mut canvas = Canvas::new(4, 4, WHITE)?;
    // The bottom-left 2x2 pixels.
    canvas.fill_polygon(&[(0.0, 0.0), (0.0, 2.0), (2.0, 2.0), (2.0, 0.0)], [255, 0, 0]);
    canvas.fill_circle(3.5, 3.5, 0.5, [0, 0, 255]);
    let img = canvas.finish();
    for y in 0..4 {
        for x in 0..4 {
            if (x, y) == (3, 0) {
                continue;
            }
            let expected = if x < 2 && y >= 2 { [255, 0, 0] } else { WHITE };
            assert_eq!(px(&img, x, y), expected, "pixel ({x}, {y})");
        }
    }
    // A disc of radius 0.5 covers ~79% of the top-right pixel.
    let corner = px(&img, 3, 0);
    assert!(corner[2] == 255 && corner[0] < 100 && corner[0] > 20, "{corner:?}");

    let mut canvas = Canvas::new(5, 5, BLACK)?;
    // A horizontal one-pixel line through the centres of y-up row 1.
    canvas.line((0.5, 1.5), (4.5, 1.5), 1.0, WHITE);
    let img = canvas.finish();
    assert!((0..5).all(|x| px(&img, x, 3) == WHITE));
    assert!((0..5).all(|x| px(&img, x, 2) == BLACK && px(&img, x, 4) == BLACK));
    Ok(())
}

#[test]
fn rgb_image_basics() {
    let img = RgbImage::new(3, 2, [1, 2, 3]);
    assert_eq!(img.pixels.len(), 18);
    assert_eq!(img.pixel(2, 1), Some([1, 2, 3]));
    assert_eq!(img.pixel(3, 0), None);
    assert_eq!(img.pixel(0, 2), None);
    assert!(RgbImage::new(0, 0, WHITE).pixels.is_empty());
}

// ---- PNG ----------------------------------------------------------------

fn crc32(data: &[u8]) -> u32 {
    let mut crc = 0xffff_ffff_u32;
    for &byte in data {
        crc ^= u32::from(byte);
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

fn adler32(data: &[u8]) -> u32 {
    let (mut a, mut b) = (1u64, 0u64);
    for &byte in data {
        a = (a + u64::from(byte)) % 65_521;
        b = (b + a) % 65_521;
    }
    ((b << 16) | a) as u32
}

fn be32(bytes: &[u8]) -> u32 {
    u32::from_be_bytes(bytes[..4].try_into().expect("4 bytes"))
}

/// A decoder for exactly what `to_png` writes: checks every CRC, the zlib
/// header, the stored deflate blocks and the Adler-32, and returns
/// (width, height, rgb bytes).
fn decode_png(png: &[u8]) -> (u32, u32, Vec<u8>) {
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let mut pos = 8;
    let mut chunks = Vec::new();
    while pos < png.len() {
        let len = be32(&png[pos..]) as usize;
        let kind: [u8; 4] = png[pos + 4..pos + 8].try_into().expect("type");
        let data = &png[pos + 8..pos + 8 + len];
        let crc = be32(&png[pos + 8 + len..]);
        assert_eq!(crc, crc32(&png[pos + 4..pos + 8 + len]), "CRC of {kind:?}");
        chunks.push((kind, data));
        pos += 12 + len;
    }
    assert_eq!(pos, png.len());
    let kinds: Vec<_> = chunks.iter().map(|(k, _)| *k).collect();
    assert_eq!(kinds, [*b"IHDR", *b"IDAT", *b"IEND"]);
    let ihdr = chunks[0].1;
    assert_eq!(ihdr.len(), 13);
    assert_eq!(&ihdr[8..], &[8, 2, 0, 0, 0]);
    let (width, height) = (be32(&ihdr[0..]), be32(&ihdr[4..]));
    assert!(chunks[2].1.is_empty());

    let z = chunks[1].1;
    assert_eq!((u16::from(z[0]) << 8 | u16::from(z[1])) % 31, 0);
    assert_eq!(z[0] & 0x0f, 8, "deflate");
    let mut raw = Vec::new();
    let mut p = 2;
    loop {
        let header = z[p];
        assert_eq!(header & 0b110, 0, "stored block");
        let len = u16::from_le_bytes([z[p + 1], z[p + 2]]);
        let nlen = u16::from_le_bytes([z[p + 3], z[p + 4]]);
        assert_eq!(len, !nlen);
        raw.extend_from_slice(&z[p + 5..p + 5 + len as usize]);
        p += 5 + len as usize;
        if header & 1 == 1 {
            break;
        }
    }
    assert_eq!(p + 4, z.len());
    assert_eq!(be32(&z[p..]), adler32(&raw));

    let stride = 1 + 3 * width as usize;
    assert_eq!(raw.len(), stride * height as usize);
    let mut rgb = Vec::new();
    for line in raw.chunks_exact(stride) {
        assert_eq!(line[0], 0, "filter type");
        rgb.extend_from_slice(&line[1..]);
    }
    (width, height, rgb)
}

fn expected_png_len(width: u32, height: u32) -> usize {
    let raw = (1 + 3 * width as usize) * height as usize;
    let blocks = raw.div_ceil(65_535).max(1);
    let idat = 2 + 5 * blocks + raw + 4;
    8 + (12 + 13) + (12 + idat) + 12
}

#[test]
fn png_header_and_length() {
    let img = render_acrobot(&[0.4, 0.9, 0.0, 0.0]);
    let png = img.to_png();
    assert_eq!(&png[..8], &[0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a]);
    assert_eq!(be32(&png[8..]), 13);
    assert_eq!(&png[12..16], b"IHDR");
    assert_eq!(be32(&png[16..]), 500);
    assert_eq!(be32(&png[20..]), 500);
    assert_eq!(png[24], 8, "bit depth");
    assert_eq!(png[25], 2, "truecolour");
    assert_eq!(png.len(), expected_png_len(500, 500));
    assert_eq!(&png[png.len() - 8..png.len() - 4], b"IEND");

    let cart = render_cartpole(&[0.1, 0.0, 0.05, 0.0]).to_png();
    assert_eq!((be32(&cart[16..]), be32(&cart[20..])), (600, 400));
    assert_eq!(cart.len(), expected_png_len(600, 400));
}

#[test]
fn png_round_trips() {
    // A tiny image with distinct pixels.
    let mut small = RgbImage::new(3, 2, [0, 0, 0]);
    for (i, byte) in small.pixels.iter_mut().enumerate() {
        *byte = (i * 13 + 7) as u8;
    }
    let (w, h, rgb) = decode_png(&small.to_png());
    assert_eq!((w, h), (3, 2));
    assert_eq!(rgb, small.pixels);

    // Full frames need many stored blocks (720 kB of scanlines).
    for img in [
        render_cartpole(&[-0.7, 0.0, 0.3, 0.0]),
        render_acrobot(&[1.0, -2.0, 0.0, 0.0]),
    ] {
        let (w, h, rgb) = decode_png(&img.to_png());
        assert_eq!((w, h), (img.width, img.height));
        assert_eq!(rgb, img.pixels);
    }

    // Degenerate images still produce well-formed streams.
    let (w, h, rgb) = decode_png(&RgbImage::new(0, 0, WHITE).to_png());
    assert_eq!((w, h), (0, 0));
    assert!(rgb.is_empty());
    let short = RgbImage {
        width: 2,
        height: 2,
        pixels: vec![9; 5],
    };
    let (_, _, rgb) = decode_png(&short.to_png());
    assert_eq!(rgb, [9, 9, 9, 9, 9, 0, 0, 0, 0, 0, 0, 0]);
}

//! A small animated-GIF (GIF89a) encoder for rollout videos.
//!
//! Each frame gets its own colour table of at most 256 colours: the most
//! frequent colours of that frame, every other colour mapped to the nearest
//! of them (the classic-control scenes are flat colours plus anti-aliased
//! edges, so this loses almost nothing). Pixels are LZW-compressed as the
//! GIF specification describes: variable code width from 9 to 12 bits, a
//! clear code at the start of every frame and whenever the code table fills.

use std::collections::HashMap;
use std::io::{self, Write};

use ibc_envs::RgbImage;

/// Largest code a GIF LZW table may hold (12-bit codes).
const MAX_CODES: u32 = 4096;
/// Bits per pixel index (256-entry colour tables).
const MIN_CODE_SIZE: u8 = 8;

/// Writes an animated GIF frame by frame.
pub struct GifEncoder<W: Write> {
    out: W,
    width: u16,
    height: u16,
    delay_cs: u16,
    frames: usize,
}

impl<W: Write> GifEncoder<W> {
    /// Starts a GIF of `width x height` frames shown `delay_cs` hundredths
    /// of a second each, looping forever. Fails on sizes a GIF cannot hold
    /// (0 or above 65535).
    pub fn new(mut out: W, width: u32, height: u32, delay_cs: u16) -> io::Result<Self> {
        let dim = |v: u32| {
            u16::try_from(v).ok().filter(|&v| v > 0).ok_or_else(|| {
                io::Error::new(
                    io::ErrorKind::InvalidInput,
                    format!("GIF sides must be 1..=65535, got {v}"),
                )
            })
        };
        let (w, h) = (dim(width)?, dim(height)?);
        out.write_all(b"GIF89a")?;
        out.write_all(&w.to_le_bytes())?;
        out.write_all(&h.to_le_bytes())?;
        // No global colour table; colour resolution 8 bits; background 0.
        out.write_all(&[0x70, 0, 0])?;
        // NETSCAPE2.0 application extension: loop forever.
        out.write_all(&[0x21, 0xff, 11])?;
        out.write_all(b"NETSCAPE2.0")?;
        out.write_all(&[3, 1, 0, 0, 0])?;
        Ok(Self {
            out,
            width: w,
            height: h,
            delay_cs,
            frames: 0,
        })
    }

    /// Frames written so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Appends a frame (same size as the GIF).
    pub fn add_frame(&mut self, frame: &RgbImage) -> io::Result<()> {
        if frame.width != u32::from(self.width)
            || frame.height != u32::from(self.height)
            || frame.pixels.len() != frame.width as usize * frame.height as usize * 3
        {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "frame is {}x{} with {} bytes, the GIF is {}x{}",
                    frame.width,
                    frame.height,
                    frame.pixels.len(),
                    self.width,
                    self.height
                ),
            ));
        }
        let (palette, indices) = quantize(&frame.pixels);
        let out = &mut self.out;
        // Graphic control extension: delay, no transparency, disposal none.
        out.write_all(&[0x21, 0xf9, 4, 0])?;
        out.write_all(&self.delay_cs.to_le_bytes())?;
        out.write_all(&[0, 0])?;
        // Image descriptor with a 256-entry local colour table.
        out.write_all(&[0x2c, 0, 0, 0, 0])?;
        out.write_all(&self.width.to_le_bytes())?;
        out.write_all(&self.height.to_le_bytes())?;
        out.write_all(&[0x80 | (MIN_CODE_SIZE - 1)])?;
        for c in &palette {
            out.write_all(c)?;
        }
        out.write_all(&[MIN_CODE_SIZE])?;
        let data = lzw_encode(&indices);
        for block in data.chunks(255) {
            out.write_all(&[block.len() as u8])?;
            out.write_all(block)?;
        }
        out.write_all(&[0])?;
        self.frames += 1;
        Ok(())
    }

    /// Writes the trailer and returns the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.write_all(&[0x3b])?;
        self.out.flush()?;
        Ok(self.out)
    }
}

/// A 256-entry palette (unused entries black) and one index per pixel.
fn quantize(rgb: &[u8]) -> (Vec<[u8; 3]>, Vec<u8>) {
    let key = |p: &[u8]| u32::from(p[0]) << 16 | u32::from(p[1]) << 8 | u32::from(p[2]);
    let mut counts: HashMap<u32, u32> = HashMap::new();
    for p in rgb.chunks_exact(3) {
        *counts.entry(key(p)).or_insert(0) += 1;
    }
    let mut colors: Vec<(u32, u32)> = counts.into_iter().collect();
    // Most frequent first; ties by colour so the palette is deterministic.
    colors.sort_unstable_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    let rgb_of = |k: u32| [(k >> 16) as u8, (k >> 8) as u8, k as u8];
    let mut palette: Vec<[u8; 3]> = colors.iter().take(256).map(|&(k, _)| rgb_of(k)).collect();
    let mut index: HashMap<u32, u8> = palette.iter().enumerate().map(|(i, c)| (key(c), i as u8)).collect();
    for &(k, _) in colors.iter().skip(256) {
        let c = rgb_of(k);
        let dist = |p: &[u8; 3]| (0..3).map(|i| (i32::from(p[i]) - i32::from(c[i])).pow(2)).sum::<i32>();
        let nearest = (0..palette.len()).min_by_key(|&i| dist(&palette[i])).unwrap_or(0);
        index.insert(k, nearest as u8);
    }
    palette.resize(256, [0, 0, 0]);
    let indices = rgb
        .chunks_exact(3)
        .map(|p| index.get(&key(p)).copied().unwrap_or(0))
        .collect();
    (palette, indices)
}

/// Packs codes of varying width into bytes, least significant bit first.
struct BitWriter {
    bytes: Vec<u8>,
    acc: u32,
    nbits: u32,
}

impl BitWriter {
    fn put(&mut self, code: u32, width: u32) {
        self.acc |= code << self.nbits;
        self.nbits += width;
        while self.nbits >= 8 {
            self.bytes.push(self.acc as u8);
            self.acc >>= 8;
            self.nbits -= 8;
        }
    }
    fn finish(mut self) -> Vec<u8> {
        if self.nbits > 0 {
            self.bytes.push(self.acc as u8);
        }
        self.bytes
    }
}

/// GIF's LZW for 8-bit indices: the code stream of one image.
pub fn lzw_encode(indices: &[u8]) -> Vec<u8> {
    let clear = 1u32 << MIN_CODE_SIZE;
    let eoi = clear + 1;
    let mut w = BitWriter {
        bytes: Vec::with_capacity(indices.len() / 2),
        acc: 0,
        nbits: 0,
    };
    let mut table: HashMap<(u32, u8), u32> = HashMap::with_capacity(MAX_CODES as usize);
    let mut width = u32::from(MIN_CODE_SIZE) + 1;
    let mut next = eoi + 1;
    w.put(clear, width);
    let Some((&first, rest)) = indices.split_first() else {
        w.put(eoi, width);
        return w.finish();
    };
    let mut prefix = u32::from(first);
    for &b in rest {
        if let Some(&code) = table.get(&(prefix, b)) {
            prefix = code;
            continue;
        }
        w.put(prefix, width);
        table.insert((prefix, b), next);
        // The decoder adds each entry one code later than we do, so the
        // width grows once the entry just added no longer fits.
        if next == 1 << width && width < 12 {
            width += 1;
        }
        next += 1;
        if next == MAX_CODES - 1 {
            // Table (almost) full: start over. Clearing one code early keeps
            // clear of decoders that are off by one at the 4096 boundary.
            w.put(clear, width);
            table.clear();
            width = u32::from(MIN_CODE_SIZE) + 1;
            next = eoi + 1;
        }
        prefix = u32::from(b);
    }
    w.put(prefix, width);
    w.put(eoi, width);
    w.finish()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A reference GIF LZW decoder (test-only), written from the
    /// specification's decoding rules, to check the encoder against.
    pub(crate) fn lzw_decode(data: &[u8], min_code_size: u8) -> Vec<u8> {
        let clear = 1usize << min_code_size;
        let eoi = clear + 1;
        let mut out = Vec::new();
        let mut dict: Vec<Vec<u8>> = Vec::new();
        let reset = |dict: &mut Vec<Vec<u8>>| {
            dict.clear();
            dict.extend((0..clear).map(|i| vec![i as u8]));
            dict.push(vec![]);
            dict.push(vec![]);
        };
        reset(&mut dict);
        let mut width = usize::from(min_code_size) + 1;
        let (mut acc, mut nbits, mut pos) = (0usize, 0usize, 0usize);
        let mut prev: Option<usize> = None;
        loop {
            while nbits < width {
                assert!(pos < data.len(), "code stream ended without EOI");
                acc |= usize::from(data[pos]) << nbits;
                pos += 1;
                nbits += 8;
            }
            let code = acc & ((1 << width) - 1);
            acc >>= width;
            nbits -= width;
            if code == clear {
                reset(&mut dict);
                width = usize::from(min_code_size) + 1;
                prev = None;
                continue;
            }
            if code == eoi {
                return out;
            }
            let entry = match prev {
                None => dict[code].clone(),
                Some(p) => {
                    let entry = if code < dict.len() {
                        dict[code].clone()
                    } else {
                        assert_eq!(code, dict.len(), "code beyond the table");
                        let mut e = dict[p].clone();
                        e.push(dict[p][0]);
                        e
                    };
                    if dict.len() < 4096 {
                        let mut added = dict[p].clone();
                        added.push(entry[0]);
                        dict.push(added);
                        if dict.len() == 1 << width && width < 12 {
                            width += 1;
                        }
                    }
                    entry
                }
            };
            out.extend_from_slice(&entry);
            prev = Some(code);
        }
    }

    /// Parses a whole GIF as [`GifEncoder`] writes it: frames as RGB bytes
    /// with their delays.
    pub(crate) fn decode_gif(bytes: &[u8]) -> (u16, u16, Vec<(u16, Vec<u8>)>) {
        assert_eq!(&bytes[..6], b"GIF89a");
        let w = u16::from_le_bytes([bytes[6], bytes[7]]);
        let h = u16::from_le_bytes([bytes[8], bytes[9]]);
        assert_eq!(bytes[10] & 0x80, 0, "no global colour table");
        let mut pos = 13;
        let mut frames = Vec::new();
        let mut delay = 0;
        let sub_blocks = |pos: &mut usize| {
            let mut data = Vec::new();
            loop {
                let n = usize::from(bytes[*pos]);
                *pos += 1;
                if n == 0 {
                    return data;
                }
                data.extend_from_slice(&bytes[*pos..*pos + n]);
                *pos += n;
            }
        };
        loop {
            match bytes[pos] {
                0x21 => {
                    let label = bytes[pos + 1];
                    pos += 2;
                    let data = sub_blocks(&mut pos);
                    if label == 0xf9 {
                        delay = u16::from_le_bytes([data[1], data[2]]);
                    }
                }
                0x2c => {
                    let fw = u16::from_le_bytes([bytes[pos + 5], bytes[pos + 6]]);
                    let fh = u16::from_le_bytes([bytes[pos + 7], bytes[pos + 8]]);
                    assert_eq!((fw, fh), (w, h));
                    let flags = bytes[pos + 9];
                    assert_eq!(flags & 0x80, 0x80, "local colour table");
                    let n_colors = 2usize << (flags & 7);
                    pos += 10;
                    let palette = &bytes[pos..pos + 3 * n_colors];
                    pos += 3 * n_colors;
                    let min_code = bytes[pos];
                    pos += 1;
                    let idx = lzw_decode(&sub_blocks(&mut pos), min_code);
                    assert_eq!(idx.len(), usize::from(w) * usize::from(h));
                    let rgb = idx
                        .iter()
                        .flat_map(|&i| palette[3 * usize::from(i)..3 * usize::from(i) + 3].to_vec())
                        .collect();
                    frames.push((delay, rgb));
                }
                0x3b => return (w, h, frames),
                b => panic!("unexpected block 0x{b:02x} at {pos}"),
            }
        }
    }

    #[test]
    fn rendered_frames_survive_the_round_trip() {
        use ibc_envs::render::{render_acrobot, render_cartpole};
        let frames = [
            render_cartpole(&[0.1, 0.0, 0.05, 0.0]),
            render_cartpole(&[-1.0, 0.0, -0.2, 0.0]),
        ];
        let mut g = GifEncoder::new(Vec::new(), 600, 400, 2).unwrap();
        for f in &frames {
            g.add_frame(f).unwrap();
        }
        let (w, h, decoded) = decode_gif(&g.finish().unwrap());
        assert_eq!((w, h, decoded.len()), (600, 400, 2));
        for ((delay, rgb), f) in decoded.iter().zip(&frames) {
            assert_eq!(*delay, 2);
            // Up to 256 colours are exact; anti-aliasing may add more, which
            // land on a near colour.
            let off = rgb.iter().zip(&f.pixels).filter(|(a, b)| a.abs_diff(**b) > 24).count();
            assert!(off < 100, "{off} channels far off");
        }
        let acro = render_acrobot(&[0.3, -0.4, 0.0, 0.0]);
        let mut g = GifEncoder::new(Vec::new(), 500, 500, 7).unwrap();
        g.add_frame(&acro).unwrap();
        let (_, _, decoded) = decode_gif(&g.finish().unwrap());
        let exact = decoded[0].1.iter().zip(&acro.pixels).filter(|(a, b)| a == b).count();
        assert!(exact as f64 > 0.99 * acro.pixels.len() as f64);
    }

    #[test]
    fn lzw_round_trips_through_table_resets() {
        // Long, varied input: many table fills and width changes.
        let mut x = 12345u32;
        let noisy: Vec<u8> = (0..200_000)
            .map(|_| {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                (x >> 16) as u8
            })
            .collect();
        let runs: Vec<u8> = (0..100_000).map(|i| ((i / 37) % 7) as u8).collect();
        for input in [noisy, runs, vec![], vec![5], vec![9; 10_000]] {
            assert_eq!(lzw_decode(&lzw_encode(&input), 8), input);
        }
    }

    #[test]
    fn quantize_keeps_up_to_256_colours_exactly_and_maps_the_rest_nearby() {
        // 300 grey levels plus one red pixel: 256 kept, the rest nearest.
        let mut rgb = Vec::new();
        for i in 0..300u32 {
            let v = (i % 256) as u8;
            let reps = if i < 256 { 3 } else { 1 };
            for _ in 0..reps {
                rgb.extend_from_slice(&[v, v, if i < 256 { v } else { v.wrapping_add(1) }]);
            }
        }
        let (palette, idx) = quantize(&rgb);
        assert_eq!(palette.len(), 256);
        for (p, &i) in rgb.chunks_exact(3).zip(&idx) {
            let c = palette[usize::from(i)];
            let err: i32 = (0..3).map(|k| (i32::from(c[k]) - i32::from(p[k])).abs()).sum();
            assert!(err <= 1, "{p:?} -> {c:?}");
        }
    }

    #[test]
    fn encoder_rejects_wrong_sizes() {
        assert!(GifEncoder::new(Vec::new(), 0, 10, 2).is_err());
        let mut g = GifEncoder::new(Vec::new(), 4, 4, 2).unwrap();
        assert!(g.add_frame(&RgbImage::new(3, 4, [0, 0, 0])).is_err());
        g.add_frame(&RgbImage::new(4, 4, [1, 2, 3])).unwrap();
        assert_eq!(g.frames(), 1);
        let bytes = g.finish().unwrap();
        assert_eq!(&bytes[..6], b"GIF89a");
        assert_eq!(bytes.last(), Some(&0x3b));
    }
}

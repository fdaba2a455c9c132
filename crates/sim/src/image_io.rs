//! Reading 8-bit grayscale frames from files (PNG and PGM), and drawing the
//! detected contour and fitted cubic over a frame (the paper's Fig. 8).
//!
//! Input is checked, never trusted: a truncated, malformed, oversized or
//! unsupported file is a [`SimError::Image`] that names the file and says
//! what is wrong. PNG in colour or 16 bits is converted to 8-bit grey
//! (luma, ITU-R BT.601), since scanners often export grey images as RGB.

use std::path::Path;

use nalgebra::Point2;
use sonoservo_geometry::{Cubic, PixelMapping};

use crate::SimError;

/// The most pixels of an input image (64 Mi, e.g. 8192 × 8192): larger
/// files are refused before their pixels are allocated.
pub const MAX_PIXELS: usize = 1 << 26;

/// An 8-bit grayscale image, row-major, owned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GrayFrame {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `width·height` grey levels, row by row.
    pub data: Vec<u8>,
}

fn bad(origin: &str, message: impl Into<String>) -> SimError {
    SimError::Image {
        file: origin.to_string(),
        message: message.into(),
    }
}

fn check_size(origin: &str, width: usize, height: usize) -> Result<usize, SimError> {
    if width < 3 || height < 3 {
        return Err(bad(
            origin,
            format!("{width} × {height} pixels: at least 3 × 3 needed"),
        ));
    }
    match width.checked_mul(height) {
        Some(n) if n <= MAX_PIXELS => Ok(n),
        _ => Err(bad(
            origin,
            format!("{width} × {height} pixels: more than the {MAX_PIXELS} supported"),
        )),
    }
}

/// Reads a PNG or PGM file (by its content, not its name).
pub fn read_image(path: &Path) -> Result<GrayFrame, SimError> {
    let bytes = std::fs::read(path).map_err(|e| SimError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    decode_image(&bytes, &path.display().to_string())
}

/// Decodes PNG or PGM bytes; `origin` names them in errors.
pub fn decode_image(bytes: &[u8], origin: &str) -> Result<GrayFrame, SimError> {
    if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        decode_png(bytes, origin)
    } else if bytes.starts_with(b"P5") || bytes.starts_with(b"P2") {
        decode_pgm(bytes, origin)
    } else if bytes.is_empty() {
        Err(bad(origin, "the file is empty"))
    } else {
        Err(bad(
            origin,
            "not a PNG or PGM image (no PNG signature, no P5/P2 header)",
        ))
    }
}

fn decode_png(bytes: &[u8], origin: &str) -> Result<GrayFrame, SimError> {
    let limits = png::Limits {
        bytes: 4 * MAX_PIXELS,
    };
    let mut decoder = png::Decoder::new_with_limits(std::io::Cursor::new(bytes), limits);
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder
        .read_info()
        .map_err(|e| bad(origin, format!("PNG: {e}")))?;
    let (w, h) = reader.info().size();
    let n = check_size(origin, w as usize, h as usize)?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| bad(origin, "PNG: the image is too large"))?;
    let mut buf = vec![0u8; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| bad(origin, format!("PNG: {e}")))?;
    let channels = match info.color_type {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => {
            return Err(bad(origin, "PNG: an indexed image was not expanded"));
        }
    };
    if info.bit_depth != png::BitDepth::Eight || info.line_size < channels * w as usize {
        return Err(bad(origin, "PNG: could not be converted to 8-bit samples"));
    }
    let mut data = Vec::with_capacity(n);
    for row in buf.chunks(info.line_size).take(h as usize) {
        for px in row[..channels * w as usize].chunks(channels) {
            data.push(match channels {
                1 | 2 => px[0],
                // BT.601 luma, rounded.
                _ => {
                    ((299 * px[0] as u32 + 587 * px[1] as u32 + 114 * px[2] as u32 + 500) / 1000)
                        as u8
                }
            });
        }
    }
    if data.len() != n {
        return Err(bad(origin, "PNG: the image data is truncated"));
    }
    Ok(GrayFrame {
        width: w as usize,
        height: h as usize,
        data,
    })
}

/// Netpbm PGM: binary (P5) or plain (P2), at most 255 grey levels (scaled
/// to 0–255), comments allowed in the header.
fn decode_pgm(bytes: &[u8], origin: &str) -> Result<GrayFrame, SimError> {
    let plain = bytes.starts_with(b"P2");
    let mut pos = 2;
    // The next header token (whitespace and # comments skipped).
    let token = |pos: &mut usize, what: &str| -> Result<u64, SimError> {
        loop {
            match bytes.get(*pos) {
                Some(b'#') => {
                    while bytes.get(*pos).is_some_and(|&c| c != b'\n') {
                        *pos += 1;
                    }
                }
                Some(c) if c.is_ascii_whitespace() => *pos += 1,
                _ => break,
            }
        }
        let start = *pos;
        while bytes.get(*pos).is_some_and(u8::is_ascii_digit) {
            *pos += 1;
        }
        let text = std::str::from_utf8(&bytes[start..*pos]).unwrap_or("");
        if text.is_empty() {
            return Err(bad(
                origin,
                format!("PGM: the {what} is missing or not a number (byte {start})"),
            ));
        }
        text.parse::<u64>()
            .map_err(|_| bad(origin, format!("PGM: the {what} {text} is too large")))
    };
    let width = token(&mut pos, "width")?;
    let height = token(&mut pos, "height")?;
    let maxval = token(&mut pos, "maximum grey value")?;
    let n = check_size(
        origin,
        usize::try_from(width).unwrap_or(usize::MAX),
        usize::try_from(height).unwrap_or(usize::MAX),
    )?;
    if !(1..=255).contains(&maxval) {
        return Err(bad(
            origin,
            format!("PGM: maximum grey value {maxval}: 1 to 255 supported (8-bit)"),
        ));
    }
    let scale = |v: u64| ((v * 255 + maxval / 2) / maxval) as u8;
    let mut data = Vec::with_capacity(n);
    if plain {
        for i in 0..n {
            let v = token(&mut pos, &format!("pixel {i}"))?;
            if v > maxval {
                return Err(bad(
                    origin,
                    format!("PGM: pixel {i} is {v}, above the maximum {maxval}"),
                ));
            }
            data.push(scale(v));
        }
    } else {
        // Exactly one whitespace byte ends the header.
        if !bytes.get(pos).is_some_and(u8::is_ascii_whitespace) {
            return Err(bad(origin, "PGM: no whitespace after the header"));
        }
        let pixels = &bytes[pos + 1..];
        if pixels.len() < n {
            return Err(bad(
                origin,
                format!(
                    "PGM: truncated, {} of {n} pixel bytes ({} × {})",
                    pixels.len(),
                    width,
                    height
                ),
            ));
        }
        data.extend(pixels[..n].iter().map(|&v| {
            if maxval == 255 {
                v
            } else {
                scale(u64::from(v).min(maxval))
            }
        }));
        if pixels[..n].iter().any(|&v| u64::from(v) > maxval) {
            return Err(bad(
                origin,
                format!("PGM: a pixel is above the maximum grey value {maxval}"),
            ));
        }
    }
    Ok(GrayFrame {
        width: n / height as usize,
        height: height as usize,
        data,
    })
}

/// The frame in colour with the contour points (red crosses) and the zero
/// set of the fitted cubic (green) drawn over it, as PNG bytes, like the
/// paper's Fig. 8. The cubic is drawn within the points' bounding box
/// grown by half its size, so that its unbounded branches stay off most of
/// the frame.
pub fn overlay_png(
    frame: &GrayFrame,
    mapping: &PixelMapping,
    points: &[Point2<f64>],
    cubic: Option<&Cubic>,
) -> Result<Vec<u8>, SimError> {
    let (w, h) = (frame.width, frame.height);
    if frame.data.len() != w * h {
        return Err(bad("<overlay>", "frame buffer of the wrong size"));
    }
    let mut rgb: Vec<u8> = frame.data.iter().flat_map(|&g| [g, g, g]).collect();
    let mut put = |x: isize, y: isize, c: [u8; 3]| {
        if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
            let i = 3 * (y as usize * w + x as usize);
            rgb[i..i + 3].copy_from_slice(&c);
        }
    };
    let px: Vec<Point2<f64>> = points
        .iter()
        .map(|p| mapping.to_pixel(p))
        .filter(|p| p.x.is_finite() && p.y.is_finite())
        .collect();
    if let (Some(c), false) = (cubic, px.is_empty()) {
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in &px {
            (x0, x1, y0, y1) = (x0.min(p.x), x1.max(p.x), y0.min(p.y), y1.max(p.y));
        }
        let (gx, gy) = (0.5 * (x1 - x0), 0.5 * (y1 - y0));
        let clip = |v: f64, n: usize| v.clamp(0.0, (n - 1) as f64) as usize;
        let (c0, c1) = (clip(x0 - gx, w), clip(x1 + gx, w));
        let (r0, r1) = (clip(y0 - gy, h), clip(y1 + gy, h));
        let f = |col: usize, row: usize| {
            let m = mapping.to_metric(&Point2::new(col as f64, row as f64));
            c.eval(m.x, m.y)
        };
        for row in r0..r1 {
            for col in c0..c1 {
                let v = f(col, row);
                if v.signum() != f(col + 1, row).signum() || v.signum() != f(col, row + 1).signum()
                {
                    put(col as isize, row as isize, [40, 220, 40]);
                }
            }
        }
    }
    for p in &px {
        let (x, y) = (p.x.round() as isize, p.y.round() as isize);
        for d in -4..=4 {
            put(x + d, y, [255, 40, 40]);
            put(x, y + d, [255, 40, 40]);
        }
    }
    let mut out = Vec::new();
    {
        let err = |e: png::EncodingError| bad("<overlay>", e.to_string());
        let mut enc = png::Encoder::new(&mut out, w as u32, h as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(err)?;
        writer.write_image_data(&rgb).map_err(err)?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png_of(w: u32, h: u32, color: png::ColorType, depth: png::BitDepth, data: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(color);
        enc.set_depth(depth);
        enc.write_header().unwrap().write_image_data(data).unwrap();
        out
    }

    #[test]
    fn png_and_pgm_give_the_same_pixels() {
        let data: Vec<u8> = (0..12u8).map(|v| v * 20).collect();
        let gray = png_of(4, 3, png::ColorType::Grayscale, png::BitDepth::Eight, &data);
        let a = decode_image(&gray, "a.png").unwrap();
        assert_eq!((a.width, a.height), (4, 3));
        assert_eq!(a.data, data);
        let mut pgm = b"P5\n# a comment\n4 3\n255\n".to_vec();
        pgm.extend_from_slice(&data);
        assert_eq!(decode_image(&pgm, "a.pgm").unwrap(), a);
        let plain: String = data.iter().map(|v| format!("{v} ")).collect();
        let p2 = format!("P2 4 3 255\n{plain}");
        assert_eq!(decode_image(p2.as_bytes(), "a.pgm").unwrap(), a);
        // RGB with equal channels is the same grey.
        let rgb: Vec<u8> = data.iter().flat_map(|&v| [v, v, v]).collect();
        let c = png_of(4, 3, png::ColorType::Rgb, png::BitDepth::Eight, &rgb);
        assert_eq!(decode_image(&c, "c.png").unwrap(), a);
        // 16-bit grey keeps the high byte.
        let wide: Vec<u8> = data.iter().flat_map(|&v| [v, 7]).collect();
        let d = png_of(
            4,
            3,
            png::ColorType::Grayscale,
            png::BitDepth::Sixteen,
            &wide,
        );
        assert_eq!(decode_image(&d, "d.png").unwrap(), a);
        // A 4-bit PGM maximum is scaled to 0–255.
        let p = decode_image(b"P2 3 3 15 0 15 7 0 0 0 0 0 0", "e.pgm").unwrap();
        assert_eq!(&p.data[..3], &[0, 255, 119]);
    }

    #[test]
    fn broken_files_are_clear_errors() {
        let data = vec![100u8; 64];
        let good = png_of(8, 8, png::ColorType::Grayscale, png::BitDepth::Eight, &data);
        let cases: Vec<(Vec<u8>, &str)> = vec![
            (vec![], "empty"),
            (b"GIF89a".to_vec(), "not a PNG or PGM"),
            (good[..good.len() / 2].to_vec(), "PNG"),
            (good[..20].to_vec(), "PNG"),
            (
                png_of(
                    2,
                    2,
                    png::ColorType::Grayscale,
                    png::BitDepth::Eight,
                    &[0; 4],
                ),
                "at least 3 × 3",
            ),
            (b"P5\n8 8\n255\n\x01\x02".to_vec(), "truncated"),
            (b"P5\n8 8\n65535\n".to_vec(), "1 to 255"),
            (b"P5\n8\n".to_vec(), "height"),
            (b"P5 99999999 99999999 255 ".to_vec(), "more than"),
            (b"P5 99999999999999999999999 2 255 ".to_vec(), "too large"),
            (b"P2 3 3 9 1 2 3 4 5 6 7 8 10".to_vec(), "above the maximum"),
            (b"P2 3 3 9 1 2".to_vec(), "pixel 2"),
            (
                b"P5 3 3 9 \x0a\x00\x00\x00\x00\x00\x00\x00\x00".to_vec(),
                "above the maximum",
            ),
        ];
        for (bytes, says) in cases {
            let e = decode_image(&bytes, "x.img").unwrap_err().to_string();
            assert!(e.starts_with("x.img: "), "{e}");
            assert!(e.contains(says), "{says:?} not in {e:?}");
        }
    }

    #[test]
    fn random_bytes_never_panic() {
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        let good = png_of(
            8,
            8,
            png::ColorType::Grayscale,
            png::BitDepth::Eight,
            &[9; 64],
        );
        for i in 0..2000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            // Corrupt a good PNG, or a PGM header, at random places.
            let mut bytes = if i % 2 == 0 {
                good.clone()
            } else {
                b"P5 8 8 255 "
                    .iter()
                    .chain([9u8; 64].iter())
                    .copied()
                    .collect()
            };
            for k in 0..1 + (s % 4) as usize {
                let at = ((s >> (8 * k)) as usize) % bytes.len();
                bytes[at] = (s >> (3 + k)) as u8;
            }
            let _ = decode_image(&bytes, "fuzz");
        }
    }

    #[test]
    fn overlay_marks_points_and_curve() {
        let frame = GrayFrame {
            width: 40,
            height: 40,
            data: vec![128; 1600],
        };
        let map = PixelMapping::new(1e-3, -1e-3, 20.0, 20.0).unwrap();
        // The circle x² + y² = 0.01²: a cubic with a zero x³ term.
        let mut c = Cubic::constant(-1e-4);
        *c.coeff_mut(2, 0) = 1.0;
        *c.coeff_mut(0, 2) = 1.0;
        let pts = [
            Point2::new(0.01, 0.0),
            Point2::new(-0.01, 0.0),
            Point2::new(0.0, 0.01),
            Point2::new(0.0, -0.01),
        ];
        let bytes = overlay_png(&frame, &map, &pts, Some(&c)).unwrap();
        let mut dec = png::Decoder::new(std::io::Cursor::new(&bytes[..]))
            .read_info()
            .unwrap();
        let mut buf = vec![0; dec.output_buffer_size().unwrap()];
        dec.next_frame(&mut buf).unwrap();
        let at = |col: usize, row: usize| &buf[3 * (row * 40 + col)..3 * (row * 40 + col) + 3];
        assert_eq!(at(30, 20), &[255, 40, 40], "a point");
        assert_eq!(at(0, 0), &[128, 128, 128], "far from both");
        let green = (0..40 * 40)
            .filter(|&i| buf[3 * i..3 * i + 3] == [40, 220, 40])
            .count();
        assert!(green > 40, "the circle is drawn: {green} px");
    }
}

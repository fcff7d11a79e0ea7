//! cyHair `.hair` files (Cem Yuksel's hair model format, www.cemyuksel.com/research/hairmodels).
//!
//! # Format
//! Little-endian. A 128-byte header, then up to five arrays in a fixed order, each present only
//! where its bit in the header's array flags is set:
//!
//! | offset | size | header field |
//! |-------:|-----:|--------------|
//! | 0  | 4  | signature, ASCII `HAIR` |
//! | 4  | 4  | u32 strand count |
//! | 8  | 4  | u32 point count (all strands) |
//! | 12 | 4  | u32 array flags: bit 0 segments, 1 points, 2 thickness, 3 transparency, 4 colours |
//! | 16 | 4  | u32 default segments per strand |
//! | 20 | 4  | f32 default thickness |
//! | 24 | 4  | f32 default transparency |
//! | 28 | 12 | f32 × 3 default colour |
//! | 40 | 88 | free text |
//!
//! Arrays: segments (u16 per strand), points (f32 × 3 per point), thickness (f32 per point),
//! transparency (f32 per point), colours (f32 × 3 per point). Strand *i* has `segments[i]`
//! segments (the header default without the array) and so `segments[i] + 1` points, stored
//! root to tip; an array that is absent falls back to its header default.
//!
//! # What the loader makes of it
//! - cyHair is Z-up by convention; points are turned to +Y up with [`z_up_to_y_up`].
//! - Thickness is the strand's diameter: it becomes
//!   [`Strands::widths`](crate::strands::Strands::widths).
//! - Opacity is per strand: `1 - transparency`, where a per-point transparency array gives the
//!   mean of `1 - t` over the strand's points.
//! - [`SceneDescription::strand_opacity_authored`] is true when the file has a transparency
//!   array or its default transparency is not 0 (cyHair's own default: a writer that never
//!   set it leaves 0). Likewise [`SceneDescription::strand_colors`] is filled when the file has
//!   a colour array or its default colour is not cyHair's default white `(1, 1, 1)`.
//! - A strand with 0 segments (a lone point) cannot be drawn; it is dropped with a warning.
//!
//! # Checks
//! The signature, reserved flag bits (5–31 must be 0), the presence of the points array, the
//! counts against [`LoadLimits`] and the file length against the length the header implies are
//! all checked before anything is allocated; then the segment counts must add up to the point
//! count, points must be finite, thickness finite and > 0, transparency in `[0, 1]` and colours
//! finite. Errors name the file and the byte offset of the bad value.

use super::{z_up_to_y_up, Error, LoadLimits, SceneDescription};
use glam::Vec3;
use std::fs::File;
use std::io::Read;
use std::path::Path;

/// Size of the header in bytes.
const HEADER_LEN: usize = 128;
const HAS_SEGMENTS: u32 = 1 << 0;
const HAS_POINTS: u32 = 1 << 1;
const HAS_THICKNESS: u32 = 1 << 2;
const HAS_TRANSPARENCY: u32 = 1 << 3;
const HAS_COLORS: u32 = 1 << 4;
const KNOWN_FLAGS: u32 = (1 << 5) - 1;

/// Load a `.hair` file. The file's length is checked against its header before the rest is
/// read.
pub fn load(path: &Path, limits: &LoadLimits) -> Result<SceneDescription, Error> {
    let io_error = |e: std::io::Error| Error::new(path, format!("cannot read the file: {e}"));
    let mut file = File::open(path).map_err(io_error)?;
    let len = file.metadata().map_err(io_error)?.len();
    let mut header = Vec::with_capacity(HEADER_LEN);
    (&mut file)
        .take(HEADER_LEN as u64)
        .read_to_end(&mut header)
        .map_err(io_error)?;
    let expected = Header::parse(&header, path, limits)?.file_len();
    check_len(len, expected, path)?;
    let expected = usize::try_from(expected)
        .map_err(|_| Error::new(path, "the file is too large for this machine"))?;
    let mut bytes = Vec::with_capacity(expected);
    bytes.extend_from_slice(&header);
    file.take((expected - HEADER_LEN) as u64)
        .read_to_end(&mut bytes)
        .map_err(io_error)?;
    parse(&bytes, path, limits)
}

/// Parse a whole `.hair` file held in memory; `path` names it in errors and warnings.
pub fn parse(bytes: &[u8], path: &Path, limits: &LoadLimits) -> Result<SceneDescription, Error> {
    let h = Header::parse(bytes, path, limits)?;
    check_len(bytes.len() as u64, h.file_len(), path)?;
    let hair_count = h.hair_count as usize;
    let point_count = h.point_count as usize;

    // The arrays, in file order; the length check above makes every `take` succeed.
    let mut rest = Arrays {
        bytes,
        offset: HEADER_LEN,
        path,
    };
    let segments = rest.take_if(h.has(HAS_SEGMENTS), 2 * hair_count)?;
    let points = rest.take(12 * point_count)?;
    let thickness = rest.take_if(h.has(HAS_THICKNESS), 4 * point_count)?;
    let transparency = rest.take_if(h.has(HAS_TRANSPARENCY), 4 * point_count)?;
    let colors = rest.take_if(h.has(HAS_COLORS), 12 * point_count)?;

    // Segments per strand (`i < hair_count`, and the segments array holds `hair_count` u16),
    // and the check that they add up, before allocating anything per strand.
    let segment_count = |i: usize| match &segments {
        Some((s, _)) => u64::from(u16::from_le_bytes([s[2 * i], s[2 * i + 1]])),
        None => u64::from(h.d_segments),
    };
    let total: u64 = (0..hair_count).map(|i| segment_count(i) + 1).sum();
    if total != u64::from(h.point_count) {
        let location = match &segments {
            Some((_, off)) => format!("byte {off}"),
            None => "byte 16".to_string(),
        };
        return Err(Error::at(
            path,
            location,
            format!(
                "the strands' segment counts imply {total} points, the header says {}",
                h.point_count
            ),
        ));
    }

    let opacity_authored = transparency.is_some() || h.d_transparency != 0.0;
    let colors_authored = colors.is_some() || h.d_color != [1.0; 3];
    let mut out = SceneDescription {
        strand_opacity_authored: opacity_authored,
        ..Default::default()
    };
    let s = &mut out.strands;
    s.points.reserve_exact(point_count);
    s.widths.reserve_exact(point_count);
    s.counts.reserve_exact(hair_count);
    s.opacities.reserve_exact(hair_count);
    if colors_authored {
        out.strand_colors.reserve_exact(point_count);
    }

    // Header defaults are checked only where they are used.
    let default_opacity = if transparency.is_none() {
        1.0 - unit_value(h.d_transparency, "default transparency", 24, path)?
    } else {
        1.0
    };
    let default_width = if thickness.is_none() {
        thickness_value(h.d_thickness, 20, path)?
    } else {
        0.0
    };
    let default_color = if colors.is_none() && colors_authored {
        color_value(h.d_color, 28, path)?
    } else {
        Vec3::ONE
    };

    let mut dropped = 0usize;
    let mut first = 0usize;
    for i in 0..hair_count {
        // At most `point_count` (the sum matched), so it fits usize and u32.
        let n = (segment_count(i) + 1) as usize;
        let range = first..first + n;
        first += n;
        if n < 2 {
            dropped += 1;
            continue;
        }
        let mut opacity_sum = 0.0f64;
        for p in range {
            let (x, y, z) = (
                f32_at(&points, 12 * p),
                f32_at(&points, 12 * p + 4),
                f32_at(&points, 12 * p + 8),
            );
            let point = Vec3::new(x, y, z);
            if !point.is_finite() {
                return Err(Error::at(
                    path,
                    format!("byte {}", points.1 + 12 * p),
                    format!("point {p} is not finite: ({x}, {y}, {z})"),
                ));
            }
            s.points.push(z_up_to_y_up(point));
            s.widths.push(match &thickness {
                Some(t) => thickness_value(f32_at(t, 4 * p), t.1 + 4 * p, path)?,
                None => default_width,
            });
            if let Some(t) = &transparency {
                let v = unit_value(f32_at(t, 4 * p), "transparency", t.1 + 4 * p, path)?;
                opacity_sum += f64::from(1.0 - v);
            }
            if colors_authored {
                out.strand_colors.push(match &colors {
                    Some(c) => {
                        let rgb = [0, 4, 8].map(|k| f32_at(c, 12 * p + k));
                        color_value(rgb, c.1 + 12 * p, path)?
                    }
                    None => default_color,
                });
            }
        }
        s.counts.push(n as u32);
        s.opacities.push(if transparency.is_some() {
            (opacity_sum / n as f64) as f32
        } else {
            default_opacity
        });
    }
    if dropped > 0 {
        out.warnings.push(format!(
            "{}: {dropped} strand(s) with 0 segments (a single point) dropped",
            path.display()
        ));
    }
    out.strands
        .validate()
        .map_err(|e| Error::new(path, e.to_string()))?;
    Ok(out)
}

/// The header's fields that matter.
struct Header {
    hair_count: u32,
    point_count: u32,
    flags: u32,
    d_segments: u32,
    d_thickness: f32,
    d_transparency: f32,
    d_color: [f32; 3],
}

impl Header {
    /// Read and check the header at the start of `bytes`: signature, flags, limits.
    fn parse(bytes: &[u8], path: &Path, limits: &LoadLimits) -> Result<Header, Error> {
        let Some(head) = bytes.get(..HEADER_LEN) else {
            return Err(Error::at(
                path,
                format!("byte {}", bytes.len()),
                format!(
                    "truncated: the file ends after {} bytes, inside the {HEADER_LEN}-byte header",
                    bytes.len()
                ),
            ));
        };
        if &head[..4] != b"HAIR" {
            return Err(Error::at(
                path,
                "byte 0",
                format!(
                    "not a cyHair file: the signature is {:?}, expected \"HAIR\"",
                    String::from_utf8_lossy(&head[..4])
                ),
            ));
        }
        let u32_at =
            |o: usize| u32::from_le_bytes([head[o], head[o + 1], head[o + 2], head[o + 3]]);
        let f32_at = |o: usize| f32::from_bits(u32_at(o));
        let h = Header {
            hair_count: u32_at(4),
            point_count: u32_at(8),
            flags: u32_at(12),
            d_segments: u32_at(16),
            d_thickness: f32_at(20),
            d_transparency: f32_at(24),
            d_color: [f32_at(28), f32_at(32), f32_at(36)],
        };
        if h.flags & !KNOWN_FLAGS != 0 {
            return Err(Error::at(
                path,
                "byte 12",
                format!(
                    "unknown array flags {:#x} (only bits 0-4 are defined)",
                    h.flags
                ),
            ));
        }
        if !h.has(HAS_POINTS) {
            return Err(Error::at(path, "byte 12", "the file has no points array"));
        }
        if h.hair_count as usize > limits.max_strands {
            return Err(Error::at(
                path,
                "byte 4",
                format!(
                    "the header claims {} strands, more than the limit of {}",
                    h.hair_count, limits.max_strands
                ),
            ));
        }
        if h.point_count as usize > limits.max_points {
            return Err(Error::at(
                path,
                "byte 8",
                format!(
                    "the header claims {} points, more than the limit of {}",
                    h.point_count, limits.max_points
                ),
            ));
        }
        Ok(h)
    }

    fn has(&self, flag: u32) -> bool {
        self.flags & flag != 0
    }

    /// The file length the counts and flags imply (at most about 2^37: no overflow in u64).
    fn file_len(&self) -> u64 {
        let (strands, points) = (u64::from(self.hair_count), u64::from(self.point_count));
        let per_point = [
            (HAS_POINTS, 12),
            (HAS_THICKNESS, 4),
            (HAS_TRANSPARENCY, 4),
            (HAS_COLORS, 12),
        ]
        .iter()
        .filter(|(flag, _)| self.has(*flag))
        .map(|(_, size)| size)
        .sum::<u64>();
        let segments = if self.has(HAS_SEGMENTS) {
            2 * strands
        } else {
            0
        };
        HEADER_LEN as u64 + segments + per_point * points
    }
}

fn check_len(len: u64, expected: u64, path: &Path) -> Result<(), Error> {
    if len < expected {
        Err(Error::at(
            path,
            format!("byte {len}"),
            format!("truncated: the header's counts and flags need {expected} bytes, the file has {len}"),
        ))
    } else if len > expected {
        Err(Error::at(
            path,
            format!("byte {expected}"),
            format!("the header's counts and flags need {expected} bytes, the file has {len} (trailing data)"),
        ))
    } else {
        Ok(())
    }
}

/// The arrays after the header, taken in file order.
struct Arrays<'a> {
    bytes: &'a [u8],
    offset: usize,
    path: &'a Path,
}

/// An array's bytes and its byte offset in the file.
type Array<'a> = (&'a [u8], usize);

impl<'a> Arrays<'a> {
    /// The next `len` bytes when `present`, else `None`.
    fn take_if(&mut self, present: bool, len: usize) -> Result<Option<Array<'a>>, Error> {
        present.then(|| self.take(len)).transpose()
    }

    /// The next `len` bytes.
    fn take(&mut self, len: usize) -> Result<Array<'a>, Error> {
        let start = self.offset;
        let array = start
            .checked_add(len)
            .and_then(|end| self.bytes.get(start..end))
            .ok_or_else(|| Error::at(self.path, format!("byte {start}"), "truncated array"))?;
        self.offset += len;
        Ok((array, start))
    }
}

/// The little-endian f32 at byte `o` of an array; `o + 4 <= array.len()` by construction
/// (indices come from counts the length check has matched to the array sizes).
fn f32_at(array: &Array, o: usize) -> f32 {
    let b = &array.0[o..o + 4];
    f32::from_le_bytes([b[0], b[1], b[2], b[3]])
}

fn thickness_value(t: f32, offset: usize, path: &Path) -> Result<f32, Error> {
    if t > 0.0 && t.is_finite() {
        Ok(t)
    } else {
        Err(Error::at(
            path,
            format!("byte {offset}"),
            format!("thickness must be finite and > 0, got {t}"),
        ))
    }
}

fn unit_value(t: f32, what: &str, offset: usize, path: &Path) -> Result<f32, Error> {
    if (0.0..=1.0).contains(&t) {
        Ok(t)
    } else {
        Err(Error::at(
            path,
            format!("byte {offset}"),
            format!("{what} must be in [0, 1], got {t}"),
        ))
    }
}

fn color_value(rgb: [f32; 3], offset: usize, path: &Path) -> Result<Vec3, Error> {
    let c = Vec3::from(rgb);
    if c.is_finite() {
        Ok(c)
    } else {
        Err(Error::at(
            path,
            format!("byte {offset}"),
            format!("colour is not finite: {c}"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_len_counts_each_array() {
        let h = Header {
            hair_count: 3,
            point_count: 10,
            flags: KNOWN_FLAGS,
            d_segments: 0,
            d_thickness: 1.0,
            d_transparency: 0.0,
            d_color: [1.0; 3],
        };
        assert_eq!(h.file_len(), 128 + 6 + 10 * 32);
    }
}

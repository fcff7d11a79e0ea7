//! Lat-long environment maps: OpenEXR (feature `exr`, the `exr` crate) and Radiance `.hdr`
//! (feature `hdr`, the `image` crate's decoder), returned as an [`Image`] of linear RGB floats
//! with row 0 at the top.
//!
//! - **OpenEXR**: the first layer that has `R`, `G` and `B` channels, in whatever order the file
//!   stores them and whatever their sample type (f16, f32 or u32, converted to f32), with any
//!   compression the `exr` crate decodes (it has all of OpenEXR's), except that DWAA/DWAB are
//!   refused unless [`LoadLimits::allow_dwa`] is set (the decoder can abort on a crafted file). Other
//!   channels (alpha, say) are ignored; a file with no such layer is an error that lists the
//!   channels it has. Every layer's data-window size is checked against
//!   [`LoadLimits::max_pixels`] from the headers, before any pixel is decoded.
//! - **Radiance**: RGBE with or without run-length encoding, standard orientation
//!   (`-Y h +X w`); the size is checked from the header before decoding.
//!
//! Texels that are negative, NaN or infinite (DWA compression leaves tiny negative values; an
//! overflowing f16 is infinite) are set to 0 silently: an environment map is a light source,
//! and a negative or infinite one would break importance sampling.

use super::{Error, Image, LoadLimits};
use std::path::Path;

/// Load an environment map by extension: `.exr` or `.hdr`, where its feature is on.
pub fn load(path: &Path, limits: &LoadLimits) -> Result<Image, Error> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    let _ = limits;
    match ext.as_str() {
        #[cfg(feature = "exr")]
        "exr" => load_exr(path, limits),
        #[cfg(feature = "hdr")]
        "hdr" => load_hdr(path, limits),
        known if ["exr", "hdr"].contains(&known) => Err(Error::new(
            path,
            format!("this build of igloo has no .{ext} loader (enable its cargo feature)"),
        )),
        _ => Err(Error::new(
            path,
            "unknown image format (expected .exr or .hdr)",
        )),
    }
}

/// Negative, NaN and infinite texels become 0.
fn clean(v: f32) -> f32 {
    if v.is_finite() && v > 0.0 {
        v
    } else {
        0.0
    }
}

fn check_size(width: usize, height: usize, path: &Path, limits: &LoadLimits) -> Result<(), Error> {
    match width.checked_mul(height) {
        Some(n)
            if n <= limits.max_pixels
                && width <= u32::MAX as usize
                && height <= u32::MAX as usize =>
        {
            Ok(())
        }
        _ => Err(Error::new(
            path,
            format!(
                "the image is {width} × {height} pixels, more than the limit of {} pixels",
                limits.max_pixels
            ),
        )),
    }
}

/// Load an OpenEXR file.
#[cfg(feature = "exr")]
pub fn load_exr(path: &Path, limits: &LoadLimits) -> Result<Image, Error> {
    let open = || {
        std::fs::File::open(path)
            .map(std::io::BufReader::new)
            .map_err(|e| Error::new(path, format!("cannot read the file: {e}")))
    };
    decode_exr(open()?, open()?, path, limits)
}

/// Decode an OpenEXR file held in memory; `path` names it in errors.
#[cfg(feature = "exr")]
pub fn parse_exr(bytes: &[u8], path: &Path, limits: &LoadLimits) -> Result<Image, Error> {
    decode_exr(
        std::io::Cursor::new(bytes),
        std::io::Cursor::new(bytes),
        path,
        limits,
    )
}

/// Check the headers (read from `headers`), then decode the pixels (read from `pixels`, the
/// same bytes from the start).
#[cfg(feature = "exr")]
fn decode_exr(
    headers: impl std::io::Read,
    pixels: impl std::io::Read + std::io::Seek,
    path: &Path,
    limits: &LoadLimits,
) -> Result<Image, Error> {
    use exr::prelude::{read, MetaData, ReadChannels, ReadLayers};
    let exr_error = |e: exr::error::Error| Error::new(path, format!("cannot decode OpenEXR: {e}"));
    let meta = MetaData::read_from_buffered(headers, false).map_err(exr_error)?;
    for h in &meta.headers {
        check_size(h.layer_size.x(), h.layer_size.y(), path, limits)?;
        use exr::compression::Compression::{DWAA, DWAB};
        if matches!(h.compression, DWAA(_) | DWAB(_)) && !limits.allow_dwa {
            return Err(Error::new(
                path,
                format!(
                    "{:?} compression is refused by default: the exr crate's DWA decoder trusts \
                     sizes in the file, and a crafted one aborts the process; re-save the map \
                     with ZIP or PIZ, or set LoadLimits::allow_dwa for files you trust",
                    h.compression
                ),
            ));
        }
    }
    let has_rgb = |h: &exr::meta::header::Header| {
        ["R", "G", "B"]
            .iter()
            .all(|name| h.channels.list.iter().any(|c| c.name == **name))
    };
    if !meta.headers.iter().any(has_rgb) {
        let found: Vec<String> = meta
            .headers
            .iter()
            .flat_map(|h| h.channels.list.iter().map(|c| c.name.to_string()))
            .collect();
        return Err(Error::new(
            path,
            format!(
                "no layer has R, G and B channels (channels: {})",
                found.join(", ")
            ),
        ));
    }

    struct Pixels {
        width: usize,
        data: Vec<[f32; 3]>,
    }
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgb_channels(
            |size, _| Pixels {
                width: size.x(),
                data: vec![[0.0; 3]; size.area()],
            },
            |p: &mut Pixels, at, (r, g, b): (f32, f32, f32)| {
                if let Some(px) = p.data.get_mut(at.y() * p.width + at.x()) {
                    *px = [clean(r), clean(g), clean(b)];
                }
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_buffered(pixels)
        .map_err(exr_error)?;
    let layer = image.layer_data;
    Ok(Image {
        width: layer.size.x() as u32,
        height: layer.size.y() as u32,
        pixels: layer.channel_data.pixels.data,
    })
}

/// Load a Radiance `.hdr` file.
#[cfg(feature = "hdr")]
pub fn load_hdr(path: &Path, limits: &LoadLimits) -> Result<Image, Error> {
    let file = std::fs::File::open(path)
        .map_err(|e| Error::new(path, format!("cannot read the file: {e}")))?;
    decode_hdr(std::io::BufReader::new(file), path, limits)
}

/// Decode a Radiance `.hdr` file held in memory; `path` names it in errors.
#[cfg(feature = "hdr")]
pub fn parse_hdr(bytes: &[u8], path: &Path, limits: &LoadLimits) -> Result<Image, Error> {
    decode_hdr(std::io::Cursor::new(bytes), path, limits)
}

#[cfg(feature = "hdr")]
fn decode_hdr(
    reader: impl std::io::BufRead,
    path: &Path,
    limits: &LoadLimits,
) -> Result<Image, Error> {
    use ::image::codecs::hdr::HdrDecoder;
    let hdr_error =
        |e: ::image::ImageError| Error::new(path, format!("cannot decode Radiance HDR: {e}"));
    let decoder = HdrDecoder::new(reader).map_err(hdr_error)?;
    let meta = decoder.metadata();
    check_size(meta.width as usize, meta.height as usize, path, limits)?;
    let rgb = ::image::DynamicImage::from_decoder(decoder)
        .map_err(hdr_error)?
        .into_rgb32f();
    Ok(Image {
        width: rgb.width(),
        height: rgb.height(),
        pixels: rgb.pixels().map(|p| p.0.map(clean)).collect(),
    })
}

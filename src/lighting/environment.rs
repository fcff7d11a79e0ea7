//! Lat-long environment maps: the light from infinitely far away, from an image.
//!
//! The convention is OpenEXR's, which UsdLux's DomeLight follows: +Y up at the top row;
//! longitude 0 toward +Z at the centre column, +π/2 toward +X, `u = 0` at longitude +π.
//!
//! For the igloo's faces a map is split in two when it is prepared. Its hottest texels (a sun:
//! up to 33,664 in the shared sunrise map against a mean of 0.47) become a few hundred
//! directional deltas of their exact power, which land in whichever face contains them; what
//! remains is smooth and is convolved once with a cone of one face's solid angle, at a working
//! resolution no finer than the cone needs, so one lookup at a face's centre gives the mean
//! over a face-sized region. A single texel lookup per face would alias: a face at `F = 256`
//! spans about 9°, dozens of texels of a 1k map.
//!
//! Rays that escape to the environment (a camera's background, a Monte Carlo reference's
//! rays) see the map itself: [`EnvironmentMap::radiance`] reads the image as given, at its full
//! resolution, filtered bilinearly (wrapping in longitude, clamped at the poles). The map keeps
//! that one full-resolution copy besides its working-resolution smooth part.

use super::add_delta;
use crate::igloo::Layout;
use crate::projection::Frame;
use crate::visibility::PointKind;
use crate::Error;
use glam::{Mat3, Vec3};
use std::f32::consts::{PI, TAU};

/// A lat-long environment map prepared for one igloo resolution: hot texels as directional
/// deltas, the rest convolved with a cone of one face's solid angle.
#[derive(Clone, Debug)]
pub struct EnvironmentMap {
    /// The smooth part, convolved, at the working resolution.
    smooth: LatLong,
    /// Map-space direction and power (`∫ L dω` over the texels it stands for).
    hot: Vec<(Vec3, Vec3)>,
    /// Map space to world space (a rotation).
    to_world: Mat3,
    /// World space to map space.
    to_map: Mat3,
    /// Total power `∫ L dω` over the sphere, for tests and statistics.
    power: Vec3,
    /// The map as given, at its full resolution (negative and non-finite texels as 0), for
    /// [`EnvironmentMap::radiance`].
    full: LatLong,
}

/// How many hot directions a map keeps at most.
const MAX_HOT: usize = 512;
/// A texel is hot when its luminance exceeds this many times the map's mean.
const HOT_FACTOR: f32 = 24.0;
/// The resolution the smooth part is convolved at: the cone spans about this many texels.
const TEXELS_PER_CONE_RADIUS: f32 = 4.0;

impl EnvironmentMap {
    /// Prepare a lat-long map of `width x height` linear RGB texels (row 0 at the top; OpenEXR's
    /// and UsdLux's convention, see the module docs) for layouts of `faces_per_hemisphere`
    /// faces. `to_world` turns map directions into world directions (a rotation; identity when
    /// the map's +Y is the world's up). Negative and non-finite texels count as 0.
    pub fn new(
        width: usize,
        height: usize,
        texels: &[Vec3],
        to_world: Mat3,
        faces_per_hemisphere: usize,
    ) -> Result<EnvironmentMap, Error> {
        if width == 0 || height == 0 || width.checked_mul(height) != Some(texels.len()) {
            return Err(Error::invalid(format!(
                "environment map: {} texels for {width} x {height}",
                texels.len()
            )));
        }
        if faces_per_hemisphere == 0 {
            return Err(Error::invalid("environment map: zero faces per hemisphere"));
        }
        let gram = to_world.transpose() * to_world;
        let orthonormal = (gram - Mat3::IDENTITY)
            .to_cols_array()
            .iter()
            .all(|e| e.abs() < 1e-3);
        if !(to_world.is_finite() && orthonormal && to_world.determinant() > 0.0) {
            return Err(Error::invalid(
                "environment map: to_world must be a rotation",
            ));
        }
        let clean = |c: Vec3| {
            if c.is_finite() {
                c.max(Vec3::ZERO)
            } else {
                Vec3::ZERO
            }
        };
        let mut full = LatLong {
            width,
            height,
            texels: texels.iter().map(|&c| clean(c)).collect(),
        };
        // Cone of one face's solid angle: 2π (1 - cos α) = 2π / F.
        let cos_alpha = 1.0 - 1.0 / faces_per_hemisphere as f32;
        let alpha = cos_alpha.acos();
        let power = full.power();
        let mean_lum = luminance(power) / (4.0 * PI);
        // Hot texels become deltas, found at the map's full resolution and merged per coarse
        // cell of about 0.6 of the cone's radius; only the brightest MAX_HOT cells are split
        // off, the others stay in the smooth part. A delta's direction is the luminance-weighted
        // mean of its texels' own: found on a coarser map, it moved by up to half a coarse
        // texel, which for a sun low over the ground is a large change in its cosine.
        let mut hot = Vec::new();
        // The hot texels split off, with their values, to give back to `full` once the smooth
        // part is made without them.
        let mut split = Vec::new();
        if mean_lum > 0.0 {
            let cell = (alpha * 0.6).max(TAU / full.width as f32);
            let cells_x = ((TAU / cell) as usize).max(1);
            let cells_y = ((PI / cell) as usize).max(1);
            let mut cells: std::collections::BTreeMap<usize, (Vec3, Vec3)> = Default::default();
            let mut hot_texels = Vec::new();
            for y in 0..full.height {
                let omega = full.row_solid_angle(y);
                for x in 0..full.width {
                    let c = full.texels[y * full.width + x];
                    if luminance(c) > HOT_FACTOR * mean_lum {
                        let p = c * omega;
                        let key = (y * cells_y / full.height) * cells_x + x * cells_x / full.width;
                        let e = cells.entry(key).or_insert((Vec3::ZERO, Vec3::ZERO));
                        e.0 += full.direction(x, y) * luminance(p);
                        e.1 += p;
                        hot_texels.push((key, y * full.width + x));
                    }
                }
            }
            let mut ranked: Vec<(usize, (Vec3, Vec3))> = cells.into_iter().collect();
            ranked.sort_by(|a, b| {
                luminance(b.1 .1)
                    .total_cmp(&luminance(a.1 .1))
                    .then(a.0.cmp(&b.0))
            });
            ranked.truncate(MAX_HOT);
            let kept: std::collections::BTreeSet<usize> = ranked.iter().map(|r| r.0).collect();
            for (key, i) in hot_texels {
                if kept.contains(&key) {
                    split.push((i, std::mem::take(&mut full.texels[i])));
                }
            }
            hot = ranked
                .into_iter()
                .map(|(_, (d, p))| (d.try_normalize().unwrap_or(Vec3::Y), p))
                .collect();
        }
        // The smooth part at a working resolution no finer than the cone needs (and no finer
        // than given).
        let want_width = ((TAU / alpha) * TEXELS_PER_CONE_RADIUS) as usize;
        let want_width = want_width.max(16);
        let base = if full.width > 2 * want_width {
            full.resampled(want_width, (want_width / 2).max(1))
        } else {
            full.clone()
        };
        for (i, c) in split {
            full.texels[i] = c;
        }
        Ok(EnvironmentMap {
            smooth: base.cone_filtered(cos_alpha),
            hot,
            to_world,
            to_map: to_world.transpose(),
            power,
            full,
        })
    }

    /// The smooth part's mean radiance over a face-sized cone around world direction `d`.
    pub fn smooth(&self, d: Vec3) -> Vec3 {
        let (u, v) = lat_long_uv(self.to_map * d);
        self.smooth.bilinear(u.into(), v.into())
    }

    /// The map's mean radiance in each face (`F` values per hemisphere, as
    /// [`super::Lighting::incident`] orders them) for the frame `frame`: the smooth part at each
    /// face's centre, plus the hot deltas in the faces that hold them.
    pub(super) fn faces_into(
        &self,
        layout: &Layout,
        frame: &Frame,
        hemispheres: usize,
        out: &mut [Vec3],
    ) {
        let faces = layout.faces();
        let f = faces.len();
        for h in 0..hemispheres {
            for (o, g) in out[h * f..(h + 1) * f].iter_mut().zip(faces) {
                *o = self.smooth(frame.to_world(g.direction, h));
            }
        }
        let kind = if hemispheres == 2 {
            PointKind::Strand { strand: None }
        } else {
            PointKind::Surface
        };
        for &(dir, power) in &self.hot {
            add_delta(layout, frame, kind, self.to_world * dir, power, out);
        }
    }

    /// The radiance from world direction `d` as the map gives it: the image passed to
    /// [`EnvironmentMap::new`] at its full resolution, filtered bilinearly between texel centres
    /// (wrapping across the seam at `u = 0`, clamped within half a texel of the poles), so a
    /// texel's centre gives the texel. What a ray that escapes to the environment sees: a
    /// camera's background, a Monte Carlo reference's rays. Neither the prefiltering nor the
    /// split into hot deltas, which are for the faces, show in it.
    pub fn radiance(&self, d: Vec3) -> Vec3 {
        // In double precision: at a 4k map's scale, a single-precision longitude moves the
        // filter's weights by a few thousandths.
        let m = self.to_map.as_dmat3() * d.as_dvec3();
        let longitude = m.x.atan2(m.z);
        let latitude = m.y.atan2(m.x.hypot(m.z));
        let u = (std::f64::consts::PI - longitude) / std::f64::consts::TAU;
        let v = 0.5 - latitude / std::f64::consts::PI;
        self.full.bilinear(u, v)
    }

    /// Multiply every texel by `factor` (a UsdLux dome's intensity × colour).
    pub fn scale(&mut self, factor: Vec3) {
        let factor = factor.max(Vec3::ZERO);
        self.smooth.texels.iter_mut().for_each(|t| *t *= factor);
        self.full.texels.iter_mut().for_each(|t| *t *= factor);
        self.hot.iter_mut().for_each(|h| h.1 *= factor);
        self.power *= factor;
    }

    /// The map's total power `∫ L dω` over the sphere.
    pub fn power(&self) -> Vec3 {
        self.power
    }

    /// How many hot texel groups were split off as directional deltas.
    pub fn hot_count(&self) -> usize {
        self.hot.len()
    }
}

/// Rec. 709 luminance.
pub fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

/// Map-space direction to lat-long `(u, v)` in `[0, 1]²` (OpenEXR's convention).
pub fn lat_long_uv(d: Vec3) -> (f32, f32) {
    let d = d.normalize_or(Vec3::Y);
    let longitude = d.x.atan2(d.z);
    let latitude = d.y.clamp(-1.0, 1.0).asin();
    ((PI - longitude) / TAU, (0.5 * PI - latitude) / PI)
}

/// Lat-long `(u, v)` to a map-space unit direction (OpenEXR's convention).
pub fn lat_long_direction(u: f32, v: f32) -> Vec3 {
    let longitude = PI - TAU * u;
    let latitude = 0.5 * PI - PI * v;
    let (sl, cl) = latitude.sin_cos();
    let (sp, cp) = longitude.sin_cos();
    Vec3::new(cl * sp, sl, cl * cp)
}

#[derive(Clone, Debug)]
struct LatLong {
    width: usize,
    height: usize,
    texels: Vec<Vec3>,
}

impl LatLong {
    /// Bilinear between texel centres at `(u, v)`: wrapping in `u` (longitude), clamped in `v`
    /// (latitude), so the poles' rows hold their values out to the poles.
    fn bilinear(&self, u: f64, v: f64) -> Vec3 {
        let x = u * self.width as f64 - 0.5;
        let y = (v * self.height as f64 - 0.5).clamp(0.0, (self.height - 1) as f64);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        let w = self.width as i64;
        // NaN directions land on texel 0 (an `as` cast saturates), never out of bounds.
        let x0 = (x0 as i64).rem_euclid(w) as usize;
        let x1 = (x0 + 1) % self.width;
        let y0 = (y0 as usize).min(self.height - 1);
        let y1 = (y0 + 1).min(self.height - 1);
        let t = |x: usize, y: usize| self.texels[y * self.width + x];
        let top = t(x0, y0) * (1.0 - fx) + t(x1, y0) * fx;
        let bottom = t(x0, y1) * (1.0 - fx) + t(x1, y1) * fx;
        top * (1.0 - fy) + bottom * fy
    }

    fn direction(&self, x: usize, y: usize) -> Vec3 {
        lat_long_direction(
            (x as f32 + 0.5) / self.width as f32,
            (y as f32 + 0.5) / self.height as f32,
        )
    }

    /// Solid angle of one texel of row `y`.
    fn row_solid_angle(&self, y: usize) -> f32 {
        let lat = |y: f32| 0.5 * PI - PI * y / self.height as f32;
        (lat(y as f32).sin() - lat(y as f32 + 1.0).sin()) * TAU / self.width as f32
    }

    fn power(&self) -> Vec3 {
        (0..self.height)
            .map(|y| {
                self.texels[y * self.width..(y + 1) * self.width]
                    .iter()
                    .sum::<Vec3>()
                    * self.row_solid_angle(y)
            })
            .sum()
    }

    /// A coarser map of `width x height`: each texel the solid-angle-weighted mean of the
    /// texels whose centres fall in it (any sizes; a box filter).
    fn resampled(&self, width: usize, height: usize) -> LatLong {
        let mut sum = vec![Vec3::ZERO; width * height];
        let mut weight = vec![0f32; width * height];
        for y in 0..self.height {
            let omega = self.row_solid_angle(y);
            let ty = y * height / self.height;
            for x in 0..self.width {
                let i = ty * width + x * width / self.width;
                sum[i] += self.texels[y * self.width + x] * omega;
                weight[i] += omega;
            }
        }
        LatLong {
            width,
            height,
            texels: sum
                .iter()
                .zip(&weight)
                .map(|(&s, &w)| if w > 0.0 { s / w } else { Vec3::ZERO })
                .collect(),
        }
    }

    /// The mean over a cone of `cos α` around each texel centre, by solid angle, at this
    /// resolution.
    fn cone_filtered(&self, cos_alpha: f32) -> LatLong {
        let alpha = cos_alpha.acos();
        let dirs: Vec<Vec3> = (0..self.height)
            .flat_map(|y| (0..self.width).map(move |x| (x, y)))
            .map(|(x, y)| self.direction(x, y))
            .collect();
        let omegas: Vec<f32> = (0..self.height).map(|y| self.row_solid_angle(y)).collect();
        let row_lat = |y: usize| 0.5 * PI - PI * (y as f32 + 0.5) / self.height as f32;
        let texel_lat = PI / self.height as f32;
        let mut out = Vec::with_capacity(self.texels.len());
        for yc in 0..self.height {
            let lat_c = row_lat(yc);
            for xc in 0..self.width {
                let c = dirs[yc * self.width + xc];
                let (mut sum, mut weight) = (Vec3::ZERO, 0.0f32);
                let reach = (alpha / texel_lat) as usize + 2;
                for y in yc.saturating_sub(reach)..(yc + reach + 1).min(self.height) {
                    let lat = row_lat(y);
                    // Longitude window of the cone at this latitude (the whole row near a pole).
                    let denom = lat.cos() * lat_c.cos();
                    let cos_dphi = if denom > 1e-6 {
                        (cos_alpha - lat.sin() * lat_c.sin()) / denom
                    } else {
                        -1.0
                    };
                    let half = if cos_dphi <= -1.0 {
                        self.width
                    } else if cos_dphi >= 1.0 {
                        1
                    } else {
                        ((cos_dphi.acos() / TAU) * self.width as f32) as usize + 2
                    };
                    let row = &self.texels[y * self.width..(y + 1) * self.width];
                    let drow = &dirs[y * self.width..(y + 1) * self.width];
                    let mut visit = |x: usize| {
                        if drow[x].dot(c) >= cos_alpha {
                            sum += row[x] * omegas[y];
                            weight += omegas[y];
                        }
                    };
                    if 2 * half + 1 >= self.width {
                        (0..self.width).for_each(&mut visit);
                    } else {
                        let w = self.width as i64;
                        for k in -(half as i64)..=half as i64 {
                            visit((xc as i64 + k).rem_euclid(w) as usize);
                        }
                    }
                }
                out.push(if weight > 0.0 {
                    sum / weight
                } else {
                    self.texels[yc * self.width + xc]
                });
            }
        }
        LatLong {
            width: self.width,
            height: self.height,
            texels: out,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{total_power, Environment, Lighting};
    use super::*;
    use crate::igloo::LayoutParams;
    use crate::visibility::{Options, ShadingPoint};

    #[test]
    fn lat_long_convention_follows_openexr() {
        // Longitude 0 (+Z) at the centre column, +π/2 (+X) at u = 0.25, top row +Y.
        let close = |a: Vec3, b: Vec3| (a - b).length() < 1e-5;
        assert!(close(lat_long_direction(0.5, 0.5), Vec3::Z));
        assert!(close(lat_long_direction(0.25, 0.5), Vec3::X));
        assert!(close(lat_long_direction(0.75, 0.5), Vec3::NEG_X));
        assert!(close(lat_long_direction(0.3, 0.0), Vec3::Y));
        for &(u, v) in &[(0.1f32, 0.3f32), (0.7, 0.8), (0.45, 0.55)] {
            let (u2, v2) = lat_long_uv(lat_long_direction(u, v));
            assert!((u - u2).abs() < 1e-5 && (v - v2).abs() < 1e-5);
        }
    }

    /// A map with a smooth gradient and a tiny very bright spot: the power per hemisphere is
    /// kept, the spot becomes a delta, and the smooth part is close to the gradient.
    #[test]
    fn environment_map_keeps_power_and_splits_hot_texels() {
        let (w, h) = (256usize, 128usize);
        let sun = Vec3::new(0.5, 0.6, -0.3).normalize();
        let mut texels = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let d =
                    lat_long_direction((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
                let mut c = Vec3::splat(1.0 + d.y);
                if d.dot(sun) > 0.9995 {
                    c += Vec3::new(5000.0, 4000.0, 3000.0);
                }
                texels.push(c);
            }
        }
        let map = EnvironmentMap::new(w, h, &texels, Mat3::IDENTITY, 256).unwrap();
        assert!(
            map.hot_count() >= 1 && map.hot_count() <= 8,
            "{}",
            map.hot_count()
        );
        let lighting = Lighting {
            environment: Environment::Map(Box::new(map.clone())),
            ..Default::default()
        };
        let layout = Layout::new(LayoutParams::new(256)).unwrap();
        let s = ShadingPoint::strand(Vec3::ZERO, Vec3::new(0.1, 0.2, 0.9).normalize(), None);
        let got = total_power(&layout, s, &lighting);
        let want = map.power();
        assert!(
            ((got - want) / want).abs().max_element() < 0.01,
            "{got} vs {want}"
        );
        // The smooth part alone (away from the sun) follows the gradient.
        for d in [
            Vec3::Y,
            Vec3::NEG_Y,
            Vec3::X,
            Vec3::new(0.0, 0.5, -0.8).normalize(),
        ] {
            let l = map.smooth(d).x;
            assert!((l - (1.0 + d.y)).abs() < 0.02, "{d}: {l}");
        }
        // The sun's face holds its power.
        let up = ShadingPoint::surface(Vec3::ZERO, sun);
        let mut out = vec![Vec3::ZERO; 256];
        lighting
            .incident(&layout, up, &Options::default(), &mut out)
            .unwrap();
        let brightest = out.iter().map(|c| c.x).fold(0.0, f32::max);
        assert!(brightest > 20.0, "{brightest}");
    }

    /// Odd-sized maps are resampled, not filtered at full size (which took seconds).
    #[test]
    fn odd_sized_maps_prepare_quickly() {
        let (w, h) = (1001usize, 500usize);
        let texels: Vec<Vec3> = (0..w * h)
            .map(|i| Vec3::splat(1.0 + (i % 7) as f32 * 0.01))
            .collect();
        let t = std::time::Instant::now();
        let map = EnvironmentMap::new(w, h, &texels, Mat3::IDENTITY, 16).unwrap();
        assert!(t.elapsed().as_secs_f32() < 5.0, "{:?}", t.elapsed());
        let mean = map.power().x / (4.0 * PI);
        assert!((mean - 1.03).abs() < 0.01, "{mean}");
        // A shear is not a rotation.
        let shear = Mat3::from_cols(Vec3::X, Vec3::new(0.5, 1.0, 0.0), Vec3::Z);
        assert!(EnvironmentMap::new(4, 2, &[Vec3::ONE; 8], shear, 16).is_err());
    }
}

//! A cache of lit visibility for hosts that take many samples per pixel.
//!
//! A pixel's samples, and its neighbours', land a fraction of a pixel apart, where the igloo's
//! answer changes little against its own error. The cache answers them from *records*: the
//! visibility of every face times the light arriving in it, computed once at fixed points and
//! reused by every sample near one.
//!
//! - **On strands** records lie along each whole strand, `k + 1` of them evenly spaced by arc
//!   length from root to tip with `k = ⌈length / spacing⌉`, each on the segment it falls on and
//!   with that segment's tangent; a sample reads one of the two it lies between, picked with
//!   its weight by a hash of the sample, so that over a pixel's samples the two blend (before
//!   the tip, where the two differ, from records of a finer spacing), or with
//!   [`CacheOptions::strand_blend`] shades both and blends them where they differ. With
//!   [`CacheOptions::strand_contrast`] above 0 strand records lie first on a world-space lattice
//!   shared by all strands: a record at a vertex is the answer at the strand point nearest it,
//!   and a sample reads one corner of its lattice cell, picked by the corner's trilinear
//!   weight, unless the cell's 8 records differ by more than `strand_contrast`. Strands are
//!   thinner than a pixel, so a lattice shares records between strands where records along
//!   each would not be (fur, sparse hair at a few pixels a strand); at the surface of dense
//!   hair it is wrong (see the option). A record keeps, per bin of azimuthally adjacent faces
//!   of one ring (at most [`CacheOptions::azimuth_bins`] a ring), the mean of `V · L` over the
//!   bin, and with [`CacheOptions::keep_visibility`] (for a fiber's light between fibers) the
//!   means of `V` and `√V` over each two adjacent bins of a ring; what
//!   depends on the eye and on the sample's own tangent (the fiber or Kajiya-Kay lobe) is
//!   evaluated per sample over the bins, as directions, instead of over the faces. A bin's
//!   direction is its faces' mean, but in the record's 8 brightest bins the mean azimuth of
//!   their light: a small light (an area light far off, a sun) lights a bin from where it is,
//!   and the fiber's narrow lobes see it there.
//! - **On a triangle** records lie on a barycentric lattice of the given spacing; a sample
//!   interpolates the three records of its lattice cell, or, where they differ by more than
//!   [`CacheOptions::contrast`], those of a finer lattice. A record keeps the vector irradiance
//!   `Σ V L ∫ω dω` per colour channel, which gives a Lambert surface's irradiance for any
//!   shading normal near the record's (`E(n) = n · E⃗`): an interpolated normal shades smooth.
//!   Its igloo has [`CacheOptions::surface_face_factor`] times the layout's faces: a record's
//!   discretization is shared by every sample that reads it, where a query per sample's
//!   averages out over a pixel's samples.
//!
//! A record depends only on its key (the spacing's power-of-two level, the lattice vertex, or
//! the strand and the step along it, or a surface's triangle, side and lattice index) and on
//! what the cache was built with, never on the sample that asked first: records are filled on
//! demand by whichever thread meets them, and the image is the same for any thread count, tile
//! order or sample order. The spacing is the host's (typically the pixel's footprint at the
//! primitive's distance), rounded down to a power of two so that samples at similar footprints
//! share records.
//!
//! Records are kept compact (the `store` module): a strand record's values in 8 bits each (4 for the
//! spread of `V`), rounded up or down at random with the odds that keep each in expectation,
//! about 320 bytes at the default 256 faces and 8 bins a ring under white light; a surface
//! record in 24. Memory is bounded by [`CacheOptions::max_bytes`]: past it, records are
//! computed for the sample that needs them and not kept (slower, and the same image).

use crate::hash;
use crate::igloo::{Layout, LayoutParams, MAX_FACES};
use crate::lighting::Lighting;
use crate::primitives::{PointKind, Segment, ShadingPoint};
use crate::projection::Frame;
use crate::query::{Options, Workspace};
use crate::scene::{face_directions_into, Scene, WorldFace};
use crate::shading::{light_through_hair, Material};
use crate::Error;
use glam::Vec3;
use std::f32::consts::PI;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use store::{Key, Store};

mod store;

/// How a [`Cache`] places and keeps its records.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CacheOptions {
    /// At most this many bins per ring in a strand record: a ring's faces are merged, adjacent
    /// ones in azimuth, into bins of equal count (the faces themselves where the ring has no
    /// more). Bins are what a strand sample's material is evaluated over, each as one
    /// direction; a sample's tangent is in general not its record's, so the bins should be
    /// small enough for the material's lobes. At 256 faces, under an area light behind the
    /// hair (the fiber's narrow forward lobe), 4 a ring came out 1.3 to 1.7 times the
    /// per-sample query's image error, 8 (the default) 1.1 to 1.2 times, 16 1.0 times with
    /// 1.5 times the memory of 8; a light in front was as good at 4.
    pub azimuth_bins: u32,
    /// The memory the records may take, in bytes; past it records are computed and not kept.
    pub max_bytes: usize,
    /// Where the three records a surface sample reads differ by more than this fraction of
    /// the brightest (sharp shadows: a sun's through the hair, contact shadows), the sample
    /// reads a lattice of half the spacing instead, down to `refine` halvings (at most
    /// [`MAX_REFINE`]). Surface records are cheap (a ground point's query costs a fraction of a
    /// strand point's, and a record 24 bytes). A strand sample refines in the same way only in
    /// its strand's last interval, before the tip, where the light changes fastest along the
    /// strand (elsewhere refining cost up to twice the time for a fifth less error).
    pub contrast: f32,
    /// See `contrast`; 0 never refines.
    pub refine: u32,
    /// Surface records are computed on an igloo of this many times the layout's faces (1 to
    /// [`MAX_SURFACE_FACE_FACTOR`]; the product at most [`crate::igloo::MAX_FACES`]). A
    /// per-sample query's discretization differs from one sample to the next (each point's
    /// frame is turned by a hash), so over a pixel's samples it averages out; a record's is
    /// shared by every sample that reads it, and stays. A surface record is cheap (24 bytes
    /// whatever its faces, and a ground point's query a fraction of a strand point's) and
    /// serves many samples, so it can afford a finer igloo. At 120x90 and 16 spp against
    /// converged Embree images, the built-in ball (a query per sample, at the layout's faces,
    /// in brackets): under AO 1 gave 0.00109 (0.00085), 2 0.00098, 4 (the default) 0.00088,
    /// 8 0.00085; under the area light 1 gave 0.00252 (0.0024), 4 0.00184, 8 0.00174; the
    /// curly ball under the area light 0.00253 and 0.00216 at 4 (0.0022); for 5% to 30% more
    /// time at 4. Strand records gained little from a finer igloo: at twice the faces (with
    /// surface records at twice too) the image's upper part, mostly hair, went from 0.00140 to
    /// 0.00137.
    pub surface_face_factor: u32,
    /// Where the 8 lattice records around a strand sample differ by more than this fraction
    /// of the brightest, the sample reads records along its own strand instead: 0 (the
    /// default) reads along the strand always and never the lattice, `f32::INFINITY` reads
    /// the lattice always. Lattice records are shared by every strand near them: on fur at
    /// 180x122 the lattice took 3.7 s against 22 s along the strands, for about the same
    /// error. At the surface of dense hair the light falls off within a few strands' widths
    /// and a neighbour's record is not the sample's: on straight.hair the lattice's error was 5
    /// times that along the strands. No threshold told the two apart (0.3 to 0.85 fell back
    /// on fur nearly everywhere, and let straight.hair's error rise at 0.7).
    pub strand_contrast: f32,
    /// Where the two records along its strand that a strand sample lies between differ by
    /// more than this fraction of the brighter, it shades both and blends them by its weight;
    /// elsewhere it reads one, picked by a hash of the sample with its weight, which over a
    /// pixel's samples blends the two as well, at the cost of one shading a sample.
    /// `f32::INFINITY` (the default) always picks and reads only the picked record. Blending
    /// removes the picks' part of the error at the cost of a second shading: at 120x90 and 16
    /// spp against converged Embree images, 0.05 took the built-in ball's error under AO from
    /// 0.0016 to 0.0015 (a query per sample: 0.00125) and straight.hair's from 0.00097 to
    /// 0.00090 (0.00074), for 4% and 12% more time; 0 (blend always) gave the same, 0.15 half
    /// the gain. With the fiber, whose error there is the igloo's own (under the area light
    /// 0.0055, a query per sample 0.0051), it changed nothing, and its shading is costly:
    /// 720x486 at 16 spp under the area light took 97 s instead of 68.
    pub strand_blend: f32,
    /// Where the two records of an interval along a strand before its last differ by more
    /// than this fraction of the brighter, a sample in it reads records of half the spacing
    /// instead, down to `refine` halvings, as one in the last interval does where they differ
    /// by more than `contrast`. `f32::INFINITY` (the default) refines only the last interval.
    /// Along a strand the light varies within a record's spacing where the strand passes
    /// others: at 120x90 and 16 spp under AO, with `strand_blend` 0.05, 0.4 took
    /// straight.hair's error from 0.00090 to 0.00081 (a query per sample 0.00074) for 23% more
    /// time and 37% more memory, and the built-in ball's from 0.00151 to 0.00149 (0.00125) in
    /// the same time; 0.2 gave 0.00080 and 0.00146 for 60% and 40% more time, 0.6 0.00082 and
    /// no change. Under the area light with the fiber, where the error is the igloo's own, it
    /// changed nothing and took 8% (0.6) to 20% (0.4) more time.
    pub strand_refine: f32,
    /// What the hair's fibers pass on forward of the light they meet, per colour channel
    /// ([`crate::Fiber::mean_albedos`]'s first): surface records receive each face's light
    /// through the hair as [`crate::shading::light_through_hair`] gives it. 0 (the default):
    /// the hair dims the light to surfaces as grey occluders. Strand records are not
    /// changed: a fiber's light between fibers is its own.
    pub hair_forward: Vec3,
    /// Strand records keep the visibility apart from the light (the mean `V` and mean `√V`
    /// over each two adjacent bins of a ring), which a fiber's light between fibers needs
    /// ([`crate::Fiber::multiple_scattering`]): about two values a bin instead of one under
    /// white light, four instead of three under coloured light. A bin's light scattered once
    /// stays its own `V · L`; its light passed between fibers takes its pair's `V` (a pair
    /// per bin instead gave the same error under the area light and the sky for a third more
    /// memory). Off, records keep `V · L` alone and every strand sample is shaded as if
    /// it scattered the light once (a fiber then receives only the light that passes the
    /// hair). On by default; turn it off when no strand material needs it (Kajiya-Kay hair,
    /// ambient occlusion).
    pub keep_visibility: bool,
}

impl Default for CacheOptions {
    fn default() -> Self {
        CacheOptions {
            azimuth_bins: 8,
            max_bytes: 1 << 30,
            contrast: 0.2,
            refine: 2,
            surface_face_factor: 4,
            strand_contrast: 0.0,
            strand_blend: f32::INFINITY,
            strand_refine: f32::INFINITY,
            hair_forward: Vec3::ZERO,
            keep_visibility: true,
        }
    }
}

/// What a [`Cache`] holds and how often it was asked, at the time of the call.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CacheStats {
    /// Records kept.
    pub records: usize,
    /// Their memory, in bytes: the arenas that hold the records (with the part of their last
    /// chunks not yet filled) and the tables that find them.
    pub bytes: usize,
    /// Samples answered.
    pub lookups: u64,
    /// Records computed (kept or, past the budget, not).
    pub computed: u64,
    /// Records computed past the budget and not kept.
    pub dropped: u64,
}

/// A strand sample: the segment it lies on and where.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StrandSample {
    /// The segment's index in the scene's strands, in their order (strand by strand, root to
    /// tip, as [`crate::Strands::segments`] gives them).
    pub segment: u32,
    /// Where along the segment, `0..=1` from its first point to its second. With `segment` it
    /// also picks the corner the sample reads.
    pub u: f32,
    /// Record spacing wanted here, world units (e.g. the pixel's footprint).
    pub spacing: f32,
}

/// A surface sample: the triangle it lies on and where.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceSample {
    /// The host's id of the triangle: two samples with the same id must give the same corners.
    pub triangle: u64,
    /// The triangle's corners, world space.
    pub corners: [Vec3; 3],
    /// The sample's position on the triangle.
    pub point: Vec3,
    /// Its unit shading normal, on the side being shaded.
    pub normal: Vec3,
    /// Record spacing wanted here, world units.
    pub spacing: f32,
}

/// A bin of a strand record in the local frame: a run of adjacent faces of one ring.
#[derive(Clone, Copy, Debug)]
struct Bin {
    direction: Vec3,
    solid_angle: f32,
    vector_integral: Vec3,
    sine_integral: f32,
    ring: u32,
    /// The pair of adjacent bins of its ring it shares its visibility with, numbered over
    /// the hemisphere ([`CacheOptions::keep_visibility`]).
    pair: u32,
    /// Half its extent in azimuth, radians (0 for a bin of one face).
    half_extent: f32,
}

/// Per-thread scratch of a [`Cache`]'s lookups.
#[derive(Debug, Default)]
pub struct CacheScratch {
    ws: Workspace,
    visibility: Vec<f32>,
    incident: Vec<Vec3>,
    faces: Vec<WorldFace>,
    bins: Vec<WorldFace>,
    radiance: Vec<Vec3>,
    bin_visibility: Vec<f32>,
    /// Each bin's mean `√V`.
    bin_root: Vec<f32>,
    /// `radiance` times `bin_visibility`, for [`Cache::strand_light`].
    folded: Vec<Vec3>,
    stack: Vec<u32>,
    /// The bytes of the records a lookup reads.
    records: Vec<u8>,
}

/// Spacings are rounded down to `2^level`; levels outside this range are clamped (refined
/// levels go at most [`MAX_REFINE`] below).
const LEVELS: std::ops::RangeInclusive<i32> = -40..=40;
/// The most halvings of the spacing [`CacheOptions::refine`] may ask for.
pub const MAX_REFINE: u32 = 8;
/// The largest [`CacheOptions::surface_face_factor`].
pub const MAX_SURFACE_FACE_FACTOR: u32 = 16;
/// At most this many records along one triangle edge.
const MAX_STEPS: u32 = 1 << 16;

/// The scene's strands as the cache walks them: per segment (in input order) its strand, its
/// geometry and the arc length at its first point; per strand its first segment.
struct StrandIndex {
    segments: Vec<(u32, Segment)>,
    arc: Vec<f32>,
    first: Vec<u32>,
}

impl StrandIndex {
    fn new(scene: &Scene) -> StrandIndex {
        let segments = scene.segments_in_input_order();
        let mut arc = Vec::with_capacity(segments.len());
        let mut first = Vec::new();
        let mut along = 0.0;
        for (i, (strand, s)) in segments.iter().enumerate() {
            if first.len() <= *strand as usize {
                first.resize(*strand as usize + 1, i as u32);
                along = 0.0;
            }
            arc.push(along);
            along += (s.p1 - s.p0).length();
        }
        first.push(segments.len() as u32);
        StrandIndex {
            segments,
            arc,
            first,
        }
    }

    /// The segments of the strand of segment `i`, and its length.
    fn strand_of(&self, i: usize) -> (std::ops::Range<usize>, f32) {
        let strand = self.segments[i].0 as usize;
        let range = self.first[strand] as usize..self.first[strand + 1] as usize;
        let last = &self.segments[range.end - 1].1;
        (
            range.clone(),
            self.arc[range.end - 1] + (last.p1 - last.p0).length(),
        )
    }

    /// The point at arc length `a` along the strand of `range`, with its segment's tangent.
    fn point_at(&self, range: std::ops::Range<usize>, a: f32) -> ShadingPoint {
        let arcs = &self.arc[range.clone()];
        let i = range.start + arcs.partition_point(|&x| x <= a).saturating_sub(1);
        let (strand, s) = self.segments[i];
        let d = s.p1 - s.p0;
        let length = d.length();
        let t = if length > 0.0 {
            ((a - self.arc[i]) / length).clamp(0.0, 1.0)
        } else {
            0.0
        };
        ShadingPoint::strand(s.p0 + d * t, d.normalize_or(Vec3::Y), Some(strand))
    }
}

/// Lit visibility shared between samples (see the module's documentation). `Sync`: any number
/// of threads may ask it at once, each with its own [`CacheScratch`].
pub struct Cache {
    scene: Arc<Scene>,
    layout: Layout,
    /// The layout of surface records: [`CacheOptions::surface_face_factor`] times the faces.
    surface_layout: Layout,
    lighting: Lighting,
    opts: Options,
    config: CacheOptions,
    strands: StrandIndex,
    /// A strand record's bins in the local frame, and the bin of each face of a hemisphere.
    bins: Vec<Bin>,
    face_bin: Vec<u32>,
    /// The solid angle of each pair of bins of a hemisphere (see [`Bin::pair`]).
    pairs: Vec<f32>,
    store: Store,
    lookups: AtomicU64,
    computed: AtomicU64,
    dropped: AtomicU64,
}

impl Cache {
    /// A cache over `scene`, lit by `lighting`, queried with `layout` and `opts` (those a
    /// per-sample host would use). It keeps the scene (shared) and its own copy of the layout
    /// and the lighting.
    pub fn new(
        scene: Arc<Scene>,
        layout: Layout,
        lighting: Lighting,
        opts: Options,
        config: CacheOptions,
    ) -> Result<Cache, Error> {
        if config.azimuth_bins == 0 {
            return Err(Error::invalid("cache: azimuth_bins must be at least 1"));
        }
        if !(config.contrast >= 0.0) || config.refine > MAX_REFINE {
            return Err(Error::invalid(format!(
                "cache: contrast must be at least 0 and refine at most {MAX_REFINE}, got {} and {}",
                config.contrast, config.refine
            )));
        }
        let f = config.hair_forward;
        if !(f.is_finite() && f.min_element() >= 0.0 && f.max_element() <= 1.0) {
            return Err(Error::invalid(format!(
                "cache: hair_forward must be in [0, 1] in every channel, got {f}"
            )));
        }
        let strand = [
            config.strand_contrast,
            config.strand_blend,
            config.strand_refine,
        ];
        if !strand.iter().all(|&c| c >= 0.0) {
            return Err(Error::invalid(format!(
                "cache: strand_contrast, strand_blend and strand_refine must be at least 0, \
                 got {strand:?}"
            )));
        }
        lighting.validate()?;
        let factor = config.surface_face_factor;
        let faces = (layout.face_count() as u32).saturating_mul(factor);
        if !(1..=MAX_SURFACE_FACE_FACTOR).contains(&factor) || faces > MAX_FACES {
            return Err(Error::invalid(format!(
                "cache: surface_face_factor must be 1 to {MAX_SURFACE_FACE_FACTOR}, and its \
                 product with the layout's {} faces at most {MAX_FACES}, got {factor}",
                layout.face_count()
            )));
        }
        let surface_layout = match factor {
            1 => layout.clone(),
            _ => Layout::new(LayoutParams {
                construction: layout.construction(),
                ..LayoutParams::new(faces)
            })?,
        };
        let (bins, face_bin) = bins(&layout, config.azimuth_bins);
        let mut pairs = Vec::new();
        for b in &bins {
            if pairs.len() <= b.pair as usize {
                pairs.push(0.0);
            }
            pairs[b.pair as usize] += b.solid_angle;
        }
        Ok(Cache {
            strands: StrandIndex::new(&scene),
            scene,
            layout,
            surface_layout,
            lighting,
            opts,
            config,
            bins,
            face_bin,
            pairs,
            store: Store::new(config.max_bytes),
            lookups: AtomicU64::new(0),
            computed: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
        })
    }

    /// What the cache holds now and how often it was asked.
    pub fn stats(&self) -> CacheStats {
        let (records, bytes) = self.store.size();
        CacheStats {
            records,
            bytes,
            lookups: self.lookups.load(Ordering::Relaxed),
            computed: self.computed.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
        }
    }

    /// Radiance toward `wo` (unit, away from the strand) from a strand sample of `material`,
    /// from its records, along its strand or on the lattice (see the module): along its
    /// strand the two it lies between blended by its weight where they differ by more than
    /// [`CacheOptions::strand_blend`], and elsewhere one of them, picked by a hash of the
    /// sample (the same sample, the same record).
    pub fn shade_strand(
        &self,
        sample: &StrandSample,
        material: &Material,
        wo: Vec3,
        scratch: &mut CacheScratch,
    ) -> Result<Vec3, Error> {
        let (axis, read) = self.strand_records(sample, scratch)?;
        let shade = |(at, point): (usize, ShadingPoint), scratch: &mut CacheScratch| {
            self.strand_bins(at, point, axis, scratch);
            let s = &*scratch;
            let (vis, root) = (&s.bin_visibility, Some(&s.bin_root[..]));
            material.shade_spread(axis, wo, &s.bins, vis, root, &s.radiance)
        };
        Ok(match read {
            Read::One(r) => shade(r, scratch),
            Read::Two { near, far, w, .. } => {
                shade(near, scratch) * (1.0 - w) + shade(far, scratch) * w
            }
        })
    }

    /// The light at a strand sample, for hosts that shade strands themselves: the bins of the
    /// record it reads (as [`Cache::shade_strand`] would where it reads one; where it blends
    /// two, one of them picked by the sample's weight), as faces in world space about the
    /// sample's tangent, and the mean `V · L` through each (the visibility folded in).
    /// [`Material::shade`] over them, with a visibility of 1 each, is `shade_strand`'s answer
    /// for a material that scatters once (not for a fiber's light between fibers, which
    /// needs the bins' visibility apart).
    pub fn strand_light<'s>(
        &self,
        sample: &StrandSample,
        scratch: &'s mut CacheScratch,
    ) -> Result<(&'s [WorldFace], &'s [Vec3]), Error> {
        let (axis, read) = self.strand_records(sample, scratch)?;
        let (at, point) = read.picked();
        self.strand_bins(at, point, axis, scratch);
        let s = &mut *scratch;
        s.folded.clear();
        let lit = s.radiance.iter().zip(&s.bin_visibility);
        s.folded.extend(lit.map(|(&l, &v)| l * v));
        Ok((&scratch.bins, &scratch.folded))
    }

    /// How many bins [`Cache::strand_light`] gives (the same for every sample).
    pub fn strand_light_len(&self) -> usize {
        2 * self.bins.len()
    }

    /// The records a strand sample reads, in `scratch.records`, and the sample's tangent.
    fn strand_records(
        &self,
        sample: &StrandSample,
        scratch: &mut CacheScratch,
    ) -> Result<(Vec3, Read), Error> {
        let i = sample.segment as usize;
        if i >= self.strands.segments.len() || !sample.u.is_finite() {
            return Err(Error::invalid(format!(
                "strand sample: segment {} of {}, u {}",
                sample.segment,
                self.strands.segments.len(),
                sample.u
            )));
        }
        let (_, s) = self.strands.segments[i];
        let d = s.p1 - s.p0;
        let p = s.p0 + d * sample.u.clamp(0.0, 1.0);
        let axis = d.normalize_or(Vec3::Y);
        let (top, spacing) = lattice_level(sample.spacing, p)?;
        // Three 10-bit uniforms in (0, 1), one per axis: corner + 1 along an axis with the
        // sample's fraction of the cell along it.
        let h = hash::hash2(hash::hash2(sample.segment, sample.u.to_bits()), top as u32);
        let xi = Vec3::new(
            (h & 1023) as f32,
            (h >> 10 & 1023) as f32,
            (h >> 20 & 1023) as f32,
        ) * (1.0 / 1024.0)
            + 1.0 / 2048.0;
        let x = p / spacing;
        let base = x.floor();
        let corner_record = |corner: Vec3, scratch: &mut CacheScratch| {
            let key = Key::lattice(top, corner.to_array().map(|c| c as i32));
            self.record(key, true, scratch, |s| {
                self.representative(corner * spacing, spacing, s)
            })
        };
        scratch.records.clear();
        // Where the cell's corners differ by more than `strand_contrast` (the surface of dense
        // hair, where light falls off within a strand's width), the sample's own strand; and
        // beyond the lattice's reach, where its vertices' coordinates would not fit their keys.
        let sc = self.config.strand_contrast;
        let own_strand = sc == 0.0 || !within_lattice(x) || {
            let mut seen = [0.0f32; 8];
            for (c, seen) in seen.iter_mut().enumerate() {
                let o = Vec3::new((c & 1) as f32, (c >> 1 & 1) as f32, (c >> 2 & 1) as f32);
                let at = corner_record(base + o, scratch)?;
                *seen = total(&scratch.records[at..]);
            }
            contrasting(&seen, sc)
        };
        let read = if own_strand {
            self.along(sample, top, xi.x, scratch)?
        } else {
            let corner = base + Vec3::select(xi.cmplt(x - base), Vec3::ONE, Vec3::ZERO);
            let at = corner_record(corner, scratch)?;
            Read::One((at, self.lattice_point(&scratch.records[at..])))
        };
        Ok((axis, read))
    }

    /// Fill `scratch.bins`, `radiance`, `bin_visibility` and `bin_root` from the record at
    /// `at` in `scratch.records`, computed at `point`, about a sample's tangent `axis`.
    fn strand_bins(&self, at: usize, point: ShadingPoint, axis: Vec3, scratch: &mut CacheScratch) {
        let frame = Frame::new(
            point.position,
            point.axis,
            self.opts.seed,
            self.opts.rotate_frame,
        );
        // The bins lie about the record's axis. About another axis no two of them share an
        // angle from it: each is its own run, its sine integral taken at its direction.
        let aligned = axis.dot(point.axis).abs() >= 1.0 - 1e-6;
        let runs = self.layout.rings().len() as u32;
        let per = self.bins.len() as u32;
        let angles = |b: &Bin, k: u32, h: usize, direction: Vec3| match aligned {
            true => (b.sine_integral, h as u32 * runs + b.ring),
            false => {
                let t = axis.dot(direction).clamp(-1.0, 1.0);
                (b.solid_angle * (1.0 - t * t).sqrt(), h as u32 * per + k)
            }
        };
        scratch.bins.clear();
        for h in 0..2 {
            scratch.bins.extend(self.bins.iter().zip(0..).map(|(b, k)| {
                let direction = frame.to_world(b.direction, h);
                let (sine_integral, ring) = angles(b, k, h, direction);
                WorldFace {
                    direction,
                    solid_angle: b.solid_angle,
                    vector_integral: frame.to_world(b.vector_integral, h),
                    sine_integral,
                    ring,
                }
            }));
        }
        let n = scratch.bins.len();
        let record = &scratch.records[at..];
        // The brightest bins' light arrives about its own mean azimuth in them.
        let dominant = self.point_offset(record) - DOMINANT_BYTES;
        for slot in record[dominant..dominant + DOMINANT_BYTES].chunks_exact(4) {
            let k = u16::from_le_bytes([slot[0], slot[1]]) as u32;
            if k as usize >= n {
                continue;
            }
            let (h, b) = ((k / per) as usize, &self.bins[(k % per) as usize]);
            let offset = i16::from_le_bytes([slot[2], slot[3]]) as f32 / I16;
            let (sin, cos) = (offset * b.half_extent).sin_cos();
            let d = b.direction;
            let local = Vec3::new(d.x * cos - d.y * sin, d.x * sin + d.y * cos, d.z);
            let direction = frame.to_world(local, h);
            let bin = &mut scratch.bins[k as usize];
            bin.direction = direction;
            bin.sine_integral = angles(b, k % per, h, direction).0;
        }
        let scale = f32_at(record, 0);
        let channels = if record[8] == 1 { 1 } else { 3 };
        let (light, rest) = record[STRAND_HEADER..].split_at(channels * n);
        let cube = &*store::CUBE;
        scratch.radiance.clear();
        if channels == 1 {
            let grey = light.iter().map(|&c| Vec3::splat(cube.value(c) * scale));
            scratch.radiance.extend(grey);
        } else {
            let rgb = light
                .chunks_exact(3)
                .map(|c| Vec3::new(cube.value(c[0]), cube.value(c[1]), cube.value(c[2])) * scale);
            scratch.radiance.extend(rgb);
        }
        scratch.bin_visibility.clear();
        scratch.bin_root.clear();
        if self.config.keep_visibility {
            // Each bin takes its pair's visibility, and the light where nothing blocks it as
            // its own `V · L` over the pair's `V`: its light scattered once stays exact.
            let pairs = self.pairs.len();
            let (mean, ratios) = rest.split_at(2 * pairs);
            for (i, l) in scratch.radiance.iter_mut().enumerate() {
                let p = (i / per as usize) * pairs + self.bins[i % per as usize].pair as usize;
                let v = store::LOG.value(mean[p]);
                *l = if v > 0.0 { *l / v } else { Vec3::ZERO };
                scratch.bin_visibility.push(v);
                let ratio = store::nibble_value(ratios[p / 2] >> (4 * (p % 2)) & 15);
                scratch.bin_root.push((v * ratio).sqrt());
            }
        } else {
            scratch.bin_visibility.resize(n, 1.0);
            scratch.bin_root.resize(n, 1.0);
        }
    }

    /// The record along a strand sample's own strand: records `k + 1` evenly spaced by arc
    /// length from root to tip, `k = ⌈length / spacing⌉`, the sample reading one of the two it
    /// lies between, picked by `xi` with the nearer's weight. In the last interval, before
    /// the tip, where those two differ by more than [`CacheOptions::contrast`], it reads the
    /// records of half the spacing instead, down to [`CacheOptions::refine`] halvings: a
    /// strand's light changes fastest along it where it leaves the hair, and from the two
    /// records around it alone a sample there comes out too bright (and in any interval with
    /// [`CacheOptions::strand_refine`]). Where the two it reads between differ by more than
    /// [`CacheOptions::strand_blend`], it reads both, to blend.
    fn along(
        &self,
        sample: &StrandSample,
        top: i32,
        xi: f32,
        scratch: &mut CacheScratch,
    ) -> Result<Read, Error> {
        let i = sample.segment as usize;
        let (range, length) = self.strands.strand_of(i);
        let (strand, s) = self.strands.segments[i];
        let a = self.strands.arc[i] + sample.u.clamp(0.0, 1.0) * (s.p1 - s.p0).length();
        let mut level = top;
        loop {
            let k = steps(length, (level as f32).exp2());
            let x = if length > 0.0 {
                a / length * k as f32
            } else {
                0.0
            };
            let step = (x.floor() as u32).min(k - 1);
            let point = |step: u32| {
                self.strands
                    .point_at(range.clone(), length * (step as f32 / k as f32))
            };
            let record = |step: u32, scratch: &mut CacheScratch| {
                let (key, point) = (Key::along(strand, level, step), point(step));
                let at = self.record(key, false, scratch, |_| point)?;
                Ok::<_, Error>((at, point))
            };
            let w = x - step as f32;
            let blend = self.config.strand_blend;
            let contrast = match step + 1 == k {
                true => self.config.contrast,
                false => self.config.strand_refine,
            };
            let refines = contrast.is_finite() && level > top - self.config.refine as i32;
            if !refines && !blend.is_finite() {
                return Ok(Read::One(record(step + u32::from(xi < w), scratch)?));
            }
            let (near, far) = (record(step, scratch)?, record(step + 1, scratch)?);
            let r = &scratch.records;
            let totals = [total(&r[near.0..]), total(&r[far.0..])];
            if !refines || !contrasting(&totals, contrast) {
                let two = Read::Two { near, far, w, xi };
                return Ok(match contrasting(&totals, blend) {
                    true => two,
                    false => Read::One(two.picked()),
                });
            }
            level -= 1;
        }
    }

    /// The point of the strand record at lattice vertex `v`: the nearest to it on any strand
    /// (a sample's own strand passes within `√3 spacing` of each corner of its cell).
    fn representative(&self, v: Vec3, spacing: f32, s: &mut CacheScratch) -> ShadingPoint {
        let (id, u) = [2.0 * spacing, f32::INFINITY]
            .into_iter()
            .find_map(|r| self.scene.nearest_segment_point(v, r, &mut s.stack))
            .expect("a sample's strand is near");
        let (strand, seg) = self.strands.segments[id as usize];
        let d = seg.p1 - seg.p0;
        ShadingPoint::strand(seg.p0 + d * u, d.normalize_or(Vec3::Y), Some(strand))
    }

    /// The point a lattice record was computed at, from its last bytes: position and axis
    /// (`f32`) and its strand (`u32`).
    fn lattice_point(&self, record: &[u8]) -> ShadingPoint {
        let at = self.point_offset(record);
        let v = |k: usize| Vec3::from_array([0, 1, 2].map(|c| f32_at(record, at + 12 * k + 4 * c)));
        let strand = u32::from_le_bytes(record[at + 24..at + 28].try_into().expect("4 bytes"));
        ShadingPoint::strand(v(0), v(1), Some(strand))
    }

    /// Where a strand record's point lies in its bytes (a lattice record's), after its values
    /// and its brightest bins' azimuths.
    fn point_offset(&self, record: &[u8]) -> usize {
        let n = 2 * self.bins.len();
        let channels = if record[8] == 1 { 1 } else { 3 };
        let apart = if self.config.keep_visibility {
            3 * self.pairs.len()
        } else {
            0
        };
        STRAND_HEADER + channels * n + apart + DOMINANT_BYTES
    }

    /// The irradiance at a surface sample (per colour channel, for its shading normal),
    /// interpolated from the three records of its lattice cell; where they differ by more than
    /// [`CacheOptions::contrast`], from a lattice of half the spacing, down to
    /// [`CacheOptions::refine`] halvings.
    pub fn irradiance(
        &self,
        sample: &SurfaceSample,
        scratch: &mut CacheScratch,
    ) -> Result<Vec3, Error> {
        let [a, b, c] = sample.corners;
        let geometric = (b - a).cross(c - a);
        let area2 = geometric.length_squared();
        if !(sample.point.is_finite() && sample.normal.is_finite() && area2 > 0.0) {
            return Err(Error::invalid(
                "surface sample: non-finite point or normal, or a degenerate triangle",
            ));
        }
        let side = sample.normal.dot(geometric) >= 0.0;
        let g = if side { geometric } else { -geometric } / area2.sqrt();
        let longest = (b - a).length().max((c - b).length()).max((a - c).length());
        // The sample's barycentrics (of b and c), inside the triangle (a point too far for f32,
        // whose barycentrics are NaN, at a corner).
        let p = sample.point;
        let u = into_unit((p - a).cross(c - a).dot(geometric) / area2);
        let v = into_unit((b - a).cross(p - a).dot(geometric) / area2);
        let (u, v) = match u + v {
            s if s > 1.0 => (u / s, v / s),
            _ => (u, v),
        };
        let n = sample.normal;
        let (top, _) = level(sample.spacing)?;
        let mut level = top;
        loop {
            let spacing = (level as f32).exp2();
            let steps = steps(longest, spacing);
            let (x, y) = (u * steps as f32, v * steps as f32);
            let (mut i, mut j) = (x.floor() as u32, y.floor() as u32);
            while i + j >= steps && (i > 0 || j > 0) {
                if i > 0 {
                    i -= 1;
                } else {
                    j -= 1;
                }
            }
            let (fx, fy) = (x - i as f32, y - j as f32);
            let corners = if fx + fy <= 1.0 {
                [(i, j, 1.0 - fx - fy), (i + 1, j, fx), (i, j + 1, fy)]
            } else {
                [
                    (i + 1, j + 1, fx + fy - 1.0),
                    (i, j + 1, 1.0 - fx),
                    (i + 1, j, 1.0 - fy),
                ]
            };
            let mut e = Vec3::ZERO;
            let mut seen = [0.0f32; 3];
            for (k, (ci, cj, w)) in corners.into_iter().enumerate() {
                let q =
                    a + (b - a) * (ci as f32 / steps as f32) + (c - a) * (cj as f32 / steps as f32);
                let q = q + g * (1e-4 * (1.0 + q.length()));
                let key = Key::surface(sample.triangle, level, side, ci, cj);
                scratch.records.clear();
                self.record(key, false, scratch, |_| ShadingPoint::surface(q, g))?;
                let r = &scratch.records;
                let scale = f32_at(r, 0) / I16;
                let value = |at: usize| i16::from_le_bytes([r[at], r[at + 1]]) as f32 * scale;
                let channel =
                    |c: usize| Vec3::from_array([0, 1, 2].map(|k| value(4 + 6 * c + 2 * k)));
                let here = Vec3::new(n.dot(channel(0)), n.dot(channel(1)), n.dot(channel(2)));
                let here = here.max(Vec3::ZERO);
                seen[k] = here.element_sum();
                // A weight a rounding below 0 (a sample on the cell's edge) counts as 0.
                e += here * w.max(0.0);
            }
            if level <= top - self.config.refine as i32 || !contrasting(&seen, self.config.contrast)
            {
                return Ok(e);
            }
            level -= 1;
        }
    }

    /// Appends the bytes of `key`'s record to `scratch.records`, found or computed at
    /// `point()` (and kept within the budget); returns where they start. `with_point` keeps
    /// the point with the record (a lattice record's, which its key does not give).
    fn record(
        &self,
        key: Key,
        with_point: bool,
        scratch: &mut CacheScratch,
        point: impl FnOnce(&mut CacheScratch) -> ShadingPoint,
    ) -> Result<usize, Error> {
        self.lookups.fetch_add(1, Ordering::Relaxed);
        let start = scratch.records.len();
        if self.store.read(&key, &mut scratch.records) {
            return Ok(start);
        }
        let point = point(scratch);
        let mut bytes = std::mem::take(&mut scratch.records);
        let computed = self.compute(point, scratch, &mut bytes);
        scratch.records = bytes;
        computed?;
        if with_point {
            let r = &mut scratch.records;
            for x in point
                .position
                .to_array()
                .into_iter()
                .chain(point.axis.to_array())
            {
                r.extend_from_slice(&x.to_le_bytes());
            }
            let strand = match point.kind {
                PointKind::Strand { strand: Some(id) } => id,
                _ => 0,
            };
            r.extend_from_slice(&strand.to_le_bytes());
        }
        self.computed.fetch_add(1, Ordering::Relaxed);
        if !self.store.keep(key, &scratch.records[start..]) {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        Ok(start)
    }

    /// Visibility times incident light at `point` (a surface's on the surface layout), reduced
    /// to a record's bytes, appended to `out`: for a surface the vector irradiance per colour
    /// channel (9 values over their largest magnitude, the scale, as `i16` of [`I16`], after
    /// the scale as `f32`); for a strand (see [`STRAND_HEADER`]) its scale, its total and
    /// whether it is grey, then per bin the mean `V · L` over the scale (RGB, or one value
    /// where every bin is grey: white light), and with [`CacheOptions::keep_visibility`] per
    /// pair of bins the mean `V`, then the ratio `(mean √V)² / mean V` (in `[0, 1]`: 1 where
    /// the pair's faces are all one value), hemisphere 0's then 1's. The codes are
    /// [`store`]'s.
    fn compute(
        &self,
        point: ShadingPoint,
        s: &mut CacheScratch,
        out: &mut Vec<u8>,
    ) -> Result<(), Error> {
        let layout = match point.hemispheres() {
            1 => &self.surface_layout,
            _ => &self.layout,
        };
        let n = layout.face_count() * point.hemispheres();
        s.visibility.resize(n, 0.0);
        s.incident.resize(n, Vec3::ZERO);
        self.scene
            .visibility(layout, point, &self.opts, &mut s.ws, &mut s.visibility)?;
        self.lighting
            .incident(layout, point, &self.opts, &mut s.incident)?;
        face_directions_into(layout, point, &self.opts, &mut s.faces);
        if point.hemispheres() == 1 {
            if self.config.hair_forward != Vec3::ZERO {
                let forward = self.config.hair_forward;
                light_through_hair(&mut s.visibility[..n], &mut s.incident[..n], forward);
            }
            let lit = s.faces.iter().zip(&s.visibility).zip(&s.incident);
            let mut e = [Vec3::ZERO; 3];
            for ((f, &v), &l) in lit {
                let l = l * v;
                for (e, l) in e.iter_mut().zip(l.to_array()) {
                    *e += f.vector_integral * l;
                }
            }
            // Over the largest component, in 16 bits.
            let largest = e.iter().map(|e| e.abs().max_element()).fold(0.0, f32::max);
            let scale = if largest > 0.0 { largest } else { 1.0 };
            out.extend(scale.to_le_bytes());
            let values = e.iter().flat_map(|e| (*e / scale * I16).to_array());
            out.extend(values.flat_map(|x| (x.round() as i16).to_le_bytes()));
            return Ok(());
        }
        let lit = s.faces.iter().zip(&s.visibility).zip(&s.incident);
        let per = self.bins.len();
        let f = self.layout.face_count();
        // Per bin `Σ V L ω`; with the visibility apart, per pair of bins `Σ V ω` and
        // `Σ √V ω`.
        let keep = self.config.keep_visibility;
        let pairs = if keep { self.pairs.len() } else { 0 };
        let mut light = vec![Vec3::ZERO; 2 * per];
        let mut sums = vec![(0.0f32, 0.0f32); 2 * pairs];
        // Per bin its light's mean direction about the axis, weighted by its flux.
        let mut towards = vec![glam::Vec2::ZERO; 2 * per];
        let local = self.layout.faces();
        for (i, ((face, &v), &l)) in lit.enumerate() {
            let (h, b) = (i / f, self.face_bin[i % f] as usize);
            let flux = l * (v * face.solid_angle);
            light[h * per + b] += flux;
            towards[h * per + b] += local[i % f].direction.truncate() * flux.element_sum();
            if keep {
                let p = &mut sums[h * pairs + self.bins[b].pair as usize];
                p.0 += v * face.solid_angle;
                p.1 += v.max(0.0).sqrt() * face.solid_angle;
            }
        }
        let total: f32 = light.iter().map(|b| b.element_sum()).sum();
        // Per bin the mean `V · L`, relative to the brightest value.
        for (i, b) in light.iter_mut().enumerate() {
            *b /= self.bins[i % per].solid_angle;
        }
        let brightest = light.iter().map(|b| b.max_element()).fold(0.0, f32::max);
        let scale = if brightest > 0.0 { brightest } else { 1.0 };
        // Under white light every bin is grey: one channel.
        let grey = light.iter().all(|b| b.x == b.y && b.y == b.z);
        out.extend(scale.to_le_bytes());
        out.extend(total.to_le_bytes());
        out.push(grey as u8);
        // Each value rounded up or down by a hash of the record's point and its place in it.
        let seed = hash::hash_point(point.position, point.axis.x.to_bits());
        let odds = |i: usize| hash::unit_float(hash::hash2(seed, i as u32));
        let channels = if grey { 1 } else { 3 };
        let values = light
            .iter()
            .flat_map(|b| (*b / scale).to_array().into_iter().take(channels));
        out.extend(
            values
                .enumerate()
                .map(|(i, x)| store::CUBE.code(x, odds(i))),
        );
        if keep {
            // Per pair the means of `V` and of `√V`: the mean `V` on the logarithmic scale
            // (never 0 where it is not: a bin's light where nothing blocks it is its `V · L`
            // over it), and the spread as the ratio, in 4 bits, two pairs a byte.
            let first = channels * light.len();
            let mean = |(i, s): (usize, f32)| (s / self.pairs[i % pairs]).min(1.0);
            let means: Vec<f32> = sums.iter().map(|s| s.0).enumerate().map(mean).collect();
            out.extend(means.iter().enumerate().map(|(i, &m)| {
                match store::LOG.code(m, odds(first + i)) {
                    0 if m > 0.0 => 1,
                    q => q,
                }
            }));
            let roots = sums.iter().map(|s| s.1).enumerate().map(mean);
            let ratios: Vec<u8> = (means.iter().zip(roots).enumerate())
                .map(|(i, (&m, r))| {
                    let ratio = if m > 0.0 { r * r / m } else { 1.0 };
                    store::nibble_code(ratio, odds(first + means.len() + i))
                })
                .collect();
            out.extend(
                ratios
                    .chunks(2)
                    .map(|c| c[0] | c.get(1).map_or(0, |q| q << 4)),
            );
        }
        // The brightest bins of more than one face, and their light's azimuth in them.
        let mut order: Vec<usize> = (0..2 * per)
            .filter(|&k| k < u16::MAX as usize && self.bins[k % per].half_extent > 0.0)
            .filter(|&k| towards[k] != glam::Vec2::ZERO)
            .collect();
        let flux = |k: usize| light[k].element_sum() * self.bins[k % per].solid_angle;
        order.sort_by(|&a, &b| flux(b).total_cmp(&flux(a)).then(a.cmp(&b)));
        for slot in 0..DOMINANT {
            let Some(&k) = order.get(slot) else {
                out.extend([0xFF, 0xFF, 0, 0]);
                continue;
            };
            let b = &self.bins[k % per];
            let (centre, mean) = (b.direction.truncate(), towards[k]);
            let offset = centre.perp_dot(mean).atan2(centre.dot(mean)) / b.half_extent;
            out.extend((k as u16).to_le_bytes());
            out.extend(((offset.clamp(-1.0, 1.0) * I16).round() as i16).to_le_bytes());
        }
        Ok(())
    }
}

/// A strand record keeps the mean azimuth of the light in this many of its brightest bins
/// (each a bin index, `u16`, `u16::MAX` for none, and the azimuth's offset from the bin's
/// centre over half its extent, `i16` of [`I16`]).
const DOMINANT: usize = 8;
const DOMINANT_BYTES: usize = 4 * DOMINANT;

/// What 1 is in a surface record's 16-bit values.
const I16: f32 = 32767.0;

/// The records a strand sample reads (where each lies in `CacheScratch::records`, and its
/// point): one, or two to blend with the second's weight.
#[derive(Clone, Copy)]
enum Read {
    One((usize, ShadingPoint)),
    Two {
        near: (usize, ShadingPoint),
        far: (usize, ShadingPoint),
        /// The far one's weight, and the sample's hashed uniform that picks one by it.
        w: f32,
        xi: f32,
    },
}

impl Read {
    /// The one record, or one of the two picked by its weight (as without blending).
    fn picked(self) -> (usize, ShadingPoint) {
        match self {
            Read::One(r) => r,
            Read::Two { near, far, w, xi } => match xi < w {
                true => far,
                false => near,
            },
        }
    }
}

/// A strand record's header: its scale (`f32`), its total (`f32`), whether it is grey (a byte).
const STRAND_HEADER: usize = 9;

/// The `f32` at byte `at` of a record.
fn f32_at(record: &[u8], at: usize) -> f32 {
    f32::from_le_bytes(record[at..at + 4].try_into().expect("4 bytes"))
}

/// The light a strand record receives in all, `Σ V (r + g + b) ω` over its faces.
fn total(record: &[u8]) -> f32 {
    f32_at(record, 4)
}

/// A spacing's power-of-two level (the spacing rounded down is `2^level`), and the spacing.
fn level(spacing: f32) -> Result<(i32, f32), Error> {
    if !(spacing.is_finite() && spacing > 0.0) {
        return Err(Error::invalid(format!(
            "cache spacing must be finite and positive, got {spacing}"
        )));
    }
    let l = (spacing.log2().floor() as i32).clamp(*LEVELS.start(), *LEVELS.end());
    Ok((l, (l as f32).exp2()))
}

/// The level of a strand lattice at `p` ([`level`]), coarsened where `p` is so far from the
/// origin that `p / spacing` would lose its fraction in `f32` (beyond `2^20` spacings).
fn lattice_level(spacing: f32, p: Vec3) -> Result<(i32, f32), Error> {
    let (mut l, mut s) = level(spacing)?;
    let far = p.abs().max_element();
    if !far.is_finite() {
        return Err(Error::invalid("strand sample: a non-finite point"));
    }
    while far > s * (1u32 << 20) as f32 && l < *LEVELS.end() {
        l += 1;
        s *= 2.0;
    }
    Ok((l, s))
}

/// Whether lattice coordinates `x` (a point over its level's spacing) lie within the range
/// whose vertices the keys hold exactly: [`lattice_level`] coarsens to keep them within `2^20`
/// spacings, up to its coarsest level, beyond which a point (within `f32`'s range, up to
/// `2^128`) is out of the lattice's reach.
fn within_lattice(x: Vec3) -> bool {
    x.abs().max_element() <= (1u32 << 21) as f32
}

/// `x` in `[0, 1]`, NaN at 0.
fn into_unit(x: f32) -> f32 {
    if x >= 0.0 {
        x.min(1.0)
    } else {
        0.0
    }
}

/// Whether records that gave `seen` (their summed RGB) differ by more than `contrast` of the
/// brightest.
fn contrasting(seen: &[f32], contrast: f32) -> bool {
    let (lo, hi) = seen.iter().fold((f32::INFINITY, 0.0f32), |(lo, hi), &v| {
        (lo.min(v), hi.max(v))
    });
    hi - lo > contrast * hi
}

/// Intervals of at most `spacing` over `length` (at least one, at most [`MAX_STEPS`]).
fn steps(length: f32, spacing: f32) -> u32 {
    ((length / spacing).ceil() as u32).clamp(1, MAX_STEPS)
}

/// The bins of a strand record: each ring's faces merged into at most `per_ring` runs, and
/// each two adjacent runs of a ring into a pair (the last alone where the ring has an odd
/// count).
fn bins(layout: &Layout, per_ring: u32) -> (Vec<Bin>, Vec<u32>) {
    let faces = layout.faces();
    let mut bins = Vec::new();
    let mut face_bin = vec![0u32; faces.len()];
    let mut pairs = 0;
    for (r, ring) in layout.rings().iter().enumerate() {
        let first = ring.first_face as usize;
        let count = ring.faces as usize;
        let per = count.div_ceil(per_ring as usize);
        let ring_pairs = pairs;
        // Equal runs where the ring divides; the last run takes what is left.
        for (j, start) in (0..count).step_by(per).enumerate() {
            let run = first + start..first + (start + per).min(count);
            let mut bin = Bin {
                direction: Vec3::ZERO,
                solid_angle: 0.0,
                vector_integral: Vec3::ZERO,
                sine_integral: 0.0,
                ring: r as u32,
                pair: ring_pairs + j as u32 / 2,
                half_extent: match run.len() {
                    1 => 0.0,
                    n => n as f32 * PI / count as f32,
                },
            };
            for i in run {
                let f = &faces[i];
                bin.solid_angle += f.solid_angle;
                bin.vector_integral += f.vector_integral;
                bin.sine_integral += f.sine_integral;
                face_bin[i] = bins.len() as u32;
            }
            // At the ring's polar angle (that of every face of it: what the Kajiya-Kay lobes
            // and the fiber's longitudinal terms depend on), and the faces' mean azimuth.
            let centre = faces[first + start].direction;
            let xy = bin.vector_integral.truncate();
            let xy = if per == 1 || xy.length() <= 1e-6 * bin.solid_angle {
                centre.truncate()
            } else {
                xy.normalize() * centre.truncate().length()
            };
            bin.direction = xy.extend(centre.z);
            pairs = bin.pair + 1;
            bins.push(bin);
        }
    }
    (bins, face_bin)
}

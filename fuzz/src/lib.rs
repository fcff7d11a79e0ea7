//! What the fuzz targets share: a decoder that turns arbitrary bytes into arguments (counts,
//! floats with NaN, infinities and other edge values, flags, option struct sizes, unit vectors
//! that are sometimes not unit), guarded output buffers, and the checks of the C ABI's
//! contract that every target applies after every call.
//!
//! The contract (include/igloo.h, "Conventions"): a call never crashes, hangs or runs out of
//! memory; it returns `IGLOO_OK` or an error status, never `IGLOO_ERROR_PANIC` (a caught panic
//! is an internal bug, and libFuzzer's panic hook aborts on it anyway); the thread's last error
//! message is `""` after a success and says something after a failure; outputs are written only
//! on `IGLOO_OK`, and then only the elements the result needs; results are finite and in range.

#![allow(clippy::missing_safety_doc)]

use igloo_ffi::*;
use std::ffi::CStr;

pub use igloo_ffi;

// ---------------------------------------------------------------------------------------------
// Decoding bytes into arguments.

/// Arbitrary bytes read front to back; past the end every read is 0.
pub struct Input<'a> {
    data: &'a [u8],
}

/// Floats worth trying anywhere a float goes.
pub const SPECIAL_FLOATS: [f32; 20] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    2.0,
    1e-3,
    1e-7,
    1e-30,
    1e30,
    1e9,
    -1e9,
    f32::MAX,
    f32::MIN,
    f32::MIN_POSITIVE,
    1.0e-45, // the smallest subnormal
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::NAN,
    f32::EPSILON,
];

impl<'a> Input<'a> {
    pub fn new(data: &'a [u8]) -> Input<'a> {
        Input { data }
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    pub fn u8(&mut self) -> u8 {
        match self.data.split_first() {
            Some((&b, rest)) => {
                self.data = rest;
                b
            }
            None => 0,
        }
    }

    pub fn bool(&mut self) -> bool {
        self.u8() & 1 == 1
    }

    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }

    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }

    /// 0 to `n - 1` (`n > 0`).
    pub fn below(&mut self, n: u32) -> u32 {
        if n <= 256 {
            u32::from(self.u8()) % n
        } else {
            self.u32() % n
        }
    }

    /// Any float: raw bits (NaN payloads and all), an edge value, or a small number.
    pub fn float(&mut self) -> f32 {
        match self.u8() % 8 {
            0 => f32::from_bits(self.u32()),
            1 => SPECIAL_FLOATS[self.below(SPECIAL_FLOATS.len() as u32) as usize],
            _ => f32::from(self.u16() as i16) / 256.0,
        }
    }

    /// Usually a valid value in `[lo, hi]`, sometimes [`Input::float`].
    pub fn float_in(&mut self, lo: f32, hi: f32) -> f32 {
        match self.u8() % 16 {
            0 => self.float(),
            1 => lo,
            2 => hi,
            _ => lo + (hi - lo) * (f32::from(self.u16()) / 65535.0),
        }
    }

    /// Usually one of `usual`, sometimes [`Input::float`].
    pub fn float_or(&mut self, usual: f32) -> f32 {
        if self.u8() % 8 == 0 {
            self.float()
        } else {
            usual
        }
    }

    pub fn vec3(&mut self) -> IglooVec3 {
        IglooVec3 {
            x: self.float(),
            y: self.float(),
            z: self.float(),
        }
    }

    /// A point: usually small coordinates, sometimes any floats.
    pub fn point(&mut self) -> IglooVec3 {
        if self.u8() % 8 == 0 {
            return self.vec3();
        }
        let mut c = || f32::from(self.u16() as i16) / 4096.0;
        IglooVec3 {
            x: c(),
            y: c(),
            z: c(),
        }
    }

    /// A unit vector usually; sometimes one just inside or outside the 1e-3 tolerance, and
    /// sometimes any three floats.
    pub fn unit(&mut self) -> IglooVec3 {
        let mode = self.u8() % 16;
        if mode == 0 {
            return self.vec3();
        }
        let (x, y, z) = (
            f32::from(self.u8() as i8),
            f32::from(self.u8() as i8),
            f32::from(self.u8() as i8),
        );
        let l = (x * x + y * y + z * z).sqrt();
        let (x, y, z) = if l > 0.0 {
            (x / l, y / l, z / l)
        } else {
            (0.0, 1.0, 0.0)
        };
        let scale = match mode {
            1 => 1.0 + 0.999e-3,
            2 => 1.0 - 0.999e-3,
            3 => 1.0 + 1.001e-3,
            4 => 1.0 - 1.001e-3,
            5 => 0.0,
            _ => 1.0,
        };
        IglooVec3 {
            x: x * scale,
            y: y * scale,
            z: z * scale,
        }
    }

    /// A non-negative colour, sometimes any floats.
    pub fn color(&mut self) -> IglooVec3 {
        if self.u8() % 8 == 0 {
            return self.vec3();
        }
        let mut c = || f32::from(self.u8()) / 64.0;
        IglooVec3 {
            x: c(),
            y: c(),
            z: c(),
        }
    }

    /// A face count for `igloo_layout_new`: usually 1 to 256, sometimes an edge value.
    pub fn face_count(&mut self) -> u32 {
        match self.u8() % 32 {
            0 => [0, 1, 2, 3, 4096, 65535, 65536, 65537, u32::MAX][self.below(9) as usize],
            _ => 1 + self.below(256),
        }
    }

    /// A ring count for `igloo_layout_new`: usually 0 (automatic), else small or anything.
    pub fn rings(&mut self) -> u32 {
        match self.u8() % 8 {
            0 => self.u32(),
            1 | 2 => self.below(32),
            _ => 0,
        }
    }

    /// Visibility options: `None` for a NULL pointer, else a struct whose `size` and fields are
    /// usually valid.
    pub fn options(&mut self) -> Option<IglooVisibilityOptions> {
        let mut o = IglooVisibilityOptions::default();
        match self.u8() % 8 {
            0 => return None,
            1 => return Some(o),
            _ => {}
        }
        o.size = match self.u8() % 16 {
            0 => self.u32(),
            1 => std::mem::offset_of!(IglooVisibilityOptions, density_beyond) as u32,
            2 => [0, 4, 8, 31, 33, 44, 64, u32::MAX][self.below(8) as usize],
            3 => std::mem::offset_of!(IglooVisibilityOptions, near_segments) as u32,
            4 => std::mem::offset_of!(IglooVisibilityOptions, subdivision) as u32,
            5 => std::mem::offset_of!(IglooVisibilityOptions, cone_split) as u32,
            _ => std::mem::size_of::<IglooVisibilityOptions>() as u32,
        };
        o.flags = if self.u8() % 16 == 0 {
            self.u32()
        } else {
            u32::from(self.u8() & 0x3f)
        };
        o.paper_strength = self.float_in(0.0, 4.0);
        o.strand_fraction = match self.u8() % 4 {
            0 => self.float_in(0.0, 1.0),
            _ => 1.0,
        };
        o.distance_selection = match self.u8() % 4 {
            0 => self.float_in(0.0, 4.0),
            _ => 0.0,
        };
        o.max_distance = match self.u8() % 4 {
            0 => self.float_in(0.0, 8.0),
            _ => f32::INFINITY,
        };
        o.far_field = match self.u8() % 4 {
            0 => self.float_in(0.0, 3.0),
            _ => 0.0,
        };
        o.seed = self.u32();
        o.density_beyond = match self.u8() % 4 {
            0 => self.float_in(0.0, 2.0),
            _ => 0.0,
        };
        o.near_segments = match self.u8() % 8 {
            0 => self.below(64),
            1 => self.u32(),
            _ => 0,
        };
        o.subdivision = match self.u8() % 8 {
            0 => self.below(6),
            1 => self.u32(),
            _ => 1,
        };
        o.cone_split = match self.u8() % 8 {
            0 => 0.0,
            1 => self.float_in(0.0, 0.5),
            2 => [f32::NAN, -0.01, f32::INFINITY][self.below(3) as usize],
            _ => o.cone_split,
        };
        Some(o)
    }

    /// A count that lies: above every limit, for a pointer to (much) less than that. The
    /// library must refuse it before it reads the pointer.
    pub fn huge_count(&mut self) -> usize {
        [
            usize::MAX,
            usize::MAX / 2 + 1,
            isize::MAX as usize,
            1 << 40,
            (1 << 28) + 1,
        ][self.below(5) as usize]
    }
}

/// A material of all zeros (size 0), for `igloo_material_default` to fill.
pub fn blank_material() -> IglooMaterial {
    IglooMaterial {
        size: 0,
        kind: 0,
        color: IglooVec3::default(),
        specular: IglooVec3::default(),
        exponent: 0.0,
        beta_m: 0.0,
        beta_n: 0.0,
        alpha: 0.0,
        eta: 0.0,
        multiple_scattering: 0,
    }
}

/// A pointer to an optional value: the value's address, or NULL.
pub fn ptr_of<T>(v: &Option<T>) -> *const T {
    v.as_ref().map_or(std::ptr::null(), |v| v as *const T)
}

/// The faces a point has: one hemisphere, or two with `IGLOO_STRAND_POINT`.
pub fn hemispheres(options: &Option<IglooVisibilityOptions>) -> usize {
    match options {
        Some(o) if o.flags & IGLOO_STRAND_POINT != 0 => 2,
        _ => 1,
    }
}

// ---------------------------------------------------------------------------------------------
// The status and message contract.

/// The calling thread's last error message.
pub fn last_error() -> String {
    // SAFETY: never NULL, NUL-terminated, valid until the next fallible call on this thread.
    unsafe { CStr::from_ptr(igloo_last_error_message()) }
        .to_string_lossy()
        .into_owned()
}

/// Checks a fallible call's status and message: no panic, `""` after a success, words after a
/// failure. Returns whether it succeeded.
#[track_caller]
pub fn check_status(status: IglooStatus, what: &str) -> bool {
    let message = last_error();
    assert_ne!(
        status,
        IglooStatus::IglooErrorPanic,
        "{what}: a panic was caught at the C boundary: {message}"
    );
    if status == IglooStatus::IglooOk {
        assert!(
            message.is_empty(),
            "{what}: IGLOO_OK but the message is {message:?}"
        );
        true
    } else {
        assert!(!message.is_empty(), "{what}: {status:?} without a message");
        false
    }
}

// ---------------------------------------------------------------------------------------------
// Objects that free themselves.

/// A layout from `igloo_layout_new`, freed on drop.
pub struct Layout(pub *mut IglooLayout);

impl Layout {
    /// `igloo_layout_new`, checked: `None` where it (rightly) fails.
    pub fn new(faces: u32, rings: u32) -> Option<Layout> {
        let mut out: *mut IglooLayout = std::ptr::null_mut();
        // SAFETY: `out` is writable.
        let status = unsafe { igloo_layout_new(faces, rings, &mut out) };
        if check_status(status, "igloo_layout_new") {
            assert!(!out.is_null());
            // SAFETY: a live layout.
            let n = unsafe { igloo_layout_face_count(out) };
            assert_eq!(n, faces, "igloo_layout_face_count");
            Some(Layout(out))
        } else {
            assert!(
                out.is_null(),
                "igloo_layout_new wrote its output on failure"
            );
            assert!(
                faces == 0 || faces > IGLOO_MAX_FACES || (rings != 0 && rings >= faces),
                "igloo_layout_new refused {faces} faces and {rings} rings: {}",
                last_error()
            );
            None
        }
    }

    pub fn face_count(&self) -> usize {
        // SAFETY: a live layout.
        unsafe { igloo_layout_face_count(self.0) as usize }
    }
}

impl Drop for Layout {
    fn drop(&mut self) {
        // SAFETY: from igloo_layout_new, freed once.
        unsafe { igloo_layout_free(self.0) }
    }
}

// ---------------------------------------------------------------------------------------------
// Output buffers with guard elements.

/// Elements past the end of each output buffer, which no call may write.
pub const GUARD: usize = 4;

/// A value no call writes: a visibility of -7 and a NaN-free direction of length 7.
pub const SENTINEL_F32: f32 = -7.0;
pub const SENTINEL_VEC3: IglooVec3 = IglooVec3 {
    x: -7.0,
    y: 7.0,
    z: -7.0,
};

/// How a target passes an output buffer of `need` elements.
#[derive(Clone, Copy, Debug)]
pub enum OutLen {
    /// A buffer of `len` elements (`len` may be below the need).
    Real(usize),
    /// NULL, with this length.
    Null(usize),
    /// A one-element buffer claimed to be this (impossible) size: above the library's limit,
    /// so refused before any write.
    Huge(usize),
}

impl OutLen {
    pub fn decode(input: &mut Input, need: usize) -> OutLen {
        match input.u8() % 16 {
            0 => OutLen::Null(0),
            1 => OutLen::Null(need.max(1)),
            2 => OutLen::Real(need.saturating_sub(1 + input.below(4) as usize)),
            3 => OutLen::Real(need + 1 + input.below(8) as usize),
            4 => OutLen::Huge(
                [
                    usize::MAX,
                    isize::MAX as usize / std::mem::size_of::<IglooVec3>() + 1,
                    isize::MAX as usize,
                ][input.below(3) as usize],
            ),
            5 => OutLen::Real(0),
            _ => OutLen::Real(need),
        }
    }

    /// The `out_len` the call is given.
    pub fn len(self) -> usize {
        match self {
            OutLen::Real(n) | OutLen::Null(n) | OutLen::Huge(n) => n,
        }
    }

    /// Elements to allocate (before the guard).
    fn alloc(self) -> Option<usize> {
        match self {
            OutLen::Real(n) => Some(n),
            OutLen::Null(_) => None,
            OutLen::Huge(_) => Some(1),
        }
    }
}

/// An output array, allocated with [`GUARD`] extra elements and filled with a sentinel.
pub struct OutBuf<T: Copy + PartialEq + std::fmt::Debug> {
    buf: Option<Vec<T>>,
    sentinel: T,
}

impl<T: Copy + PartialEq + std::fmt::Debug> OutBuf<T> {
    pub fn new(len: OutLen, sentinel: T) -> OutBuf<T> {
        OutBuf {
            buf: len.alloc().map(|n| vec![sentinel; n + GUARD]),
            sentinel,
        }
    }

    /// NULL, whatever the length.
    pub fn null(sentinel: T) -> OutBuf<T> {
        OutBuf {
            buf: None,
            sentinel,
        }
    }

    pub fn ptr(&mut self) -> *mut T {
        self.buf
            .as_mut()
            .map_or(std::ptr::null_mut(), |b| b.as_mut_ptr())
    }

    pub fn is_null(&self) -> bool {
        self.buf.is_none()
    }

    /// Checks nothing at or after `from` was written; returns the elements before it.
    #[track_caller]
    pub fn written(&self, from: usize, what: &str) -> &[T] {
        let Some(b) = &self.buf else { return &[] };
        let from = from.min(b.len());
        if let Some(i) = b[from..].iter().position(|v| *v != self.sentinel) {
            panic!(
                "{what}: element {} of the output was written (the result has {from}): {:?}",
                from + i,
                b[from + i]
            );
        }
        &b[..from]
    }
}

/// Whether `IGLOO_FUZZ_STRICT` is set. Without it the targets steer around the bugs listed in
/// fuzz/README.md, "Known open findings" (inputs in fuzz/open/), so that a run goes on looking
/// for new ones instead of finding those again (none does at present). With it every check is
/// the header's word. `.ci/fuzz` replays fuzz/open/ strict. Remove each guard when its bug is
/// fixed.
pub fn strict() -> bool {
    static STRICT: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *STRICT.get_or_init(|| std::env::var_os("IGLOO_FUZZ_STRICT").is_some())
}

/// How far from 1 a returned direction's length may be (the header promises unit directions).
pub const DIRECTION_TOLERANCE: f32 = 1e-5;

/// Checks a visibility result: `values` in [0, 1] (finite), directions unit and finite.
#[track_caller]
pub fn check_visibility(values: &[f32], directions: &[IglooVec3], what: &str) {
    for (i, &v) in values.iter().enumerate() {
        assert!(
            (0.0..=1.0).contains(&v),
            "{what}: visibility[{i}] = {v} is not in [0, 1]"
        );
    }
    for (i, d) in directions.iter().enumerate() {
        let l = (d.x * d.x + d.y * d.y + d.z * d.z).sqrt();
        assert!(
            l.is_finite() && (l - 1.0).abs() < DIRECTION_TOLERANCE,
            "{what}: direction[{i}] = {d:?} is not a unit vector"
        );
    }
}

/// Bitwise equality of float slices (NaN-safe, and -0 differs from 0).
pub fn same_bits(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

// ---------------------------------------------------------------------------------------------
// Loaders.

/// Whether `IGLOO_FUZZ_VERBOSE` is set: the loader targets then print what each input gave
/// (for replaying a corpus by hand: `IGLOO_FUZZ_VERBOSE=1 target/.../hair fuzz/corpus/hair/*`).
pub fn verbose() -> bool {
    static VERBOSE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *VERBOSE.get_or_init(|| std::env::var_os("IGLOO_FUZZ_VERBOSE").is_some())
}

/// The loaders' limits in the fuzz targets: small enough that an input which passes every
/// check still decodes in milliseconds, large enough for every seed. An allocation that goes
/// around these checks still shows, as libFuzzer's malloc and RSS limits.
pub fn load_limits() -> igloo::io::LoadLimits {
    igloo::io::LoadLimits {
        max_strands: 1 << 16,
        max_points: 1 << 18,
        max_triangles: 1 << 18,
        max_pixels: 1 << 20,
        // The exr crate's DWA decoder aborts on crafted sizes (its allocation cannot fail
        // softly): refused here as by default. fuzz/README.md, the exr finding.
        allow_dwa: false,
    }
}

/// The contract of a scene loader, on whatever it returned for the bytes it was given as `path`:
/// an `Ok` passes [`check_scene`]; an `Err` has a message and names `path`.
#[track_caller]
pub fn check_load(
    result: Result<igloo::io::SceneDescription, igloo::io::Error>,
    path: &std::path::Path,
    limits: &igloo::io::LoadLimits,
    what: &str,
) {
    match result {
        Ok(description) => {
            if verbose() {
                eprintln!(
                    "ok: {} strands, {} points, {} meshes, {} cameras, {} lights, {} warnings",
                    description.strands.counts.len(),
                    description.strands.points.len(),
                    description.meshes.len(),
                    description.cameras.len(),
                    description.lights.len(),
                    description.warnings.len()
                );
            }
            check_scene(&description, limits, what)
        }
        Err(e) => {
            if verbose() {
                eprintln!("error: {e}");
            }
            assert!(!e.message.is_empty(), "an error without a message");
            assert_eq!(e.path, path, "the error names another file");
        }
    }
}

/// The contract of a scene loader's success: everything finite and consistent, so that the
/// description builds a scene.
#[track_caller]
pub fn check_scene(d: &igloo::io::SceneDescription, limits: &igloo::io::LoadLimits, what: &str) {
    let s = &d.strands;
    if let Err(e) = s.validate() {
        panic!("{what}: the loader returned strands that do not validate: {e:?}");
    }
    assert!(
        s.counts.len() <= limits.max_strands,
        "{what}: too many strands"
    );
    assert!(
        s.points.len() <= limits.max_points,
        "{what}: too many points"
    );
    assert!(
        d.strand_colors.is_empty() || d.strand_colors.len() == s.points.len(),
        "{what}: {} strand colours for {} points",
        d.strand_colors.len(),
        s.points.len()
    );
    for c in &d.strand_colors {
        assert!(c.is_finite(), "{what}: strand colour {c} is not finite");
    }
    let mut triangles = 0usize;
    for m in &d.meshes {
        triangles += m.triangles.len();
        for p in &m.positions {
            assert!(
                p.is_finite(),
                "{what}: mesh {:?} vertex {p} is not finite",
                m.name
            );
        }
        for t in &m.triangles {
            for &i in t {
                assert!(
                    (i as usize) < m.positions.len(),
                    "{what}: mesh {:?} index {i} of {} vertices",
                    m.name,
                    m.positions.len()
                );
            }
        }
        assert_eq!(
            m.normals.len(),
            3 * m.triangles.len(),
            "{what}: mesh {:?} normals per corner",
            m.name
        );
        for n in &m.normals {
            assert!(
                n.is_finite() && (n.length() - 1.0).abs() < 1e-3,
                "{what}: mesh {:?} normal {n} is not a unit vector",
                m.name
            );
        }
        assert!(
            m.color.is_finite(),
            "{what}: mesh colour {} is not finite",
            m.color
        );
    }
    assert!(
        triangles <= limits.max_triangles,
        "{what}: too many triangles"
    );
    for c in &d.cameras {
        assert!(
            c.to_world.is_finite(),
            "{what}: camera {:?} transform",
            c.name
        );
        for fov in [c.horizontal_fov, c.vertical_fov].into_iter().flatten() {
            assert!(fov.is_finite(), "{what}: camera {:?} fov {fov}", c.name);
        }
    }
    for l in &d.lights {
        assert!(
            l.to_world.is_finite(),
            "{what}: light {:?} transform",
            l.name
        );
        assert!(
            l.radiance.is_finite(),
            "{what}: light {:?} radiance",
            l.name
        );
    }
    if let Some(m) = d.meters_per_unit {
        assert!(m.is_finite() && m > 0.0, "{what}: meters_per_unit {m}");
    }
    // The triangles the core gets are finite (Scene::new would refuse them otherwise).
    for t in d.triangles() {
        assert!(t.validate().is_ok(), "{what}: triangle {t:?}");
    }
}

/// The contract of an image loader's success: the stated size, within the limit, every texel
/// finite and >= 0.
#[track_caller]
pub fn check_image(img: &igloo::io::Image, limits: &igloo::io::LoadLimits, what: &str) {
    let n = img.width as usize * img.height as usize;
    assert_eq!(
        img.pixels.len(),
        n,
        "{what}: {}x{} image",
        img.width,
        img.height
    );
    assert!(n <= limits.max_pixels, "{what}: {n} pixels");
    for (i, p) in img.pixels.iter().enumerate() {
        for &c in p {
            assert!(c.is_finite() && c >= 0.0, "{what}: texel {i} is {p:?}");
        }
    }
}

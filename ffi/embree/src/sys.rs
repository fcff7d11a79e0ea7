//! The crate's only `unsafe` code: hand-written bindings to the Embree 3 functions used, and
//! the safe wrappers the rest of the crate is written against.
//!
//! * [`SceneBuilder`] / [`Scene`]: a device and one scene, released in `Drop` (scene first).
//!   Buffers are allocated by Embree (`rtcSetNewGeometryBuffer`, which pads them as its SIMD
//!   loads require) and filled by copying, so no Rust memory is shared with the library.
//! * [`Scene::occluded`]: `rtcOccluded1` with a per-call Rust closure as the intersection
//!   context's filter function (scene flag `RTC_SCENE_FLAG_CONTEXT_FILTER_FUNCTION`). The
//!   closure is reached through a struct that begins with the `RTCIntersectContext`, the
//!   documented way to hand per-ray state to a filter. A panic in the closure is caught at the
//!   FFI boundary, ends the query, and is resumed once Embree has returned.
//! * [`FlushDenormals`]: sets FTZ/DAZ (as Embree requires for performance) for a scope and
//!   restores the caller's MXCSR afterwards.
#![allow(unsafe_code)]

use std::any::Any;
use std::ffi::{c_char, c_int, c_void, CStr};
use std::panic::{self, AssertUnwindSafe};
use std::ptr;
use std::sync::Mutex;

use crate::{Error, ErrorCode};

/// Raw declarations, transcribed from `embree3/rtcore*.h` (3.13.5, whose `rtcore_config.h`
/// has `RTC_MAX_INSTANCE_LEVEL_COUNT 1` and `RTC_MIN_WIDTH 0`, which fix the context layout).
mod ffi {
    use std::ffi::{c_char, c_int, c_uint, c_void};

    pub type RTCDevice = *mut c_void;
    pub type RTCScene = *mut c_void;
    pub type RTCGeometry = *mut c_void;

    pub const RTC_INVALID_GEOMETRY_ID: c_uint = c_uint::MAX;

    // enum RTCDeviceProperty
    pub const RTC_DEVICE_PROPERTY_VERSION: c_int = 0;
    pub const RTC_DEVICE_PROPERTY_VERSION_MAJOR: c_int = 1;
    pub const RTC_DEVICE_PROPERTY_BACKFACE_CULLING_CURVES_ENABLED: c_int = 63;
    pub const RTC_DEVICE_PROPERTY_BACKFACE_CULLING_ENABLED: c_int = 65;
    pub const RTC_DEVICE_PROPERTY_FILTER_FUNCTION_SUPPORTED: c_int = 66;
    pub const RTC_DEVICE_PROPERTY_TRIANGLE_GEOMETRY_SUPPORTED: c_int = 96;
    pub const RTC_DEVICE_PROPERTY_CURVE_GEOMETRY_SUPPORTED: c_int = 99;
    pub const RTC_DEVICE_PROPERTY_POINT_GEOMETRY_SUPPORTED: c_int = 101;

    // enum RTCGeometryType
    pub const RTC_GEOMETRY_TYPE_TRIANGLE: c_int = 0;
    pub const RTC_GEOMETRY_TYPE_ROUND_LINEAR_CURVE: c_int = 16;
    pub const RTC_GEOMETRY_TYPE_SPHERE_POINT: c_int = 50;

    // enum RTCBufferType
    pub const RTC_BUFFER_TYPE_INDEX: c_int = 0;
    pub const RTC_BUFFER_TYPE_VERTEX: c_int = 1;
    pub const RTC_BUFFER_TYPE_FLAGS: c_int = 32;

    // enum RTCFormat
    pub const RTC_FORMAT_UCHAR: c_int = 0x1001;
    pub const RTC_FORMAT_UINT: c_int = 0x5001;
    pub const RTC_FORMAT_UINT3: c_int = 0x5003;
    pub const RTC_FORMAT_FLOAT3: c_int = 0x9003;
    pub const RTC_FORMAT_FLOAT4: c_int = 0x9004;

    // enum RTCSceneFlags
    pub const RTC_SCENE_FLAG_ROBUST: c_int = 1 << 2;
    pub const RTC_SCENE_FLAG_CONTEXT_FILTER_FUNCTION: c_int = 1 << 3;

    // enum RTCBuildQuality
    pub const RTC_BUILD_QUALITY_HIGH: c_int = 2;

    // enum RTCIntersectContextFlags
    pub const RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT: c_int = 0;

    /// `struct RTCRay`. The 16-byte alignment is required: `rtcOccluded1` uses aligned SIMD
    /// loads on it and crashes otherwise.
    #[repr(C, align(16))]
    pub struct RTCRay {
        pub org_x: f32,
        pub org_y: f32,
        pub org_z: f32,
        pub tnear: f32,
        pub dir_x: f32,
        pub dir_y: f32,
        pub dir_z: f32,
        pub time: f32,
        pub tfar: f32,
        pub mask: c_uint,
        pub id: c_uint,
        pub flags: c_uint,
    }

    /// `struct RTCIntersectContext` (no `instStackSize`, no `minWidthDistanceFactor` in this
    /// configuration). `rtcInitIntersectContext` is an inline header function, not a library
    /// symbol, so contexts are initialised field by field.
    #[repr(C)]
    pub struct RTCIntersectContext {
        pub flags: c_int,
        pub filter: Option<RTCFilterFunctionN>,
        pub inst_id: [c_uint; 1],
    }

    /// `struct RTCFilterFunctionNArguments`.
    #[repr(C)]
    pub struct RTCFilterFunctionNArguments {
        pub valid: *mut c_int,
        pub geometry_user_ptr: *mut c_void,
        pub context: *mut RTCIntersectContext,
        /// `RTCRayN`: SoA of `N` lanes; row 8, `tfar`, holds the candidate's distance.
        pub ray: *mut c_void,
        /// `RTCHitN`: SoA of `N` lanes; rows 0-2 the geometric normal, `primID` is `u32` row
        /// 5, `geomID` row 6.
        pub hit: *mut c_void,
        pub n: c_uint,
    }

    // Layouts of the C structs (x86-64 / aarch64 LP64).
    const _: () = assert!(std::mem::size_of::<RTCRay>() == 48);
    const _: () = assert!(std::mem::align_of::<RTCRay>() == 16);
    const _: () = assert!(std::mem::size_of::<RTCIntersectContext>() == 24);
    const _: () = assert!(std::mem::size_of::<RTCFilterFunctionNArguments>() == 48);

    pub type RTCFilterFunctionN = unsafe extern "C" fn(args: *const RTCFilterFunctionNArguments);
    pub type RTCErrorFunction =
        unsafe extern "C" fn(user_ptr: *mut c_void, code: c_int, message: *const c_char);

    extern "C" {
        pub fn rtcNewDevice(config: *const c_char) -> RTCDevice;
        pub fn rtcReleaseDevice(device: RTCDevice);
        pub fn rtcGetDeviceProperty(device: RTCDevice, prop: c_int) -> isize;
        pub fn rtcGetDeviceError(device: RTCDevice) -> c_int;
        pub fn rtcSetDeviceErrorFunction(
            device: RTCDevice,
            error: Option<RTCErrorFunction>,
            user_ptr: *mut c_void,
        );

        pub fn rtcNewScene(device: RTCDevice) -> RTCScene;
        pub fn rtcReleaseScene(scene: RTCScene);
        pub fn rtcSetSceneFlags(scene: RTCScene, flags: c_int);
        pub fn rtcSetSceneBuildQuality(scene: RTCScene, quality: c_int);
        pub fn rtcAttachGeometry(scene: RTCScene, geometry: RTCGeometry) -> c_uint;
        pub fn rtcCommitScene(scene: RTCScene);

        pub fn rtcNewGeometry(device: RTCDevice, kind: c_int) -> RTCGeometry;
        pub fn rtcReleaseGeometry(geometry: RTCGeometry);
        pub fn rtcCommitGeometry(geometry: RTCGeometry);
        pub fn rtcSetNewGeometryBuffer(
            geometry: RTCGeometry,
            kind: c_int,
            slot: c_uint,
            format: c_int,
            byte_stride: usize,
            item_count: usize,
        ) -> *mut c_void;

        pub fn rtcOccluded1(scene: RTCScene, context: *mut RTCIntersectContext, ray: *mut RTCRay);
    }
}

/// First error reported through the device's error callback (which may run on Embree's
/// build threads, hence the mutex).
type ErrorSink = Mutex<Option<(ErrorCode, String)>>;

fn error_code(code: c_int) -> ErrorCode {
    match code {
        1 => ErrorCode::Unknown,
        2 => ErrorCode::InvalidArgument,
        3 => ErrorCode::InvalidOperation,
        4 => ErrorCode::OutOfMemory,
        5 => ErrorCode::UnsupportedCpu,
        6 => ErrorCode::Cancelled,
        other => ErrorCode::Other(other),
    }
}

unsafe extern "C" fn on_device_error(user_ptr: *mut c_void, code: c_int, message: *const c_char) {
    // SAFETY: `user_ptr` is the `ErrorSink` boxed in `Device`, which outlives the callback's
    // registration; `message` is null or a NUL-terminated string valid during the call.
    let sink = unsafe { &*(user_ptr as *const ErrorSink) };
    let text = if message.is_null() {
        String::new()
    } else {
        unsafe { CStr::from_ptr(message) }
            .to_string_lossy()
            .into_owned()
    };
    if let Ok(mut first) = sink.lock() {
        first.get_or_insert((error_code(code), text));
    }
}

/// An Embree device with an error callback.
struct Device {
    raw: ffi::RTCDevice,
    errors: Box<ErrorSink>,
}

impl Device {
    fn new() -> Result<Device, Error> {
        // Default configuration: Embree's own threads only build BVHs; queries run on the
        // caller's threads.
        // SAFETY: a null config selects the defaults.
        let raw = unsafe { ffi::rtcNewDevice(ptr::null()) };
        if raw.is_null() {
            // SAFETY: a null device queries the error of a failed `rtcNewDevice`.
            let code = unsafe { ffi::rtcGetDeviceError(ptr::null_mut()) };
            return Err(Error::Embree {
                code: error_code(code),
                message: "rtcNewDevice failed".into(),
            });
        }
        let errors: Box<ErrorSink> = Box::new(Mutex::new(None));
        // SAFETY: the sink is heap-allocated, never moved, and outlives the registration
        // (`Drop` unregisters before freeing it).
        unsafe {
            ffi::rtcSetDeviceErrorFunction(
                raw,
                Some(on_device_error),
                &*errors as *const ErrorSink as *mut c_void,
            )
        };
        Ok(Device { raw, errors })
    }

    fn property(&self, prop: c_int) -> isize {
        // SAFETY: valid device; unknown properties only set an error code.
        unsafe { ffi::rtcGetDeviceProperty(self.raw, prop) }
    }

    /// Turns any error reported since the last check into `Err`, prefixed with `what`.
    fn check(&self, what: &str) -> Result<(), Error> {
        // SAFETY: valid device. Reading the code also clears it.
        let code = unsafe { ffi::rtcGetDeviceError(self.raw) };
        let reported = self.errors.lock().ok().and_then(|mut e| e.take());
        match (reported, code) {
            (Some((code, message)), _) => Err(Error::Embree {
                code,
                message: format!("{what}: {message}"),
            }),
            (None, 0) => Ok(()),
            (None, code) => Err(Error::Embree {
                code: error_code(code),
                message: what.to_string(),
            }),
        }
    }

    /// Fails unless the library has everything the estimators rely on.
    fn check_features(&self) -> Result<(), Error> {
        let major = self.property(ffi::RTC_DEVICE_PROPERTY_VERSION_MAJOR);
        if major != 3 {
            let version = self.property(ffi::RTC_DEVICE_PROPERTY_VERSION);
            return Err(Error::Unsupported(format!(
                "Embree 3 is required, the library reports version {version}"
            )));
        }
        let need = [
            (
                ffi::RTC_DEVICE_PROPERTY_FILTER_FUNCTION_SUPPORTED,
                true,
                "filter functions",
            ),
            (
                ffi::RTC_DEVICE_PROPERTY_TRIANGLE_GEOMETRY_SUPPORTED,
                true,
                "triangles",
            ),
            (
                ffi::RTC_DEVICE_PROPERTY_CURVE_GEOMETRY_SUPPORTED,
                true,
                "curves",
            ),
            (
                ffi::RTC_DEVICE_PROPERTY_POINT_GEOMETRY_SUPPORTED,
                true,
                "sphere points",
            ),
            (
                ffi::RTC_DEVICE_PROPERTY_BACKFACE_CULLING_ENABLED,
                false,
                "two-sided triangles",
            ),
            (
                ffi::RTC_DEVICE_PROPERTY_BACKFACE_CULLING_CURVES_ENABLED,
                false,
                "curve back hits",
            ),
        ];
        for (prop, want, what) in need {
            if (self.property(prop) != 0) != want {
                return Err(Error::Unsupported(format!(
                    "the Embree library was built without support for {what}"
                )));
            }
        }
        self.check("rtcGetDeviceProperty")
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        // SAFETY: valid device, released once; the callback is unregistered before the sink
        // it points to is freed.
        unsafe {
            ffi::rtcSetDeviceErrorFunction(self.raw, None, ptr::null_mut());
            ffi::rtcReleaseDevice(self.raw);
        }
    }
}

/// Owned scene handle.
struct RawScene(ffi::RTCScene);

impl Drop for RawScene {
    fn drop(&mut self) {
        // SAFETY: valid scene, released once.
        unsafe { ffi::rtcReleaseScene(self.0) }
    }
}

/// Owned geometry handle (the scene keeps its own reference once attached).
struct Geometry(ffi::RTCGeometry);

impl Drop for Geometry {
    fn drop(&mut self) {
        // SAFETY: valid geometry, our reference released once.
        unsafe { ffi::rtcReleaseGeometry(self.0) }
    }
}

/// Plain data that may be copied byte for byte into an Embree buffer: no padding, no
/// pointers.
trait BufferItem: Copy {}
impl BufferItem for u8 {}
impl BufferItem for u32 {}
impl BufferItem for [u32; 3] {}
impl BufferItem for [f32; 3] {}
impl BufferItem for [f32; 4] {}

/// A device and a scene being filled. Geometries get consecutive ids from 0.
pub(crate) struct SceneBuilder {
    // Field order is drop order: the scene before its device.
    scene: RawScene,
    device: Device,
}

impl SceneBuilder {
    /// New device (after checking its features) and an empty robust scene with context
    /// filter functions enabled.
    pub(crate) fn new() -> Result<SceneBuilder, Error> {
        let device = Device::new()?;
        device.check_features()?;
        // SAFETY: valid device.
        let raw = unsafe { ffi::rtcNewScene(device.raw) };
        if raw.is_null() {
            device.check("rtcNewScene")?;
            return Err(Error::Embree {
                code: ErrorCode::Unknown,
                message: "rtcNewScene returned null".into(),
            });
        }
        let scene = RawScene(raw);
        // SAFETY: valid scene; flag and quality values from the header.
        unsafe {
            ffi::rtcSetSceneFlags(
                scene.0,
                ffi::RTC_SCENE_FLAG_ROBUST | ffi::RTC_SCENE_FLAG_CONTEXT_FILTER_FUNCTION,
            );
            ffi::rtcSetSceneBuildQuality(scene.0, ffi::RTC_BUILD_QUALITY_HIGH);
        }
        device.check("scene setup")?;
        Ok(SceneBuilder { scene, device })
    }

    fn new_geometry(&self, kind: c_int) -> Result<Geometry, Error> {
        // SAFETY: valid device; `kind` from the header.
        let raw = unsafe { ffi::rtcNewGeometry(self.device.raw, kind) };
        self.device.check("rtcNewGeometry")?;
        if raw.is_null() {
            return Err(Error::Embree {
                code: ErrorCode::Unknown,
                message: "rtcNewGeometry returned null".into(),
            });
        }
        Ok(Geometry(raw))
    }

    /// Allocates buffer `kind` of `geometry` with one item per element of `data` and copies
    /// `data` into it.
    fn fill<T: BufferItem>(
        &self,
        geometry: &Geometry,
        kind: c_int,
        format: c_int,
        data: &[T],
    ) -> Result<(), Error> {
        let stride = std::mem::size_of::<T>();
        // SAFETY: valid geometry; Embree allocates `stride * len` bytes (plus its padding).
        let dst = unsafe {
            ffi::rtcSetNewGeometryBuffer(geometry.0, kind, 0, format, stride, data.len())
        };
        self.device.check("rtcSetNewGeometryBuffer")?;
        if dst.is_null() {
            return Err(Error::Embree {
                code: ErrorCode::OutOfMemory,
                message: "rtcSetNewGeometryBuffer returned null".into(),
            });
        }
        // SAFETY: `dst` holds at least `size_of_val(data)` writable bytes; `T` is plain data;
        // byte copies have no alignment requirement.
        unsafe {
            ptr::copy_nonoverlapping(
                data.as_ptr() as *const u8,
                dst as *mut u8,
                std::mem::size_of_val(data),
            )
        };
        Ok(())
    }

    /// Commits `geometry`, attaches it and returns its id.
    fn attach(&self, geometry: Geometry) -> Result<u32, Error> {
        // SAFETY: valid geometry and scene; the scene retains the geometry, and `geometry`
        // (our reference) is released when it goes out of scope.
        let id = unsafe {
            ffi::rtcCommitGeometry(geometry.0);
            ffi::rtcAttachGeometry(self.scene.0, geometry.0)
        };
        self.device.check("attaching a geometry")?;
        Ok(id)
    }

    /// Adds round linear curve segments, each given by its own two float4 vertices
    /// `(x, y, z, radius)`, with no neighbour flags. Primitive `i` is `segments[i]`.
    /// Must not be empty.
    pub(crate) fn add_round_segments(&mut self, segments: &[[[f32; 4]; 2]]) -> Result<u32, Error> {
        let count = u32::try_from(segments.len())
            .ok()
            .filter(|&n| n > 0 && n <= u32::MAX / 2)
            .ok_or_else(|| Error::InvalidInput("segment count out of range".into()))?;
        let geometry = self.new_geometry(ffi::RTC_GEOMETRY_TYPE_ROUND_LINEAR_CURVE)?;
        let vertices: Vec<[f32; 4]> = segments.iter().flatten().copied().collect();
        let index: Vec<u32> = (0..count).map(|i| 2 * i).collect();
        let flags = vec![0u8; segments.len()];
        self.fill(
            &geometry,
            ffi::RTC_BUFFER_TYPE_VERTEX,
            ffi::RTC_FORMAT_FLOAT4,
            &vertices,
        )?;
        self.fill(
            &geometry,
            ffi::RTC_BUFFER_TYPE_INDEX,
            ffi::RTC_FORMAT_UINT,
            &index,
        )?;
        self.fill(
            &geometry,
            ffi::RTC_BUFFER_TYPE_FLAGS,
            ffi::RTC_FORMAT_UCHAR,
            &flags,
        )?;
        self.attach(geometry)
    }

    /// Adds spheres `(x, y, z, radius)`; primitive `i` is `spheres[i]`. Must not be empty.
    pub(crate) fn add_spheres(&mut self, spheres: &[[f32; 4]]) -> Result<u32, Error> {
        if spheres.is_empty() || u32::try_from(spheres.len()).is_err() {
            return Err(Error::InvalidInput("sphere count out of range".into()));
        }
        let geometry = self.new_geometry(ffi::RTC_GEOMETRY_TYPE_SPHERE_POINT)?;
        self.fill(
            &geometry,
            ffi::RTC_BUFFER_TYPE_VERTEX,
            ffi::RTC_FORMAT_FLOAT4,
            spheres,
        )?;
        self.attach(geometry)
    }

    /// Adds triangles (three vertices each, unshared); primitive `i` is `triangles[i]`. Must
    /// not be empty.
    pub(crate) fn add_triangles(&mut self, triangles: &[[[f32; 3]; 3]]) -> Result<u32, Error> {
        let count = u32::try_from(triangles.len())
            .ok()
            .filter(|&n| n > 0 && n <= u32::MAX / 3)
            .ok_or_else(|| Error::InvalidInput("triangle count out of range".into()))?;
        let geometry = self.new_geometry(ffi::RTC_GEOMETRY_TYPE_TRIANGLE)?;
        let vertices: Vec<[f32; 3]> = triangles.iter().flatten().copied().collect();
        let index: Vec<[u32; 3]> = (0..count).map(|i| [3 * i, 3 * i + 1, 3 * i + 2]).collect();
        self.fill(
            &geometry,
            ffi::RTC_BUFFER_TYPE_VERTEX,
            ffi::RTC_FORMAT_FLOAT3,
            &vertices,
        )?;
        self.fill(
            &geometry,
            ffi::RTC_BUFFER_TYPE_INDEX,
            ffi::RTC_FORMAT_UINT3,
            &index,
        )?;
        self.attach(geometry)
    }

    /// Builds the BVH.
    pub(crate) fn commit(self) -> Result<Scene, Error> {
        // SAFETY: valid scene.
        unsafe { ffi::rtcCommitScene(self.scene.0) };
        self.device.check("rtcCommitScene")?;
        Ok(Scene {
            scene: self.scene,
            _device: self.device,
        })
    }
}

/// A hit candidate handed to the [`Scene::occluded`] filter.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Hit {
    /// Id returned when the geometry was added.
    pub(crate) geom_id: u32,
    /// Index of the primitive in that geometry.
    pub(crate) prim_id: u32,
    /// Distance along the ray, in units of its direction.
    pub(crate) t: f32,
    /// The unnormalised geometric normal at the hit.
    pub(crate) normal: [f32; 3],
}

/// A committed scene: immutable, queried concurrently from any thread.
pub(crate) struct Scene {
    // Field order is drop order: the scene before its device.
    scene: RawScene,
    _device: Device,
}

// SAFETY: after `rtcCommitScene` the scene is never modified, and Embree documents queries on
// a committed scene as thread-safe. The error sink is a mutex.
unsafe impl Send for Scene {}
// SAFETY: as above; `&Scene` only allows queries.
unsafe impl Sync for Scene {}

/// Per-query context: Embree hands the filter a pointer to `base`, the first field, which is
/// therefore a pointer to the whole struct.
#[repr(C)]
struct FilterContext<F> {
    base: ffi::RTCIntersectContext,
    filter: *mut F,
    panic: Option<Box<dyn Any + Send>>,
}

/// Context filter: calls the query's closure for every valid lane; `false` rejects the hit
/// (the query goes on), `true` accepts it (an occlusion query ends).
unsafe extern "C" fn filter_trampoline<F: FnMut(Hit) -> bool>(
    args: *const ffi::RTCFilterFunctionNArguments,
) {
    // SAFETY: Embree passes valid arguments for `n` lanes, and `context` is the `base` field
    // of the `FilterContext<F>` built by `Scene::occluded`, alive for the whole query and not
    // otherwise accessed while Embree runs.
    unsafe {
        let args = &*args;
        let ctx = &mut *(args.context as *mut FilterContext<F>);
        let n = args.n as usize;
        let hit = args.hit as *const u32;
        let ray = args.ray as *const f32;
        for lane in 0..n {
            let valid = args.valid.add(lane);
            if *valid == 0 {
                continue;
            }
            if ctx.panic.is_some() {
                // Accept: ends the query as soon as possible.
                continue;
            }
            let h = Hit {
                prim_id: *hit.add(5 * n + lane),
                geom_id: *hit.add(6 * n + lane),
                t: *ray.add(8 * n + lane),
                normal: [0, 1, 2].map(|row| f32::from_bits(*hit.add(row * n + lane))),
            };
            let filter = &mut *ctx.filter;
            match panic::catch_unwind(AssertUnwindSafe(|| filter(h))) {
                Ok(true) => {}
                Ok(false) => *valid = 0,
                Err(payload) => ctx.panic = Some(payload),
            }
        }
    }
}

impl Scene {
    /// Occlusion query on `origin + t dir`, `t_min <= t <= t_max`. Every hit candidate is
    /// passed to `filter`; the query ends at the first one it accepts and returns `true`, or
    /// returns `false` once all were rejected. Rays with non-finite components, a zero
    /// direction or an empty or negative range are not traced (`false`). A panic in `filter`
    /// is resumed after the query.
    pub(crate) fn occluded<F: FnMut(Hit) -> bool>(
        &self,
        origin: [f32; 3],
        dir: [f32; 3],
        t_min: f32,
        t_max: f32,
        filter: &mut F,
    ) -> bool {
        let finite = origin.iter().chain(&dir).all(|v| v.is_finite());
        let nonzero = dir.iter().any(|&v| v != 0.0);
        let range = t_min >= 0.0 && t_min.is_finite() && t_max >= t_min;
        if !(finite && nonzero && range) {
            return false;
        }
        let mut ray = ffi::RTCRay {
            org_x: origin[0],
            org_y: origin[1],
            org_z: origin[2],
            tnear: t_min,
            dir_x: dir[0],
            dir_y: dir[1],
            dir_z: dir[2],
            time: 0.0,
            tfar: t_max,
            mask: u32::MAX,
            id: 0,
            flags: 0,
        };
        let mut ctx = FilterContext {
            base: ffi::RTCIntersectContext {
                flags: ffi::RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT,
                filter: Some(filter_trampoline::<F>),
                inst_id: [ffi::RTC_INVALID_GEOMETRY_ID],
            },
            filter: filter as *mut F,
            panic: None,
        };
        let ctx_ptr: *mut FilterContext<F> = &mut ctx;
        // SAFETY: committed scene; `ray` is 16-byte aligned and valid (checked above); the
        // context outlives the call and starts with the `RTCIntersectContext`.
        unsafe { ffi::rtcOccluded1(self.scene.0, ctx_ptr.cast(), &mut ray) };
        if let Some(payload) = ctx.panic.take() {
            panic::resume_unwind(payload);
        }
        // Embree marks an occluded ray with tfar = -inf.
        ray.tfar == f32::NEG_INFINITY
    }
}

/// Sets the MXCSR flush-to-zero (bit 15) and denormals-are-zero (bit 6) flags for its
/// lifetime and restores the previous value on drop, so the caller's own arithmetic is not
/// affected. A no-op off x86-64.
pub(crate) struct FlushDenormals {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

impl FlushDenormals {
    /// Sets FTZ/DAZ on the current thread.
    #[allow(deprecated)] // _mm_getcsr/_mm_setcsr: deprecated in favour of inline asm, still correct.
    pub(crate) fn new() -> FlushDenormals {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_getcsr, _mm_setcsr};
            // SAFETY: SSE is part of the x86-64 baseline; only the FTZ/DAZ bits change.
            let saved = unsafe { _mm_getcsr() };
            unsafe { _mm_setcsr(saved | (1 << 15) | (1 << 6)) };
            FlushDenormals { saved }
        }
        #[cfg(not(target_arch = "x86_64"))]
        FlushDenormals {}
    }
}

impl Drop for FlushDenormals {
    #[allow(deprecated)]
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: restores the value read in `new`.
        unsafe {
            std::arch::x86_64::_mm_setcsr(self.saved)
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_triangle() -> Scene {
        let mut builder = SceneBuilder::new().unwrap();
        let id = builder
            .add_triangles(&[[[-1.0, -1.0, 1.0], [1.0, -1.0, 1.0], [0.0, 1.0, 1.0]]])
            .unwrap();
        assert_eq!(id, 0);
        builder.commit().unwrap()
    }

    #[test]
    fn filter_sees_hits_and_decides() {
        let scene = one_triangle();
        let mut seen = Vec::new();
        let mut reject = |h: Hit| {
            seen.push((h.geom_id, h.prim_id));
            false
        };
        assert!(!scene.occluded([0.0; 3], [0.0, 0.0, 1.0], 0.0, f32::INFINITY, &mut reject));
        assert_eq!(seen, [(0, 0)]);
        let mut accept = |_: Hit| true;
        assert!(scene.occluded([0.0; 3], [0.0, 0.0, 1.0], 0.0, f32::INFINITY, &mut accept));
        assert!(!scene.occluded([0.0; 3], [0.0, 0.0, 1.0], 0.0, 0.5, &mut accept));
        // Invalid rays are not traced.
        assert!(!scene.occluded([0.0; 3], [0.0; 3], 0.0, 1.0, &mut accept));
        assert!(!scene.occluded([f32::NAN; 3], [0.0, 0.0, 1.0], 0.0, 1.0, &mut accept));
        assert!(!scene.occluded([0.0; 3], [0.0, 0.0, 1.0], -1.0, 2.0, &mut accept));
    }

    #[test]
    fn panic_in_filter_is_resumed_after_the_query() {
        let scene = one_triangle();
        let result = panic::catch_unwind(AssertUnwindSafe(|| {
            scene.occluded([0.0; 3], [0.0, 0.0, 1.0], 0.0, f32::INFINITY, &mut |_| {
                panic!("filter panicked")
            })
        }));
        let payload = result.unwrap_err();
        assert_eq!(payload.downcast_ref::<&str>(), Some(&"filter panicked"));
        // The scene is still usable.
        assert!(scene.occluded([0.0; 3], [0.0, 0.0, 1.0], 0.0, f32::INFINITY, &mut |_| true));
    }

    #[test]
    fn embree_errors_become_errors() {
        let builder = SceneBuilder::new().unwrap();
        match builder.new_geometry(12345) {
            Err(Error::Embree { message, .. }) => {
                // Embree's own message, from the error callback, after the failing call.
                assert_eq!(message, "rtcNewGeometry: invalid geometry type");
            }
            Err(other) => panic!("{other:?}"),
            Ok(_) => panic!("an invalid geometry type was accepted"),
        }
        // The error was consumed: the builder still works.
        builder
            .new_geometry(ffi::RTC_GEOMETRY_TYPE_TRIANGLE)
            .unwrap();
    }
}

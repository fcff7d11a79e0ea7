//! `IglooLayout`: the igloo, an equal-area subdivision of the hemisphere into faces (§2.1).

use crate::boundary::{boundary, guard, object, out_ptr, IglooStatus};
use igloo_core::{Layout, LayoutParams};

/// The most faces per hemisphere a layout accepts.
pub const IGLOO_MAX_FACES: u32 = 65536;
const _: () = assert!(IGLOO_MAX_FACES == igloo_core::MAX_FACES);

/// An igloo layout: the hemisphere cut into rings of faces of exactly equal solid angle,
/// `2*pi / face_count` steradians each. Built once and shared by every shading point.
///
/// Opaque. Create with `igloo_layout_new`, release with `igloo_layout_free`. Immutable once
/// built: a `const IglooLayout *` may be used by any number of threads at once.
pub struct IglooLayout {
    pub(crate) inner: Layout,
}

/// Builds the exact equal-area layout with `faces_per_hemisphere` faces (1 to
/// `IGLOO_MAX_FACES`): a top cap and `rings` rings after it, every face with solid angle
/// `2*pi / faces_per_hemisphere`. `rings = 0` picks the ring count whose faces are closest to
/// square (a good default); otherwise it must be from 1 to `faces_per_hemisphere - 1`.
/// Typical face counts are 64 to 1024; the per-point cost grows with the face count.
///
/// On `IGLOO_OK`, `*out_layout` receives a new layout that the caller owns and must release with
/// `igloo_layout_free`; on failure `*out_layout` is left untouched.
///
/// Returns `IGLOO_ERROR_NULL_POINTER` if `out_layout` is NULL, `IGLOO_ERROR_INVALID_ARGUMENT`
/// for a face or ring count out of range, `IGLOO_ERROR_PANIC` on an internal bug.
/// Thread-safe.
///
/// # Safety
/// `out_layout` must be NULL or point to writable storage for one pointer.
#[no_mangle]
pub unsafe extern "C" fn igloo_layout_new(
    faces_per_hemisphere: u32,
    rings: u32,
    out_layout: *mut *mut IglooLayout,
) -> IglooStatus {
    boundary(|| {
        let out = out_ptr(out_layout, "out_layout")?;
        let params = LayoutParams {
            rings: (rings != 0).then_some(rings),
            ..LayoutParams::new(faces_per_hemisphere)
        };
        let layout = Box::new(IglooLayout {
            inner: Layout::new(params)?,
        });
        // SAFETY: `out` was checked non-NULL and aligned; the caller promises it is writable.
        unsafe { out.write(Box::into_raw(layout)) };
        Ok(())
    })
}

/// Faces per hemisphere of `layout` (a strand point has twice as many values, one hemisphere
/// after the other); 0 when `layout` is NULL. Thread-safe.
///
/// # Safety
/// `layout` must be NULL or a live layout from `igloo_layout_new`.
#[no_mangle]
pub unsafe extern "C" fn igloo_layout_face_count(layout: *const IglooLayout) -> u32 {
    guard(0, || {
        // SAFETY: the caller promises `layout` is NULL or live.
        match unsafe { object(layout, "layout") } {
            Ok(l) => l.inner.face_count() as u32,
            Err(_) => 0,
        }
    })
}

/// Releases a layout. NULL is a no-op. The layout must not be in use by another thread, and
/// must not be used again.
///
/// # Safety
/// `layout` must be NULL or a layout from `igloo_layout_new` not yet freed.
#[no_mangle]
pub unsafe extern "C" fn igloo_layout_free(layout: *mut IglooLayout) {
    guard((), || {
        if !layout.is_null() {
            // SAFETY: the caller promises this is a live layout from `Box::into_raw`.
            drop(unsafe { Box::from_raw(layout) });
        }
    })
}

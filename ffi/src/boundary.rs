//! The boundary: status codes, the thread-local last error, the one helper every exported body
//! runs inside, and the checks that turn C pointers and counts into Rust references and slices.

use std::cell::RefCell;
use std::ffi::c_char;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::thread::LocalKey;

/// What a fallible call did. Every function that can fail returns one of these; its outputs
/// are written only when it returns `IGLOO_OK`, and otherwise `igloo_last_error_message()`
/// says what went wrong in words. More codes may be added; treat any non-zero value as failure.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
// The variants carry the library prefix so that the header's values read `IGLOO_OK`,
// `IGLOO_ERROR_NULL_POINTER`, ... (cbindgen upper-snake-cases them).
#[allow(clippy::enum_variant_names)]
pub enum IglooStatus {
    /// Success: the outputs were written.
    IglooOk = 0,
    /// A pointer argument that must not be NULL was NULL (an array pointer may be NULL only
    /// when its count is 0).
    IglooErrorNullPointer = 1,
    /// An argument is out of range: NaN or infinite, a zero or non-unit normal, a width that is
    /// not > 0, an opacity outside [0, 1], a count beyond its limit, unknown flags, an options
    /// struct whose `size` this library does not know.
    IglooErrorInvalidArgument = 2,
    /// An output buffer is shorter than the result (the message gives the length needed).
    IglooErrorBufferTooSmall = 3,
    /// An internal bug, caught at the boundary before it could unwind into the caller. The
    /// library is still usable; please report the message.
    IglooErrorPanic = 4,
}

/// Why a call failed, on its way to becoming a status and a message.
#[derive(Debug)]
pub(crate) struct Failure {
    pub(crate) status: IglooStatus,
    pub(crate) message: String,
}

impl Failure {
    pub(crate) fn null(message: impl Into<String>) -> Failure {
        Failure {
            status: IglooStatus::IglooErrorNullPointer,
            message: message.into(),
        }
    }
    pub(crate) fn invalid(message: impl Into<String>) -> Failure {
        Failure {
            status: IglooStatus::IglooErrorInvalidArgument,
            message: message.into(),
        }
    }
    pub(crate) fn buffer_too_small(need: usize, got: usize) -> Failure {
        Failure {
            status: IglooStatus::IglooErrorBufferTooSmall,
            message: format!("output buffer too small: need {need} elements, got {got}"),
        }
    }
}

impl From<igloo_core::Error> for Failure {
    fn from(e: igloo_core::Error) -> Failure {
        match e {
            igloo_core::Error::InvalidArgument(_) => Failure::invalid(e.to_string()),
            igloo_core::Error::BufferTooSmall { need, got } => Failure::buffer_too_small(need, got),
        }
    }
}

/// Runs `f` with this thread's value of `local` (or a fresh one, should the thread-local be gone
/// or in use further up this thread's stack), so that calls keep their buffers between them.
pub(crate) fn with_local<S: Default + 'static, T>(
    local: &'static LocalKey<RefCell<S>>,
    f: impl FnOnce(&mut S) -> T,
) -> T {
    let mut f = Some(f);
    let r = local.try_with(|s| match s.try_borrow_mut() {
        Ok(mut s) => Some((f.take().unwrap())(&mut s)),
        Err(_) => None,
    });
    match r {
        Ok(Some(value)) => value,
        _ => (f.take().unwrap())(&mut S::default()),
    }
}

thread_local! {
    /// The last failure's message on this thread, NUL-terminated. Kept as one buffer that is
    /// cleared in place, so that a successful call does not free it.
    static LAST_ERROR: RefCell<Vec<u8>> = const { RefCell::new(Vec::new()) };
}

fn set_last_error(message: &str) {
    let _ = LAST_ERROR.try_with(|e| {
        if let Ok(mut e) = e.try_borrow_mut() {
            e.clear();
            // A C string ends at its first NUL; keep the message whole by dropping any inside.
            e.extend(message.bytes().filter(|&b| b != 0));
            e.push(0);
        }
    });
}

fn clear_last_error() {
    set_last_error("");
}

/// What `igloo_last_error_message` returns when there is no message.
const EMPTY: &[u8] = b"\0";

/// The message of the last failed call on the calling thread, as a NUL-terminated UTF-8
/// string; `""` when the last fallible call on this thread succeeded, or none was made.
///
/// Thread-local: a failure on one thread never changes another thread's message. The string is
/// owned by the library: do not free it. It stays valid until the next call on the same thread
/// of a function that returns `IglooStatus`; copy it to keep it longer. Never NULL.
#[no_mangle]
pub extern "C" fn igloo_last_error_message() -> *const c_char {
    guard(EMPTY.as_ptr().cast(), || {
        LAST_ERROR
            .try_with(|e| match e.try_borrow() {
                Ok(e) if !e.is_empty() => e.as_ptr().cast(),
                _ => EMPTY.as_ptr().cast(),
            })
            .unwrap_or(EMPTY.as_ptr().cast())
    })
}

/// Runs `body` so that no panic unwinds out of it: a panic is caught, its message recorded as
/// the thread's last error, and `on_panic` returned. Every exported function's body runs in
/// here, either directly (functions that cannot fail) or through [`boundary`].
pub(crate) fn guard<T>(on_panic: T, body: impl FnOnce() -> T) -> T {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(value) => value,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic payload".to_string());
            set_last_error(&format!(
                "internal error (a panic caught at the C boundary; please report it): {what}"
            ));
            // A payload whose destructor panics again must not escape either.
            let _ = catch_unwind(AssertUnwindSafe(move || drop(payload)));
            on_panic
        }
    }
}

/// The body of every fallible exported function: clears the thread's last error, runs `body`
/// inside [`guard`], and turns its failure (or a panic) into a status and a message.
pub(crate) fn boundary(body: impl FnOnce() -> Result<(), Failure>) -> IglooStatus {
    clear_last_error();
    guard(IglooStatus::IglooErrorPanic, || match body() {
        Ok(()) => IglooStatus::IglooOk,
        Err(failure) => {
            set_last_error(&failure.message);
            failure.status
        }
    })
}

/// The largest element count of an array of `T` that a slice can describe.
fn max_len<T>() -> usize {
    isize::MAX as usize / std::mem::size_of::<T>().max(1)
}

/// A read-only C array of `count` elements as a slice. A count above `limit` is refused before
/// the pointer is looked at (so `SIZE_MAX` is an invalid argument, never a crash); a NULL
/// pointer with count 0 is the empty array.
///
/// # Safety
/// When `ptr` is not NULL and `count <= limit`, `ptr` must point to `count` initialised
/// elements that stay valid and unchanged for `'a`.
pub(crate) unsafe fn array<'a, T>(
    ptr: *const T,
    count: usize,
    name: &str,
    limit: usize,
) -> Result<&'a [T], Failure> {
    let limit = limit.min(max_len::<T>());
    if count > limit {
        return Err(Failure::invalid(format!(
            "{name}: count {count} exceeds the limit of {limit}"
        )));
    }
    if count == 0 {
        return Ok(&[]);
    }
    if ptr.is_null() {
        return Err(Failure::null(format!(
            "{name} is NULL but its count is {count}"
        )));
    }
    if !ptr.is_aligned() {
        return Err(Failure::invalid(format!(
            "{name} is not aligned for its element type"
        )));
    }
    // SAFETY: non-NULL, aligned, `count * size_of::<T>() <= isize::MAX`, and the caller
    // promises `count` valid elements.
    Ok(unsafe { std::slice::from_raw_parts(ptr, count) })
}

/// A struct versioned by its leading `u32` size, read over `value` (its defaults): an older
/// caller's struct is shorter, and the fields it lacks keep their defaults. `known` lists the
/// sizes this library accepts, oldest first; `fill` says how to set the size, for the error.
/// NULL is refused.
///
/// # Safety
/// `T` must be `repr(C)`, begin with its `u32` size, and hold only plain numbers (any bytes are
/// a value of it). When `ptr` is not NULL it must point to at least `ptr->size` readable bytes.
pub(crate) unsafe fn read_sized<T: Copy>(
    ptr: *const T,
    name: &str,
    known: &[usize],
    fill: &str,
    mut value: T,
) -> Result<T, Failure> {
    if ptr.is_null() {
        return Err(Failure::null(format!("{name} is NULL")));
    }
    if !ptr.is_aligned() {
        return Err(Failure::invalid(format!("{name} is not aligned")));
    }
    // SAFETY: every version of the struct begins with its `u32` size.
    let size = unsafe { ptr.cast::<u32>().read() } as usize;
    if !known.contains(&size) || size > std::mem::size_of::<T>() {
        return Err(Failure::invalid(format!(
            "{name}->size is {size}; this library knows sizes {known:?} ({fill}; a larger \
             size means a header newer than the library)"
        )));
    }
    // SAFETY: the caller's struct holds `size <= size_of::<T>()` readable bytes, `value` is a
    // distinct local, and any bytes are a value of `T`.
    unsafe {
        std::ptr::copy_nonoverlapping(ptr.cast::<u8>(), (&mut value as *mut T).cast::<u8>(), size)
    };
    Ok(value)
}

/// A read-only C object as a reference; NULL is refused.
///
/// # Safety
/// When `ptr` is not NULL it must point to a valid `T` that outlives `'a`.
pub(crate) unsafe fn object<'a, T>(ptr: *const T, name: &str) -> Result<&'a T, Failure> {
    if ptr.is_null() {
        return Err(Failure::null(format!("{name} is NULL")));
    }
    if !ptr.is_aligned() {
        return Err(Failure::invalid(format!("{name} is not aligned")));
    }
    // SAFETY: non-NULL and aligned; validity is the caller's promise.
    Ok(unsafe { &*ptr })
}

/// An output pointer, checked but not yet written: outputs are written only once the call has
/// succeeded.
pub(crate) fn out_ptr<T>(ptr: *mut T, name: &str) -> Result<*mut T, Failure> {
    if ptr.is_null() {
        return Err(Failure::null(format!("{name} is NULL")));
    }
    if !ptr.is_aligned() {
        return Err(Failure::invalid(format!("{name} is not aligned")));
    }
    Ok(ptr)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CStr;

    fn last_error() -> String {
        // SAFETY: igloo_last_error_message never returns NULL and the string is NUL-terminated.
        unsafe { CStr::from_ptr(igloo_last_error_message()) }
            .to_str()
            .unwrap()
            .to_string()
    }

    #[test]
    fn a_panic_becomes_a_status_and_a_message() {
        let status = boundary(|| panic!("deliberate test panic {}", 42));
        assert_eq!(status, IglooStatus::IglooErrorPanic);
        let message = last_error();
        assert!(message.contains("deliberate test panic 42"), "{message}");
        assert!(message.contains("panic"), "{message}");

        // A panic with a non-string payload is caught too.
        let status = boundary(|| std::panic::panic_any(7u32));
        assert_eq!(status, IglooStatus::IglooErrorPanic);
        assert!(last_error().contains("unknown panic payload"));

        // The next successful call clears the message; the library is still usable.
        assert_eq!(boundary(|| Ok(())), IglooStatus::IglooOk);
        assert_eq!(last_error(), "");
    }

    #[test]
    fn a_panic_in_a_value_returning_body_gives_its_fallback() {
        assert_eq!(guard(0u32, || panic!("face count panic")), 0);
        assert!(last_error().contains("face count panic"));
    }

    #[test]
    fn failures_set_the_message_and_status() {
        let s = boundary(|| Err(Failure::invalid("bad width")));
        assert_eq!(s, IglooStatus::IglooErrorInvalidArgument);
        assert_eq!(last_error(), "bad width");
        let s = boundary(|| Err(Failure::null("nul\0inside")));
        assert_eq!(s, IglooStatus::IglooErrorNullPointer);
        assert_eq!(last_error(), "nulinside");
    }

    #[test]
    fn messages_are_per_thread() {
        let _ = boundary(|| Err(Failure::invalid("main thread")));
        std::thread::spawn(|| {
            assert_eq!(last_error(), "");
            let _ = boundary(|| Err(Failure::invalid("other thread")));
            assert_eq!(last_error(), "other thread");
        })
        .join()
        .unwrap();
        assert_eq!(last_error(), "main thread");
    }

    #[test]
    fn arrays_check_counts_before_pointers() {
        let none: *const f32 = std::ptr::null();
        // SAFETY: these calls never dereference the NULL pointer.
        unsafe {
            assert_eq!(array(none, 0, "a", 10).unwrap().len(), 0);
            let e = array(none, usize::MAX, "a", usize::MAX).unwrap_err();
            assert_eq!(e.status, IglooStatus::IglooErrorInvalidArgument);
            let e = array(none, 11, "a", 10).unwrap_err();
            assert_eq!(e.status, IglooStatus::IglooErrorInvalidArgument);
            let e = array(none, 3, "a", 10).unwrap_err();
            assert_eq!(e.status, IglooStatus::IglooErrorNullPointer);
        }
        let xs = [1.0f32, 2.0];
        // SAFETY: `xs` holds two floats.
        assert_eq!(unsafe { array(xs.as_ptr(), 2, "xs", 10) }.unwrap(), &xs);
    }
}

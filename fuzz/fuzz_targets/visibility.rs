//! `igloo_visibility` with arguments decoded from arbitrary bytes: the layout's face and ring
//! counts, the point and its (sometimes not unit) normal, segments with any floats (NaN,
//! infinities, zero or negative widths, opacities outside [0, 1]), counts that lie (above every
//! limit, or with a NULL pointer), options of any `size` and flags, and output buffers too short,
//! too long, NULL or claimed impossibly large.
//!
//! Checked on every call: the status and message contract; nothing written on failure, and on
//! success only the `need` values (visibility in [0, 1], unit directions); the same arguments
//! give the same bits again; no segments means every face is fully visible; one more segment
//! never makes a face more visible.
#![no_main]

use igloo_fuzz::igloo_ffi::*;
use igloo_fuzz::*;
use libfuzzer_sys::fuzz_target;

/// How the segments are passed.
enum Segs {
    /// A real array (possibly empty, passed as a dangling-free empty Vec pointer).
    Real(Vec<IglooSegment>),
    /// NULL with this count.
    Null(usize),
    /// A one-segment array claimed to hold this many (above the limit).
    Huge(Vec<IglooSegment>, usize),
}

impl Segs {
    fn args(&self) -> (*const IglooSegment, usize) {
        match self {
            Segs::Real(v) if v.is_empty() => (std::ptr::null(), 0),
            Segs::Real(v) => (v.as_ptr(), v.len()),
            Segs::Null(n) => (std::ptr::null(), *n),
            Segs::Huge(v, n) => (v.as_ptr(), *n),
        }
    }
}

fn segment(input: &mut Input) -> IglooSegment {
    IglooSegment {
        p0: input.point(),
        p1: input.point(),
        width: input.float_in(1e-4, 0.5),
        opacity: input.float_in(0.0, 1.0),
    }
}

/// One `igloo_visibility` call with fresh guarded buffers; the checked result on success.
#[allow(clippy::too_many_arguments)]
fn call(
    layout: *const IglooLayout,
    point: IglooVec3,
    normal: IglooVec3,
    segs: &Segs,
    options: &Option<IglooVisibilityOptions>,
    out: OutLen,
    want_directions: bool,
    need: usize,
) -> (IglooStatus, Option<(Vec<f32>, Vec<IglooVec3>)>) {
    let mut vis = OutBuf::new(out, SENTINEL_F32);
    let mut dirs = if want_directions {
        OutBuf::new(out, SENTINEL_VEC3)
    } else {
        OutBuf::null(SENTINEL_VEC3)
    };
    let (sp, sn) = segs.args();
    // SAFETY: every pointer is NULL or valid for its count, except the `Huge` ones, whose
    // counts are above the limits and so are refused before the pointer is read; `options`
    // is a whole struct whatever its `size` says.
    let status = unsafe {
        igloo_visibility(
            layout,
            point,
            normal,
            sp,
            sn,
            ptr_of(options),
            vis.ptr(),
            dirs.ptr(),
            out.len(),
        )
    };
    if !check_status(status, "igloo_visibility") {
        vis.written(0, "igloo_visibility failed but wrote visibility");
        dirs.written(0, "igloo_visibility failed but wrote directions");
        return (status, None);
    }
    assert!(
        !matches!(segs, Segs::Null(n) | Segs::Huge(_, n) if *n > 0),
        "igloo_visibility accepted a NULL or impossibly long segment array"
    );
    assert!(
        matches!(out, OutLen::Real(n) if n >= need),
        "igloo_visibility succeeded with out_len {out:?} for {need} values"
    );
    let v = vis.written(need, "igloo_visibility").to_vec();
    let d = dirs.written(need, "igloo_visibility directions").to_vec();
    check_visibility(&v, &d, "igloo_visibility");
    (status, Some((v, d)))
}

fuzz_target!(|data: &[u8]| {
    let mut input = Input::new(data);
    let faces = input.face_count();
    let rings = input.rings();
    let layout = Layout::new(faces, rings);
    // A NULL layout now and then.
    let layout_ptr = match &layout {
        Some(l) if input.u8() % 32 != 0 => l.0 as *const IglooLayout,
        _ => std::ptr::null(),
    };
    let point = input.point();
    let normal = input.unit();
    let options = input.options();
    let n = input.below(24) as usize;
    let segs = match input.u8() % 32 {
        0 => Segs::Null(1 + input.below(8) as usize),
        1 => Segs::Huge(vec![segment(&mut input)], input.huge_count()),
        _ => Segs::Real((0..n).map(|_| segment(&mut input)).collect()),
    };
    let need = layout.as_ref().map_or(0, |l| l.face_count()) * hemispheres(&options);
    let out = OutLen::decode(&mut input, need);
    let want_directions = input.bool();
    if verbose() {
        let list = match &segs {
            Segs::Real(v) => format!("{v:?}"),
            Segs::Null(n) => format!("NULL, {n}"),
            Segs::Huge(v, n) => format!("{v:?} claimed {n}"),
        };
        eprintln!(
            "faces {faces} rings {rings} (layout {}), point {point:?}, normal {normal:?}, \
             options {options:?}, out {out:?}, directions {want_directions}\nsegments {list}",
            !layout_ptr.is_null()
        );
    }

    let (status, result) = call(
        layout_ptr,
        point,
        normal,
        &segs,
        &options,
        out,
        want_directions,
        need,
    );
    let Some((values, directions)) = result else {
        // The same failure again: nothing depends on earlier calls.
        let (again, _) = call(
            layout_ptr,
            point,
            normal,
            &segs,
            &options,
            out,
            want_directions,
            need,
        );
        assert_eq!(
            status, again,
            "igloo_visibility failed differently the second time"
        );
        return;
    };

    // Deterministic, bit for bit.
    let (_, again) = call(
        layout_ptr,
        point,
        normal,
        &segs,
        &options,
        out,
        want_directions,
        need,
    );
    let (values2, directions2) = again.expect("igloo_visibility failed the second time");
    assert!(
        same_bits(&values, &values2),
        "igloo_visibility is not deterministic"
    );
    assert_eq!(
        directions, directions2,
        "igloo_visibility directions changed"
    );

    let Segs::Real(list) = &segs else { return };
    if list.is_empty() {
        assert!(
            values.iter().all(|&v| v == 1.0),
            "no segments, but visibility {values:?}"
        );
        return;
    }
    // One segment fewer never darkens a face.
    let fewer = Segs::Real(list[..list.len() - 1].to_vec());
    let (_, prefix) = call(
        layout_ptr, point, normal, &fewer, &options, out, false, need,
    );
    let (prefix, _) = prefix.expect("igloo_visibility refused a subset of valid segments");
    for (f, (&all, &some)) in values.iter().zip(&prefix).enumerate() {
        assert!(
            all <= some + 1e-5,
            "face {f}: visibility {all} with the last segment, {some} without it"
        );
    }
});

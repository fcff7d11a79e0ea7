//! `igloo_shade` (and the `igloo_lighting_*` and `igloo_material_default` calls that set it up)
//! with arguments decoded from arbitrary bytes: a lighting built by a sequence of setters and
//! adders with any floats (constant, sky, small lat-long maps with any `to_world`, rectangles,
//! disks, spheres, suns, the hair's forward share for surfaces), a material of any `size`,
//! `kind` and fields (the fiber's light between fibers on, off or neither), a visibility array
//! of the right or wrong length with values in or out of [0, 1], any point, axis, view and
//! options; and `igloo_fiber_albedos` of the material.
//!
//! Checked: the status and message contract of every call; a failed setter leaves the light
//! count unchanged and a successful adder adds one; a failed `igloo_shade` writes nothing; a
//! successful one gives finite, non-negative radiance, the same bits twice, exactly 0 when
//! every face is blocked, and never more than with every face open; a fiber's albedos are
//! written only on success, each in [0, 1], and together at most 1 (within the quadrature's 2%).
#![no_main]

use igloo_fuzz::igloo_ffi::*;
use igloo_fuzz::*;
use libfuzzer_sys::fuzz_target;

struct Lighting(*mut IglooLighting);

impl Drop for Lighting {
    fn drop(&mut self) {
        // SAFETY: from igloo_lighting_new, freed once.
        unsafe { igloo_lighting_free(self.0) }
    }
}

fn cross(a: IglooVec3, b: IglooVec3) -> IglooVec3 {
    IglooVec3 {
        x: a.y * b.z - a.z * b.y,
        y: a.z * b.x - a.x * b.z,
        z: a.x * b.y - a.y * b.x,
    }
}

fn normalized(v: IglooVec3) -> IglooVec3 {
    let l = (v.x * v.x + v.y * v.y + v.z * v.z).sqrt();
    IglooVec3 {
        x: v.x / l,
        y: v.y / l,
        z: v.z / l,
    }
}

/// A 3x3 column-major matrix: a rotation about a random axis usually, else any floats.
fn to_world(input: &mut Input) -> Option<[f32; 9]> {
    match input.u8() % 8 {
        0 => None,
        1 => Some(std::array::from_fn(|_| input.float())),
        2 => Some([1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0]),
        3 => Some([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0]), // a mirror
        _ => {
            let axis = input.unit();
            let angle = f32::from(input.u8()) / 40.0;
            let m = glam::Mat3::from_axis_angle(glam::Vec3::new(axis.x, axis.y, axis.z), angle);
            Some(m.to_cols_array())
        }
    }
}

/// One lighting call decoded from the input; its status.
fn lighting_op(input: &mut Input, l: *mut IglooLighting) -> (IglooStatus, bool) {
    // SAFETY (every call): `l` is a live lighting used by this thread only (or NULL now and
    // then, refused); arrays are valid for their lengths or have lengths that are refused.
    unsafe {
        match input.u8() % 9 {
            8 => (igloo_lighting_set_hair_forward(l, input.color()), false),
            0 => (igloo_lighting_set_constant(l, input.color()), false),
            1 => (
                igloo_lighting_set_sky(l, input.color(), input.color(), input.unit()),
                false,
            ),
            2 => {
                let (w, h) = match input.u8() % 16 {
                    0 => (input.u32(), input.u32()),
                    1 => (0, 1 + input.below(4)),
                    _ => (1 + input.below(16), 1 + input.below(8)),
                };
                let texels = (w as usize).saturating_mul(h as usize);
                let real = if texels <= 16 * 8 { 3 * texels } else { 3 };
                let mut rgb: Vec<f32> = (0..real)
                    .map(|_| match input.u8() % 32 {
                        0 => input.float(),
                        1 => 1000.0 * f32::from(input.u8()), // a sun
                        _ => f32::from(input.u8()) / 128.0,
                    })
                    .collect();
                let rgb_len = match input.u8() % 16 {
                    0 if real > 0 => real - 1,
                    1 => usize::MAX,
                    2 => real + 3,
                    _ => real,
                };
                // The array holds `rgb_len` floats whenever that is a length the library could
                // accept (usize::MAX it refuses before reading).
                if rgb_len != usize::MAX && rgb_len > rgb.len() {
                    rgb.resize(rgb_len, 0.5);
                }
                let m = to_world(input);
                let faces = input.face_count().min(1024);
                let ptr = if input.u8() % 32 == 0 {
                    std::ptr::null()
                } else {
                    rgb.as_ptr()
                };
                let status = igloo_lighting_set_environment_map(
                    l,
                    w,
                    h,
                    ptr,
                    rgb_len,
                    m.as_ref().map_or(std::ptr::null(), |m| m.as_ptr()),
                    faces,
                );
                (status, false)
            }
            3 => {
                let center = input.point();
                let (half_u, half_v, normal) = if input.u8() % 8 == 0 {
                    (input.vec3(), input.vec3(), input.unit())
                } else {
                    let u = input.point();
                    let v = input.point();
                    let n = normalized(cross(u, v));
                    let n = if input.bool() {
                        n
                    } else {
                        IglooVec3 {
                            x: -n.x,
                            y: -n.y,
                            z: -n.z,
                        }
                    };
                    (u, v, n)
                };
                let color = input.color();
                let intensity = input.float_in(0.0, 10.0);
                let s =
                    igloo_lighting_add_rect(l, center, half_u, half_v, normal, color, intensity);
                (s, true)
            }
            4 => {
                let s = igloo_lighting_add_disk(
                    l,
                    input.point(),
                    input.unit(),
                    input.float_in(1e-3, 4.0),
                    input.color(),
                    input.float_in(0.0, 10.0),
                );
                (s, true)
            }
            5 => {
                let s = igloo_lighting_add_sphere(
                    l,
                    input.point(),
                    input.float_in(1e-3, 4.0),
                    input.color(),
                    input.float_in(0.0, 10.0),
                );
                (s, true)
            }
            _ => {
                let s = igloo_lighting_add_distant(
                    l,
                    input.unit(),
                    input.color(),
                    input.float_in(0.0, 10.0),
                );
                (s, true)
            }
        }
    }
}

fn material(input: &mut Input) -> Option<IglooMaterial> {
    let kind = match input.u8() % 16 {
        0 => input.u32(),
        _ => 1 + input.below(3),
    };
    let mut m = blank_material();
    // SAFETY: `m` is writable.
    let status = unsafe { igloo_material_default(kind, &mut m) };
    if !check_status(status, "igloo_material_default") {
        assert!(
            !(1..=3).contains(&kind),
            "igloo_material_default({kind}) failed"
        );
        assert_eq!(
            m.size, 0,
            "igloo_material_default wrote its output on failure"
        );
        if input.u8() % 4 != 0 {
            return None;
        }
        m.size = std::mem::size_of::<IglooMaterial>() as u32;
        m.kind = kind;
    }
    // Change a few fields.
    for _ in 0..input.below(4) {
        match input.u8() % 11 {
            10 => m.multiple_scattering = [0, 1, 2, u32::MAX][input.below(4) as usize],
            0 => m.size = [0, 4, 48, 52, 56, u32::MAX][input.below(6) as usize],
            1 => m.kind = input.u32() % 5,
            2 => m.color = input.color(),
            3 => m.specular = input.color(),
            4 => m.exponent = input.float_in(0.0, 10000.0),
            5 => m.beta_m = input.float_in(0.0, 1.0),
            6 => m.beta_n = input.float_in(0.0, 1.0),
            7 => m.alpha = input.float_in(-0.5, 0.5),
            8 => m.eta = input.float_in(1.0, 4.0),
            _ => m.color = input.vec3(),
        }
    }
    Some(m)
}

/// `igloo_fiber_albedos` of `material` (NULL where it is `None`), with a NULL backward output
/// where `null_back`.
fn albedos(material: Option<&IglooMaterial>, null_back: bool) {
    let (mut forward, mut backward) = (SENTINEL_VEC3, SENTINEL_VEC3);
    let back_ptr: *mut IglooVec3 = if null_back {
        std::ptr::null_mut()
    } else {
        &mut backward
    };
    // SAFETY: `material` is NULL or a whole struct; the outputs are writable or NULL.
    let status = unsafe {
        igloo_fiber_albedos(
            material.map_or(std::ptr::null(), |m| m as *const IglooMaterial),
            &mut forward,
            back_ptr,
        )
    };
    if !check_status(status, "igloo_fiber_albedos") {
        assert!(
            forward == SENTINEL_VEC3 && backward == SENTINEL_VEC3,
            "igloo_fiber_albedos failed but wrote an output"
        );
        return;
    }
    let m = material.expect("a NULL material is refused");
    assert_eq!(
        m.kind, IGLOO_MATERIAL_FIBER,
        "albedos of a non-fiber material"
    );
    assert_eq!(backward == SENTINEL_VEC3, null_back, "the backward output");
    for (f, b) in [
        (forward.x, backward.x),
        (forward.y, backward.y),
        (forward.z, backward.z),
    ] {
        let b = if null_back { 0.0 } else { b };
        assert!(
            (0.0..=1.0).contains(&f) && (0.0..=1.0).contains(&b) && f + b <= 1.02,
            "fiber albedos forward {f}, backward {b}"
        );
    }
}

fuzz_target!(|data: &[u8]| {
    let mut input = Input::new(data);
    let mut out: *mut IglooLighting = std::ptr::null_mut();
    // SAFETY: `out` is writable.
    let status = unsafe { igloo_lighting_new(&mut out) };
    assert!(check_status(status, "igloo_lighting_new"));
    let lighting = Lighting(out);

    for _ in 0..input.below(6) {
        let target = if input.u8() % 64 == 0 {
            std::ptr::null_mut()
        } else {
            lighting.0
        };
        // SAFETY: a live lighting.
        let before = unsafe { igloo_lighting_light_count(lighting.0) };
        let (status, adds) = lighting_op(&mut input, target);
        let ok = check_status(status, "igloo_lighting_*");
        // SAFETY: a live lighting.
        let after = unsafe { igloo_lighting_light_count(lighting.0) };
        let expected = before + usize::from(ok && adds);
        assert_eq!(after, expected, "light count after {status:?}");
        assert!(ok || !target.is_null() || status == IglooStatus::IglooErrorNullPointer);
    }

    let Some(layout) = Layout::new(input.face_count().min(1024), input.rings()) else {
        return;
    };
    for _ in 0..1 + input.below(3) {
        let point = input.point();
        let axis = input.unit();
        let view = input.unit();
        let options = input.options();
        let mat = material(&mut input);
        if input.u8() % 4 == 0 {
            albedos(mat.as_ref(), input.u8() % 8 == 0);
        }
        let need = layout.face_count() * hemispheres(&options);
        let len = match input.u8() % 16 {
            0 => need.saturating_sub(1),
            1 => need + 1,
            2 => 0,
            _ => need,
        };
        let visibility: Vec<f32> = (0..len)
            .map(|_| match input.u8() % 64 {
                0 => input.float(),
                1 => 0.0,
                2 => 1.0,
                _ => f32::from(input.u8()) / 255.0,
            })
            .collect();
        let (vis_ptr, vis_len) = match input.u8() % 32 {
            0 => (std::ptr::null(), len.max(1)),
            1 => (visibility.as_ptr(), usize::MAX),
            _ if visibility.is_empty() => (std::ptr::null(), 0),
            _ => (visibility.as_ptr(), visibility.len()),
        };
        let null_out = input.u8() % 64 == 0;
        let layout_ptr = if input.u8() % 64 == 0 {
            std::ptr::null()
        } else {
            layout.0 as *const IglooLayout
        };
        let shade = |vis_ptr: *const f32, vis_len: usize| -> Option<[f32; 3]> {
            let mut radiance = SENTINEL_VEC3;
            // SAFETY: live layout and lighting (or NULL, refused); `vis_ptr` valid for
            // `vis_len` or `vis_len` refused first; `mat` is a whole struct.
            let status = unsafe {
                igloo_shade(
                    layout_ptr,
                    lighting.0,
                    point,
                    axis,
                    ptr_of(&options),
                    vis_ptr,
                    vis_len,
                    ptr_of(&mat),
                    view,
                    if null_out {
                        std::ptr::null_mut()
                    } else {
                        &mut radiance
                    },
                )
            };
            if !check_status(status, "igloo_shade") {
                if verbose() {
                    eprintln!("igloo_shade: {status:?}: {}", last_error());
                }
                assert_eq!(
                    radiance, SENTINEL_VEC3,
                    "igloo_shade failed but wrote its output"
                );
                return None;
            }
            assert!(!null_out && !layout_ptr.is_null() && mat.is_some());
            assert_eq!(
                vis_len, need,
                "igloo_shade took {vis_len} values for {need} faces"
            );
            let r = [radiance.x, radiance.y, radiance.z];
            assert!(
                r.iter().all(|c| c.is_finite() && *c >= 0.0),
                "igloo_shade gave radiance {r:?}"
            );
            Some(r)
        };
        let Some(r) = shade(vis_ptr, vis_len) else {
            continue;
        };
        assert!(
            visibility.iter().all(|v| (0.0..=1.0).contains(v)),
            "igloo_shade accepted visibility outside [0, 1]"
        );
        let again = shade(vis_ptr, vis_len).expect("igloo_shade failed the second time");
        assert!(
            same_bits(&r, &again),
            "igloo_shade is not deterministic: {r:?} {again:?}"
        );

        // Every face blocked: nothing arrives. Every face open: at least as much as any
        // visibility lets through.
        let blocked = vec![0.0f32; need];
        let open = vec![1.0f32; need];
        let dark = shade(blocked.as_ptr(), need).expect("igloo_shade refused zero visibility");
        assert!(
            dark.iter().all(|&c| c == 0.0),
            "every face blocked, but radiance {dark:?}"
        );
        // With every face open the radiance may overflow f32 where the given visibility kept it
        // finite (a light of huge intensity); the library then refuses to return infinity, and
        // says so. Any other refusal is a bug.
        let Some(bright) = shade(open.as_ptr(), need) else {
            let why = last_error();
            assert!(
                why.contains("is not finite"),
                "igloo_shade refused full visibility: {why}"
            );
            return;
        };
        for c in 0..3 {
            let tolerance = 1e-4 * bright[c].max(r[c]) + 1e-30;
            assert!(
                r[c] <= bright[c] + tolerance,
                "channel {c}: radiance {} with some faces blocked, {} with none",
                r[c],
                bright[c]
            );
        }
    }
});

/* The C harness: every exported function of igloo.h, called the way a C host calls it.
 *
 * For each pointer argument NULL, each count 0 and SIZE_MAX, and NaN/Inf in every float
 * input, the call must return its documented status, leave a message in
 * igloo_last_error_message() (and "" after a success), and leave every output untouched.
 * Results must make sense (nothing around -> visibility 1; a segment in front darkens a face;
 * igloo_shade agrees with analytic lighting integrals), and 16 threads sharing one layout, one
 * scene and one lighting must get exactly the single-threaded results. Prints "N passed, M failed" last and exits non-zero on any failure.
 *
 * C99; built with -Wall -Wextra -Werror -pedantic and run by ffi/tests/c_harness.rs (plainly),
 * ffi/tests/sanitizers.rs (-fsanitize=address,undefined, leaks checked) and
 * ffi/tests/valgrind.rs (memcheck). */
#include "igloo.h"

#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int passed = 0;
static int failed = 0;

static void check(int ok, const char *what, int line) {
    if (ok) {
        passed++;
    } else {
        failed++;
        fprintf(stderr, "FAIL line %d: %s\n", line, what);
    }
}
#define CHECK(cond) check((cond) != 0, #cond, __LINE__)

static const char *status_name(IglooStatus s) {
    switch (s) {
    case IGLOO_OK: return "IGLOO_OK";
    case IGLOO_ERROR_NULL_POINTER: return "IGLOO_ERROR_NULL_POINTER";
    case IGLOO_ERROR_INVALID_ARGUMENT: return "IGLOO_ERROR_INVALID_ARGUMENT";
    case IGLOO_ERROR_BUFFER_TOO_SMALL: return "IGLOO_ERROR_BUFFER_TOO_SMALL";
    case IGLOO_ERROR_PANIC: return "IGLOO_ERROR_PANIC";
    }
    return "(unknown status)";
}

/* The status is the one documented, and the thread's message agrees: non-empty after a
 * failure, empty after a success. A panic is never an acceptable answer. */
static void expect(IglooStatus got, IglooStatus want, const char *what, int line) {
    const char *msg = igloo_last_error_message();
    int msg_ok = msg != NULL && (want == IGLOO_OK ? msg[0] == '\0' : msg[0] != '\0');
    if (got == want && msg_ok) {
        passed++;
    } else {
        failed++;
        fprintf(stderr, "FAIL line %d: %s\n  got %s, want %s; message \"%s\"\n", line, what,
                status_name(got), status_name(want), msg ? msg : "(NULL)");
    }
}
#define EXPECT(call, want) expect((call), (want), #call, __LINE__)

/* ---- outputs: filled with a sentinel before each call, checked after -------------------- */

#define SENTINEL (-12345.0f)
#define MAX_OUT 1024

static float out_vis[MAX_OUT];
static IglooVec3 out_dir[MAX_OUT];

static void fill_outputs(void) {
    size_t i;
    for (i = 0; i < MAX_OUT; i++) {
        out_vis[i] = SENTINEL;
        out_dir[i].x = out_dir[i].y = out_dir[i].z = SENTINEL;
    }
}

static int outputs_untouched(void) {
    size_t i;
    for (i = 0; i < MAX_OUT; i++) {
        if (out_vis[i] != SENTINEL || out_dir[i].x != SENTINEL || out_dir[i].y != SENTINEL ||
            out_dir[i].z != SENTINEL) {
            return 0;
        }
    }
    return 1;
}

/* The first n values are visibilities in [0, 1] and the rest untouched. */
static int visibility_written(size_t n) {
    size_t i;
    for (i = 0; i < MAX_OUT; i++) {
        if (i < n ? !(out_vis[i] >= 0.0f && out_vis[i] <= 1.0f) : out_vis[i] != SENTINEL) {
            return 0;
        }
    }
    return 1;
}

static float dot3(IglooVec3 a, IglooVec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }

static IglooVec3 vec3(float x, float y, float z) {
    IglooVec3 v;
    v.x = x;
    v.y = y;
    v.z = z;
    return v;
}

/* ---- test inputs: a small tuft of strands above the origin, deterministic --------------- */

#define TUFT_STRANDS 60
#define TUFT_VERTS 6
#define TUFT_POINTS (TUFT_STRANDS * TUFT_VERTS)
#define TUFT_SEGMENTS (TUFT_STRANDS * (TUFT_VERTS - 1))

static IglooVec3 tuft_points[TUFT_POINTS];
static uint32_t tuft_counts[TUFT_STRANDS];
static float tuft_widths[TUFT_POINTS];
static float tuft_opacities[TUFT_STRANDS];
static IglooSegment tuft_segments[TUFT_SEGMENTS];

static uint32_t hash_u32(uint32_t x) {
    x ^= x >> 16;
    x *= 0x7feb352dU;
    x ^= x >> 15;
    x *= 0x846ca68bU;
    x ^= x >> 16;
    return x;
}

static float unit_float(uint32_t a, uint32_t b) {
    return (float)(hash_u32(hash_u32(a) ^ (b * 0x9e3779b9U)) >> 8) * (1.0f / 16777216.0f);
}

static void make_tuft(void) {
    uint32_t s, k;
    size_t p = 0, seg = 0;
    for (s = 0; s < TUFT_STRANDS; s++) {
        float r = 0.3f * sqrtf(unit_float(s, 0));
        float phi = 6.2831853f * unit_float(s, 1);
        IglooVec3 pos = vec3(r * cosf(phi), r * sinf(phi), 0.3f);
        IglooVec3 lean = vec3(0.3f * (unit_float(s, 2) - 0.5f), 0.3f * (unit_float(s, 3) - 0.5f), 1.0f);
        tuft_counts[s] = TUFT_VERTS;
        tuft_opacities[s] = 0.5f + 0.5f * unit_float(s, 4);
        for (k = 0; k < TUFT_VERTS; k++) {
            tuft_points[p] = pos;
            tuft_widths[p] = 0.02f * (1.0f - 0.5f * (float)k / (TUFT_VERTS - 1));
            if (k > 0) {
                IglooSegment *g = &tuft_segments[seg++];
                g->p0 = tuft_points[p - 1];
                g->p1 = tuft_points[p];
                g->width = 0.5f * (tuft_widths[p - 1] + tuft_widths[p]);
                g->opacity = tuft_opacities[s];
            }
            pos.x += 0.1f * lean.x;
            pos.y += 0.1f * lean.y;
            pos.z += 0.1f * lean.z;
            p++;
        }
    }
}

static IglooStrands tuft_strands(void) {
    IglooStrands s;
    s.points = tuft_points;
    s.point_count = TUFT_POINTS;
    s.vertex_counts = tuft_counts;
    s.strand_count = TUFT_STRANDS;
    s.widths = tuft_widths;
    s.width = 0.0f;
    s.opacities = tuft_opacities;
    s.opacity = 0.0f;
    return s;
}

/* A square roof at height 0.5 above the origin, facing down (its front towards the origin). */
static IglooVec3 roof_vertices[4];
static uint32_t roof_indices[6] = {0, 2, 1, 0, 3, 2};

static IglooMesh roof_mesh(void) {
    IglooMesh m;
    roof_vertices[0] = vec3(-1.0f, -1.0f, 0.5f);
    roof_vertices[1] = vec3(1.0f, -1.0f, 0.5f);
    roof_vertices[2] = vec3(1.0f, 1.0f, 0.5f);
    roof_vertices[3] = vec3(-1.0f, 1.0f, 0.5f);
    m.vertices = roof_vertices;
    m.vertex_count = 4;
    m.indices = roof_indices;
    m.index_count = 6;
    m.flags = 0;
    return m;
}

static const float bad_floats[3] = {NAN, INFINITY, -INFINITY};

/* ---- version and last error ------------------------------------------------------------- */

static void test_version_and_error(void) {
    const char *v = igloo_version();
    const char *m = igloo_last_error_message();
    CHECK(v != NULL && strlen(v) >= 5 && strchr(v, '.') != NULL);
    CHECK(v == igloo_version());
    CHECK(m != NULL && m[0] == '\0'); /* nothing has failed yet on this thread */
}

/* ---- layout ----------------------------------------------------------------------------- */

static IglooLayout *layout64; /* shared by the tests below and the threads */
#define F 64

static void test_layout(void) {
    static double sentinel_storage;
    IglooLayout *const sentinel = (IglooLayout *)(void *)&sentinel_storage;
    IglooLayout *l = sentinel;
    const uint32_t bad_faces[3] = {0, IGLOO_MAX_FACES + 1, UINT32_MAX};
    size_t i;

    EXPECT(igloo_layout_new(F, 0, &layout64), IGLOO_OK);
    CHECK(igloo_layout_face_count(layout64) == F);

    EXPECT(igloo_layout_new(F, 0, NULL), IGLOO_ERROR_NULL_POINTER);
    for (i = 0; i < 3; i++) {
        l = sentinel;
        EXPECT(igloo_layout_new(bad_faces[i], 0, &l), IGLOO_ERROR_INVALID_ARGUMENT);
        CHECK(l == sentinel);
    }
    l = sentinel;
    EXPECT(igloo_layout_new(F, F, &l), IGLOO_ERROR_INVALID_ARGUMENT); /* rings > faces - 1 */
    CHECK(l == sentinel);
    EXPECT(igloo_layout_new(F, UINT32_MAX, &l), IGLOO_ERROR_INVALID_ARGUMENT);
    CHECK(l == sentinel);
    EXPECT(igloo_layout_new(1, 1, &l), IGLOO_ERROR_INVALID_ARGUMENT);
    CHECK(l == sentinel);

    /* The extremes that are valid. */
    EXPECT(igloo_layout_new(1, 0, &l), IGLOO_OK);
    CHECK(igloo_layout_face_count(l) == 1);
    igloo_layout_free(l);
    EXPECT(igloo_layout_new(F, F - 1, &l), IGLOO_OK);
    CHECK(igloo_layout_face_count(l) == F);
    igloo_layout_free(l);
    EXPECT(igloo_layout_new(F, 3, &l), IGLOO_OK);
    CHECK(igloo_layout_face_count(l) == F);
    igloo_layout_free(l);
    EXPECT(igloo_layout_new(IGLOO_MAX_FACES, 0, &l), IGLOO_OK);
    CHECK(igloo_layout_face_count(l) == IGLOO_MAX_FACES);
    igloo_layout_free(l);

    CHECK(igloo_layout_face_count(NULL) == 0);
    igloo_layout_free(NULL); /* a no-op */
    passed++;
}

/* ---- options ---------------------------------------------------------------------------- */

static void test_options_default(void) {
    IglooVisibilityOptions o;
    memset(&o, 0xAB, sizeof o);
    igloo_visibility_options_default(&o);
    CHECK(o.size == sizeof(IglooVisibilityOptions));
    CHECK(o.flags == 0);
    CHECK(o.paper_strength == 1.0f);
    CHECK(o.strand_fraction == 1.0f);
    CHECK(o.distance_selection == 0.0f);
    CHECK(isinf(o.max_distance) && o.max_distance > 0.0f);
    CHECK(o.far_field == 0.0f);
    CHECK(o.seed == 0);
    CHECK(o.density_beyond == 0.0f);
    CHECK(o.near_segments == 0);
    CHECK(o.subdivision == 1);
    CHECK(o.cone_split == (float)IGLOO_DEFAULT_CONE_SPLIT);
    igloo_visibility_options_default(NULL); /* a no-op */
    passed++;
}

/* Options with one float field set to `value`. */
static IglooVisibilityOptions options_with(int field, float value) {
    IglooVisibilityOptions o;
    igloo_visibility_options_default(&o);
    switch (field) {
    case 0: o.paper_strength = value; break;
    case 1: o.strand_fraction = value; break;
    case 2: o.distance_selection = value; break;
    case 3: o.max_distance = value; break;
    case 4: o.far_field = value; break;
    case 5: o.density_beyond = value; break;
    default: o.cone_split = value; break;
    }
    return o;
}
#define OPTION_FLOATS 7

/* ---- igloo_visibility ------------------------------------------------------------------- */

static void test_visibility_results(void) {
    const IglooVec3 origin = vec3(0, 0, 0), up = vec3(0, 0, 1);
    IglooVisibilityOptions o;
    IglooSegment seg;
    float first[2 * F], again[2 * F];
    float min_v = 1.0f;
    size_t i;

    /* Nothing around: every face fully visible; directions are unit, in the hemisphere. */
    fill_outputs();
    EXPECT(igloo_visibility(layout64, origin, up, NULL, 0, NULL, out_vis, out_dir, F), IGLOO_OK);
    CHECK(visibility_written(F));
    for (i = 0; i < F; i++) {
        CHECK(out_vis[i] == 1.0f);
        CHECK(fabsf(dot3(out_dir[i], out_dir[i]) - 1.0f) < 1e-4f);
        CHECK(dot3(out_dir[i], up) > 0.0f);
    }
    CHECK(out_dir[F].x == SENTINEL);

    /* A non-NULL array with count 0 is empty too; out_directions may be NULL. */
    fill_outputs();
    EXPECT(igloo_visibility(layout64, origin, up, tuft_segments, 0, NULL, out_vis, NULL, F),
           IGLOO_OK);
    CHECK(visibility_written(F) && out_dir[0].x == SENTINEL);

    /* One opaque segment straight above: some face darkens, none brightens. */
    seg.p0 = vec3(-0.2f, 0.0f, 0.5f);
    seg.p1 = vec3(0.2f, 0.0f, 0.5f);
    seg.width = 0.05f;
    seg.opacity = 1.0f;
    fill_outputs();
    EXPECT(igloo_visibility(layout64, origin, up, &seg, 1, NULL, out_vis, out_dir, F), IGLOO_OK);
    CHECK(visibility_written(F));
    for (i = 0; i < F; i++) {
        min_v = out_vis[i] < min_v ? out_vis[i] : min_v;
    }
    CHECK(min_v < 0.9f);
    /* The darkest face looks towards the segment. */
    for (i = 0; i < F; i++) {
        if (out_vis[i] == min_v) {
            CHECK(out_dir[i].z > 0.5f);
        }
    }

    /* The same segment below the surface is ignored by a surface point. */
    seg.p0.z = seg.p1.z = -0.5f;
    fill_outputs();
    EXPECT(igloo_visibility(layout64, origin, up, &seg, 1, NULL, out_vis, NULL, F), IGLOO_OK);
    for (i = 0; i < F; i++) {
        CHECK(out_vis[i] == 1.0f);
    }

    /* A strand point sees both hemispheres: 2F values, the segment below darkens the second. */
    igloo_visibility_options_default(&o);
    o.flags = IGLOO_STRAND_POINT;
    fill_outputs();
    EXPECT(igloo_visibility(layout64, origin, up, &seg, 1, &o, out_vis, out_dir, 2 * F),
           IGLOO_OK);
    CHECK(visibility_written(2 * F));
    min_v = 1.0f;
    for (i = 0; i < F; i++) {
        CHECK(out_vis[i] == 1.0f);
        CHECK(dot3(out_dir[i], up) > 0.0f && dot3(out_dir[F + i], up) < 0.0f);
        min_v = out_vis[F + i] < min_v ? out_vis[F + i] : min_v;
    }
    CHECK(min_v < 0.9f);
    fill_outputs();
    EXPECT(igloo_visibility(layout64, origin, up, &seg, 1, &o, out_vis, NULL, F),
           IGLOO_ERROR_BUFFER_TOO_SMALL);
    CHECK(outputs_untouched());

    /* The tuft above: deterministic, bit for bit, call after call. */
    EXPECT(igloo_visibility(layout64, origin, up, tuft_segments, TUFT_SEGMENTS, NULL, first,
                            NULL, F),
           IGLOO_OK);
    EXPECT(igloo_visibility(layout64, origin, up, tuft_segments, TUFT_SEGMENTS, NULL, again,
                            NULL, F),
           IGLOO_OK);
    CHECK(memcmp(first, again, sizeof(float) * F) == 0);
    min_v = 1.0f;
    for (i = 0; i < F; i++) {
        min_v = first[i] < min_v ? first[i] : min_v;
    }
    CHECK(min_v < 1.0f);

    /* NULL options are the defaults. */
    igloo_visibility_options_default(&o);
    EXPECT(igloo_visibility(layout64, origin, up, tuft_segments, TUFT_SEGMENTS, &o, again,
                            NULL, F),
           IGLOO_OK);
    CHECK(memcmp(first, again, sizeof(float) * F) == 0);

    /* Every flag works, alone and together, and keeps values in [0, 1]. */
    {
        const uint32_t flags[6] = {IGLOO_MODEL_PAPER, IGLOO_COVERAGE_EVEN, IGLOO_FIXED_FRAME,
                                   IGLOO_COUNT_HIDDEN_STRANDS, IGLOO_FINE_CONES,
                                   IGLOO_MODEL_PAPER | IGLOO_COVERAGE_EVEN | IGLOO_FIXED_FRAME};
        for (i = 0; i < 6; i++) {
            igloo_visibility_options_default(&o);
            o.flags = flags[i];
            fill_outputs();
            EXPECT(igloo_visibility(layout64, origin, up, tuft_segments, TUFT_SEGMENTS, &o,
                                    out_vis, out_dir, F),
                   IGLOO_OK);
            CHECK(visibility_written(F));
        }
    }
    /* The paper model differs from the calibrated one. */
    igloo_visibility_options_default(&o);
    o.flags = IGLOO_MODEL_PAPER;
    o.paper_strength = 50.0f;
    EXPECT(igloo_visibility(layout64, origin, up, tuft_segments, TUFT_SEGMENTS, &o, again,
                            NULL, F),
           IGLOO_OK);
    CHECK(memcmp(first, again, sizeof(float) * F) != 0);

    /* A fixed frame gives the same directions at two points; a hashed one does not. */
    {
        IglooVec3 d0[F], d1[F];
        igloo_visibility_options_default(&o);
        o.flags = IGLOO_FIXED_FRAME;
        EXPECT(igloo_visibility(layout64, origin, up, NULL, 0, &o, again, d0, F), IGLOO_OK);
        EXPECT(igloo_visibility(layout64, vec3(3, 1, 0), up, NULL, 0, &o, again, d1, F),
               IGLOO_OK);
        CHECK(memcmp(d0, d1, sizeof d0) == 0);
        EXPECT(igloo_visibility(layout64, origin, up, NULL, 0, NULL, again, d0, F), IGLOO_OK);
        EXPECT(igloo_visibility(layout64, vec3(3, 1, 0), up, NULL, 0, NULL, again, d1, F),
               IGLOO_OK);
        CHECK(memcmp(d0, d1, sizeof d0) != 0);
    }

    /* Finite options in range work: a short max_distance ignores the tuft entirely. */
    igloo_visibility_options_default(&o);
    o.max_distance = 0.1f;
    o.strand_fraction = 0.5f;
    o.distance_selection = 0.5f;
    o.far_field = 1.5f;
    o.seed = 7;
    fill_outputs();
    EXPECT(igloo_visibility(layout64, origin, up, tuft_segments, TUFT_SEGMENTS, &o, out_vis,
                            NULL, F),
           IGLOO_OK);
    for (i = 0; i < F; i++) {
        CHECK(out_vis[i] == 1.0f);
    }

    /* A buffer longer than needed: only the first F values are written. */
    fill_outputs();
    EXPECT(igloo_visibility(layout64, origin, up, &seg, 1, NULL, out_vis, out_dir, MAX_OUT),
           IGLOO_OK);
    CHECK(visibility_written(F) && out_dir[F].x == SENTINEL);
}

static void test_visibility_errors(void) {
    const IglooVec3 origin = vec3(0, 0, 0), up = vec3(0, 0, 1);
    IglooVisibilityOptions o;
    IglooSegment seg, bad;
    size_t i;
    int b, c;
    seg.p0 = vec3(-0.2f, 0.0f, 0.5f);
    seg.p1 = vec3(0.2f, 0.0f, 0.5f);
    seg.width = 0.05f;
    seg.opacity = 1.0f;

#define VIS_FAILS(call, want)                                                                   \
    do {                                                                                        \
        fill_outputs();                                                                         \
        EXPECT(call, want);                                                                     \
        CHECK(outputs_untouched());                                                             \
    } while (0)

    /* NULL pointers. */
    VIS_FAILS(igloo_visibility(NULL, origin, up, &seg, 1, NULL, out_vis, out_dir, F),
              IGLOO_ERROR_NULL_POINTER);
    VIS_FAILS(igloo_visibility(layout64, origin, up, NULL, 1, NULL, out_vis, out_dir, F),
              IGLOO_ERROR_NULL_POINTER);
    VIS_FAILS(igloo_visibility(layout64, origin, up, &seg, 1, NULL, NULL, out_dir, F),
              IGLOO_ERROR_NULL_POINTER);
    /* NULL with count 0 is an empty buffer: too small. */
    VIS_FAILS(igloo_visibility(layout64, origin, up, &seg, 1, NULL, NULL, out_dir, 0),
              IGLOO_ERROR_BUFFER_TOO_SMALL);

    /* Counts: 0 and SIZE_MAX. */
    VIS_FAILS(igloo_visibility(layout64, origin, up, &seg, SIZE_MAX, NULL, out_vis, out_dir, F),
              IGLOO_ERROR_INVALID_ARGUMENT);
    VIS_FAILS(igloo_visibility(layout64, origin, up, NULL, SIZE_MAX, NULL, out_vis, out_dir, F),
              IGLOO_ERROR_INVALID_ARGUMENT);
    VIS_FAILS(igloo_visibility(layout64, origin, up, &seg, (size_t)IGLOO_MAX_POINTS + 1, NULL,
                               out_vis, out_dir, F),
              IGLOO_ERROR_INVALID_ARGUMENT);
    VIS_FAILS(igloo_visibility(layout64, origin, up, &seg, 1, NULL, out_vis, out_dir, 0),
              IGLOO_ERROR_BUFFER_TOO_SMALL);
    VIS_FAILS(igloo_visibility(layout64, origin, up, &seg, 1, NULL, out_vis, out_dir, F - 1),
              IGLOO_ERROR_BUFFER_TOO_SMALL);
    VIS_FAILS(igloo_visibility(layout64, origin, up, &seg, 1, NULL, out_vis, out_dir, SIZE_MAX),
              IGLOO_ERROR_INVALID_ARGUMENT);
    VIS_FAILS(igloo_visibility(layout64, origin, up, &seg, 1, NULL, NULL, NULL, SIZE_MAX),
              IGLOO_ERROR_INVALID_ARGUMENT);

    /* NaN and infinities in every float input: point, normal, segment, options. */
    for (b = 0; b < 3; b++) {
        for (c = 0; c < 3; c++) {
            IglooVec3 p = origin, n = up;
            float *pc = c == 0 ? &p.x : c == 1 ? &p.y : &p.z;
            float *nc = c == 0 ? &n.x : c == 1 ? &n.y : &n.z;
            *pc = bad_floats[b];
            VIS_FAILS(igloo_visibility(layout64, p, up, &seg, 1, NULL, out_vis, out_dir, F),
                      IGLOO_ERROR_INVALID_ARGUMENT);
            *nc = bad_floats[b];
            VIS_FAILS(igloo_visibility(layout64, origin, n, &seg, 1, NULL, out_vis, out_dir, F),
                      IGLOO_ERROR_INVALID_ARGUMENT);
        }
        for (c = 0; c < 8; c++) {
            float *fields[8];
            bad = seg;
            fields[0] = &bad.p0.x;
            fields[1] = &bad.p0.y;
            fields[2] = &bad.p0.z;
            fields[3] = &bad.p1.x;
            fields[4] = &bad.p1.y;
            fields[5] = &bad.p1.z;
            fields[6] = &bad.width;
            fields[7] = &bad.opacity;
            *fields[c] = bad_floats[b];
            VIS_FAILS(igloo_visibility(layout64, origin, up, &bad, 1, NULL, out_vis, out_dir, F),
                      IGLOO_ERROR_INVALID_ARGUMENT);
        }
        for (c = 0; c < OPTION_FLOATS; c++) {
            o = options_with(c, bad_floats[b]);
            /* max_distance = +INFINITY is the documented "no limit". */
            if (c == 3 && b == 1) {
                fill_outputs();
                EXPECT(igloo_visibility(layout64, origin, up, &seg, 1, &o, out_vis, out_dir, F),
                       IGLOO_OK);
                CHECK(visibility_written(F));
                continue;
            }
            VIS_FAILS(igloo_visibility(layout64, origin, up, &seg, 1, &o, out_vis, out_dir, F),
                      IGLOO_ERROR_INVALID_ARGUMENT);
        }
    }
    /* The paper strength is checked even with the paper model off; with it on too. */
    o = options_with(0, NAN);
    o.flags = IGLOO_MODEL_PAPER;
    VIS_FAILS(igloo_visibility(layout64, origin, up, &seg, 1, &o, out_vis, out_dir, F),
              IGLOO_ERROR_INVALID_ARGUMENT);

    /* Out-of-range values that are finite. */
    VIS_FAILS(igloo_visibility(layout64, origin, vec3(0, 0, 0), &seg, 1, NULL, out_vis, out_dir,
                               F),
              IGLOO_ERROR_INVALID_ARGUMENT);
    VIS_FAILS(igloo_visibility(layout64, origin, vec3(0, 0, 2), &seg, 1, NULL, out_vis, out_dir,
                               F),
              IGLOO_ERROR_INVALID_ARGUMENT);
    {
        const float widths[3] = {0.0f, -0.01f, -0.0f};
        const float opacities[3] = {-0.1f, 1.5f, -1e30f};
        for (i = 0; i < 3; i++) {
            bad = seg;
            bad.width = widths[i];
            VIS_FAILS(igloo_visibility(layout64, origin, up, &bad, 1, NULL, out_vis, out_dir, F),
                      IGLOO_ERROR_INVALID_ARGUMENT);
            bad = seg;
            bad.opacity = opacities[i];
            VIS_FAILS(igloo_visibility(layout64, origin, up, &bad, 1, NULL, out_vis, out_dir, F),
                      IGLOO_ERROR_INVALID_ARGUMENT);
        }
    }
    /* A bad segment anywhere in the array fails the call. */
    {
        IglooSegment many[TUFT_SEGMENTS];
        memcpy(many, tuft_segments, sizeof many);
        many[TUFT_SEGMENTS - 1].opacity = 2.0f;
        VIS_FAILS(igloo_visibility(layout64, origin, up, many, TUFT_SEGMENTS, NULL, out_vis,
                                   out_dir, F),
                  IGLOO_ERROR_INVALID_ARGUMENT);
    }
    {
        const float fields[8][2] = {
            {0, -1.0f}, {1, 0.0f}, {1, 1.5f}, {2, -1.0f}, {3, 0.0f}, {4, -2.0f}, {5, -0.5f},
            {6, -0.01f},
        };
        for (i = 0; i < 8; i++) {
            o = options_with((int)fields[i][0], fields[i][1]);
            VIS_FAILS(igloo_visibility(layout64, origin, up, &seg, 1, &o, out_vis, out_dir, F),
                      IGLOO_ERROR_INVALID_ARGUMENT);
        }
    }

    /* The options struct's size and flags. */
    {
        const uint32_t sizes[5] = {0, 4, sizeof(IglooVisibilityOptions) - 2,
                                   sizeof(IglooVisibilityOptions) + 4, UINT32_MAX};
        for (i = 0; i < 5; i++) {
            igloo_visibility_options_default(&o);
            o.size = sizes[i];
            VIS_FAILS(igloo_visibility(layout64, origin, up, &seg, 1, &o, out_vis, out_dir, F),
                      IGLOO_ERROR_INVALID_ARGUMENT);
        }
        /* An older caller's struct, which ends before `density_beyond`, is accepted, and the
         * bytes past its size are not read. */
        igloo_visibility_options_default(&o);
        o.size = (uint32_t)offsetof(IglooVisibilityOptions, density_beyond);
        o.density_beyond = NAN;
        fill_outputs();
        EXPECT(igloo_visibility(layout64, origin, up, &seg, 1, &o, out_vis, out_dir, F),
               IGLOO_OK);
        CHECK(visibility_written(F));
        igloo_visibility_options_default(&o);
        o.flags = 1u << 20;
        VIS_FAILS(igloo_visibility(layout64, origin, up, &seg, 1, &o, out_vis, out_dir, F),
                  IGLOO_ERROR_INVALID_ARGUMENT);
        o.flags = UINT32_MAX;
        VIS_FAILS(igloo_visibility(layout64, origin, up, &seg, 1, &o, out_vis, out_dir, F),
                  IGLOO_ERROR_INVALID_ARGUMENT);
        /* Sub-faces: 0 and 1 are off, 2 to 4 measure coverage finer, more is refused. */
        {
            const uint32_t bad[3] = {5, 1000, UINT32_MAX};
            float plain[F];
            igloo_visibility_options_default(&o);
            EXPECT(igloo_visibility(layout64, origin, up, tuft_segments, TUFT_SEGMENTS, &o, plain,
                                    NULL, F),
                   IGLOO_OK);
            o.subdivision = 0;
            EXPECT(igloo_visibility(layout64, origin, up, tuft_segments, TUFT_SEGMENTS, &o,
                                    out_vis, NULL, F),
                   IGLOO_OK);
            CHECK(memcmp(plain, out_vis, sizeof plain) == 0);
            for (i = 2; i <= 4; i++) {
                o.subdivision = (uint32_t)i;
                fill_outputs();
                EXPECT(igloo_visibility(layout64, origin, up, tuft_segments, TUFT_SEGMENTS, &o,
                                        out_vis, out_dir, F),
                       IGLOO_OK);
                CHECK(visibility_written(F));
            }
            for (i = 0; i < 3; i++) {
                o.subdivision = bad[i];
                VIS_FAILS(igloo_visibility(layout64, origin, up, &seg, 1, &o, out_vis, out_dir, F),
                          IGLOO_ERROR_INVALID_ARGUMENT);
            }
        }
    }

    /* A failure leaves a message; the next success clears it. */
    fill_outputs();
    EXPECT(igloo_visibility(NULL, origin, up, &seg, 1, NULL, out_vis, out_dir, F),
           IGLOO_ERROR_NULL_POINTER);
    CHECK(strstr(igloo_last_error_message(), "layout") != NULL);
    EXPECT(igloo_visibility(layout64, origin, up, &seg, 1, NULL, out_vis, out_dir, F), IGLOO_OK);
    CHECK(igloo_last_error_message()[0] == '\0');
    EXPECT(igloo_visibility(layout64, origin, up, &seg, 1, NULL, out_vis, out_dir, 3),
           IGLOO_ERROR_BUFFER_TOO_SMALL);
    CHECK(strstr(igloo_last_error_message(), "64") != NULL); /* says how many it needs */
}

/* ---- scene ------------------------------------------------------------------------------ */

static IglooScene *tuft_scene; /* strands only; shared with the threads */

/* A scene of single-segment strands equals the brute force over the same segments. */
static void test_scene_equals_brute_force(void) {
    const IglooVec3 origin = vec3(0, 0, 0), up = vec3(0, 0, 1);
    IglooVec3 pts[2 * TUFT_SEGMENTS];
    float widths[2 * TUFT_SEGMENTS], opac[TUFT_SEGMENTS];
    uint32_t counts[TUFT_SEGMENTS];
    float a[F], b[F];
    IglooVec3 da[F], db[F];
    IglooStrands s;
    IglooScene *scene = NULL;
    size_t i;
    float err = 0.0f;
    for (i = 0; i < TUFT_SEGMENTS; i++) {
        pts[2 * i] = tuft_segments[i].p0;
        pts[2 * i + 1] = tuft_segments[i].p1;
        widths[2 * i] = widths[2 * i + 1] = tuft_segments[i].width;
        opac[i] = tuft_segments[i].opacity;
        counts[i] = 2;
    }
    s.points = pts;
    s.point_count = 2 * TUFT_SEGMENTS;
    s.vertex_counts = counts;
    s.strand_count = TUFT_SEGMENTS;
    s.widths = widths;
    s.width = NAN; /* ignored: widths are given */
    s.opacities = opac;
    s.opacity = NAN; /* ignored: opacities are given */
    EXPECT(igloo_scene_new(&s, NULL, 0, &scene), IGLOO_OK);
    CHECK(igloo_scene_segment_count(scene) == TUFT_SEGMENTS);
    EXPECT(igloo_visibility(layout64, origin, up, tuft_segments, TUFT_SEGMENTS, NULL, a, da, F),
           IGLOO_OK);
    EXPECT(igloo_scene_visibility(scene, layout64, origin, up, IGLOO_NO_STRAND, NULL, b, db, F),
           IGLOO_OK);
    for (i = 0; i < F; i++) {
        float d = fabsf(a[i] - b[i]);
        err = d > err ? d : err;
    }
    CHECK(err < 1e-5f);
    CHECK(memcmp(da, db, sizeof da) == 0);
    igloo_scene_free(scene);
}

static void test_scene(void) {
    static double sentinel_storage;
    IglooScene *const sentinel = (IglooScene *)(void *)&sentinel_storage;
    const IglooVec3 origin = vec3(0, 0, 0), up = vec3(0, 0, 1);
    IglooScene *s = sentinel;
    IglooStrands st;
    IglooMesh mesh, meshes[2];
    IglooVisibilityOptions o;
    size_t i;
    int b, c;
    float sum_none = 0.0f, sum_own = 0.0f;

#define SCENE_FAILS(strands, meshes, count, want)                                               \
    do {                                                                                        \
        s = sentinel;                                                                           \
        EXPECT(igloo_scene_new(strands, meshes, count, &s), want);                              \
        CHECK(s == sentinel);                                                                   \
    } while (0)

    /* The empty scene: every face visible, whatever the point. */
    EXPECT(igloo_scene_new(NULL, NULL, 0, &s), IGLOO_OK);
    CHECK(s != sentinel && s != NULL);
    CHECK(igloo_scene_segment_count(s) == 0 && igloo_scene_triangle_count(s) == 0);
    fill_outputs();
    EXPECT(igloo_scene_visibility(s, layout64, origin, up, IGLOO_NO_STRAND, NULL, out_vis,
                                  out_dir, F),
           IGLOO_OK);
    for (i = 0; i < F; i++) {
        CHECK(out_vis[i] == 1.0f);
    }
    igloo_scene_free(s);
    /* Empty arrays spelled out: counts of 0 with NULL or real pointers. */
    st = tuft_strands();
    st.point_count = st.strand_count = 0;
    mesh = roof_mesh();
    EXPECT(igloo_scene_new(&st, &mesh, 0, &s), IGLOO_OK);
    CHECK(igloo_scene_segment_count(s) == 0 && igloo_scene_triangle_count(s) == 0);
    igloo_scene_free(s);
    memset(&st, 0, sizeof st);
    EXPECT(igloo_scene_new(&st, NULL, 0, &s), IGLOO_OK);
    igloo_scene_free(s);
    mesh = roof_mesh();
    mesh.vertex_count = mesh.index_count = 0;
    EXPECT(igloo_scene_new(NULL, &mesh, 1, &s), IGLOO_OK);
    CHECK(igloo_scene_triangle_count(s) == 0);
    igloo_scene_free(s);

    /* The tuft, kept for the threads. */
    st = tuft_strands();
    EXPECT(igloo_scene_new(&st, NULL, 0, &tuft_scene), IGLOO_OK);
    CHECK(igloo_scene_segment_count(tuft_scene) == TUFT_SEGMENTS);
    CHECK(igloo_scene_triangle_count(tuft_scene) == 0);
    fill_outputs();
    EXPECT(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND, NULL,
                                  out_vis, out_dir, F),
           IGLOO_OK);
    CHECK(visibility_written(F));
    {
        float min_v = 1.0f;
        for (i = 0; i < F; i++) {
            min_v = out_vis[i] < min_v ? out_vis[i] : min_v;
        }
        CHECK(min_v < 1.0f);
    }

    /* Constant width and opacity instead of arrays. */
    st.widths = NULL;
    st.width = 0.01f;
    st.opacities = NULL;
    st.opacity = 0.7f;
    EXPECT(igloo_scene_new(&st, NULL, 0, &s), IGLOO_OK);
    EXPECT(igloo_scene_visibility(s, layout64, origin, up, IGLOO_NO_STRAND, NULL, out_vis, NULL,
                                  F),
           IGLOO_OK);
    igloo_scene_free(s);

    /* A point on strand 5, its own strand ignored: brighter than the same point unnamed. */
    {
        IglooVec3 p, t;
        float own[2 * F], none[2 * F];
        const IglooVec3 a = tuft_points[5 * TUFT_VERTS + 2], bb = tuft_points[5 * TUFT_VERTS + 3];
        float len;
        p = vec3(0.5f * (a.x + bb.x), 0.5f * (a.y + bb.y), 0.5f * (a.z + bb.z));
        t = vec3(bb.x - a.x, bb.y - a.y, bb.z - a.z);
        len = sqrtf(dot3(t, t));
        t = vec3(t.x / len, t.y / len, t.z / len);
        igloo_visibility_options_default(&o);
        o.flags = IGLOO_STRAND_POINT;
        EXPECT(igloo_scene_visibility(tuft_scene, layout64, p, t, 5, &o, own, NULL, 2 * F),
               IGLOO_OK);
        EXPECT(igloo_scene_visibility(tuft_scene, layout64, p, t, IGLOO_NO_STRAND, &o, none,
                                      NULL, 2 * F),
               IGLOO_OK);
        for (i = 0; i < 2 * F; i++) {
            sum_own += own[i];
            sum_none += none[i];
            CHECK(own[i] >= 0.0f && own[i] <= 1.0f && none[i] >= 0.0f && none[i] <= 1.0f);
        }
        CHECK(sum_own > sum_none);
        /* (uint32_t)-1 is IGLOO_NO_STRAND. */
        EXPECT(igloo_scene_visibility(tuft_scene, layout64, p, t, (uint32_t)-1, &o, own, NULL,
                                      2 * F),
               IGLOO_OK);
        CHECK(memcmp(own, none, sizeof own) == 0);
        /* Far field on: approximate, still in [0, 1]. */
        o.far_field = 1.5f;
        fill_outputs();
        EXPECT(igloo_scene_visibility(tuft_scene, layout64, p, t, 5, &o, out_vis, out_dir,
                                      2 * F),
               IGLOO_OK);
        CHECK(visibility_written(2 * F));
    }

    /* Triangles: a roof above the origin hides the top of the sky; two-sided or not, and
     * hair under the roof adds nothing to the faces the roof already blocks. */
    mesh = roof_mesh();
    EXPECT(igloo_scene_new(NULL, &mesh, 1, &s), IGLOO_OK);
    CHECK(igloo_scene_triangle_count(s) == 2);
    fill_outputs();
    EXPECT(igloo_scene_visibility(s, layout64, origin, up, IGLOO_NO_STRAND, NULL, out_vis,
                                  out_dir, F),
           IGLOO_OK);
    for (i = 0; i < F; i++) {
        /* Faces well inside the roof's cone (45 degrees from the top) are blocked. */
        if (out_dir[i].z > 0.9f) {
            CHECK(out_vis[i] < 1e-3f);
        }
        if (out_dir[i].z < 0.3f) {
            CHECK(out_vis[i] > 0.5f);
        }
    }
    igloo_scene_free(s);
    meshes[0] = roof_mesh();
    meshes[1] = roof_mesh();
    meshes[1].flags = IGLOO_MESH_TWO_SIDED;
    st = tuft_strands();
    EXPECT(igloo_scene_new(&st, meshes, 2, &s), IGLOO_OK);
    CHECK(igloo_scene_triangle_count(s) == 4);
    EXPECT(igloo_scene_visibility(s, layout64, origin, up, IGLOO_NO_STRAND, NULL, out_vis, NULL,
                                  F),
           IGLOO_OK);
    igloo_visibility_options_default(&o);
    o.flags = IGLOO_COUNT_HIDDEN_STRANDS;
    EXPECT(igloo_scene_visibility(s, layout64, origin, up, IGLOO_NO_STRAND, &o, out_vis, NULL,
                                  F),
           IGLOO_OK);
    igloo_scene_free(s);

    /* ---- igloo_scene_new failures ---- */
    EXPECT(igloo_scene_new(NULL, NULL, 0, NULL), IGLOO_ERROR_NULL_POINTER);
    st = tuft_strands();
    EXPECT(igloo_scene_new(&st, NULL, 0, NULL), IGLOO_ERROR_NULL_POINTER);
    st.points = NULL;
    SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_NULL_POINTER);
    st = tuft_strands();
    st.vertex_counts = NULL;
    SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_NULL_POINTER);
    SCENE_FAILS(NULL, NULL, 1, IGLOO_ERROR_NULL_POINTER);
    mesh = roof_mesh();
    mesh.vertices = NULL;
    SCENE_FAILS(NULL, &mesh, 1, IGLOO_ERROR_NULL_POINTER);
    mesh = roof_mesh();
    mesh.indices = NULL;
    SCENE_FAILS(NULL, &mesh, 1, IGLOO_ERROR_NULL_POINTER);

    /* SIZE_MAX and just-too-large counts, with real and NULL pointers. */
    st = tuft_strands();
    st.point_count = SIZE_MAX;
    SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);
    st.point_count = (size_t)IGLOO_MAX_POINTS + 1;
    SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);
    st.points = NULL;
    st.point_count = SIZE_MAX;
    SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);
    st = tuft_strands();
    st.strand_count = SIZE_MAX;
    SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);
    st.vertex_counts = NULL;
    SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);
    mesh = roof_mesh();
    SCENE_FAILS(NULL, &mesh, SIZE_MAX, IGLOO_ERROR_INVALID_ARGUMENT);
    SCENE_FAILS(NULL, NULL, SIZE_MAX, IGLOO_ERROR_INVALID_ARGUMENT);
    mesh.vertex_count = SIZE_MAX;
    SCENE_FAILS(NULL, &mesh, 1, IGLOO_ERROR_INVALID_ARGUMENT);
    mesh = roof_mesh();
    mesh.index_count = SIZE_MAX; /* SIZE_MAX is a multiple of 3 on 64-bit */
    SCENE_FAILS(NULL, &mesh, 1, IGLOO_ERROR_INVALID_ARGUMENT);
    mesh.index_count = SIZE_MAX - 1;
    SCENE_FAILS(NULL, &mesh, 1, IGLOO_ERROR_INVALID_ARGUMENT);
    mesh.index_count = 3 * ((size_t)IGLOO_MAX_TRIANGLES + 1);
    SCENE_FAILS(NULL, &mesh, 1, IGLOO_ERROR_INVALID_ARGUMENT);

    /* Counts of 0 that do not add up, and other inconsistent counts. */
    st = tuft_strands();
    st.point_count = 0;
    SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT); /* counts sum to more */
    st = tuft_strands();
    st.strand_count = 0;
    SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT); /* points left over */
    st = tuft_strands();
    st.point_count -= 1;
    SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);
    {
        uint32_t counts[TUFT_STRANDS];
        memcpy(counts, tuft_counts, sizeof counts);
        counts[0] = 1; /* a strand of one vertex */
        counts[1] += TUFT_VERTS - 1;
        st = tuft_strands();
        st.vertex_counts = counts;
        SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);
        counts[0] = 0;
        counts[1] += 1;
        SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);
        counts[0] = UINT32_MAX;
        SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);
    }
    mesh = roof_mesh();
    mesh.index_count = 4;
    SCENE_FAILS(NULL, &mesh, 1, IGLOO_ERROR_INVALID_ARGUMENT);
    mesh = roof_mesh();
    mesh.flags = 2; /* unknown flag */
    SCENE_FAILS(NULL, &mesh, 1, IGLOO_ERROR_INVALID_ARGUMENT);
    mesh.flags = UINT32_MAX;
    SCENE_FAILS(NULL, &mesh, 1, IGLOO_ERROR_INVALID_ARGUMENT);
    mesh = roof_mesh();
    mesh.vertex_count = 3; /* index 3 out of range */
    SCENE_FAILS(NULL, &mesh, 1, IGLOO_ERROR_INVALID_ARGUMENT);
    mesh.vertex_count = 0;
    SCENE_FAILS(NULL, &mesh, 1, IGLOO_ERROR_INVALID_ARGUMENT);
    {
        uint32_t idx[3] = {0, 1, UINT32_MAX};
        mesh = roof_mesh();
        mesh.indices = idx;
        mesh.index_count = 3;
        SCENE_FAILS(NULL, &mesh, 1, IGLOO_ERROR_INVALID_ARGUMENT);
    }

    /* NaN and infinities in every float input of a scene. */
    for (b = 0; b < 3; b++) {
        IglooVec3 pts[TUFT_POINTS];
        float widths[TUFT_POINTS], opac[TUFT_STRANDS];
        IglooVec3 verts[4];
        for (c = 0; c < 3; c++) {
            memcpy(pts, tuft_points, sizeof pts);
            *(c == 0 ? &pts[17].x : c == 1 ? &pts[17].y : &pts[17].z) = bad_floats[b];
            st = tuft_strands();
            st.points = pts;
            SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);

            mesh = roof_mesh();
            memcpy(verts, roof_vertices, sizeof verts);
            *(c == 0 ? &verts[2].x : c == 1 ? &verts[2].y : &verts[2].z) = bad_floats[b];
            mesh.vertices = verts;
            SCENE_FAILS(NULL, &mesh, 1, IGLOO_ERROR_INVALID_ARGUMENT);
        }
        memcpy(widths, tuft_widths, sizeof widths);
        widths[TUFT_POINTS - 1] = bad_floats[b];
        st = tuft_strands();
        st.widths = widths;
        SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);
        memcpy(opac, tuft_opacities, sizeof opac);
        opac[3] = bad_floats[b];
        st = tuft_strands();
        st.opacities = opac;
        SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);
        st = tuft_strands();
        st.widths = NULL;
        st.width = bad_floats[b];
        SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);
        st = tuft_strands();
        st.opacities = NULL;
        st.opacity = bad_floats[b];
        SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);
    }
    st = tuft_strands();
    st.widths = NULL;
    st.width = 0.0f;
    SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);
    st.width = -1.0f;
    SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);
    st = tuft_strands();
    st.opacities = NULL;
    st.opacity = 1.01f;
    SCENE_FAILS(&st, NULL, 0, IGLOO_ERROR_INVALID_ARGUMENT);

    /* ---- igloo_scene_visibility failures ---- */
    VIS_FAILS(igloo_scene_visibility(NULL, layout64, origin, up, IGLOO_NO_STRAND, NULL, out_vis,
                                     out_dir, F),
              IGLOO_ERROR_NULL_POINTER);
    VIS_FAILS(igloo_scene_visibility(tuft_scene, NULL, origin, up, IGLOO_NO_STRAND, NULL,
                                     out_vis, out_dir, F),
              IGLOO_ERROR_NULL_POINTER);
    VIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND, NULL,
                                     NULL, out_dir, F),
              IGLOO_ERROR_NULL_POINTER);
    VIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND, NULL,
                                     NULL, NULL, 0),
              IGLOO_ERROR_BUFFER_TOO_SMALL);
    VIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND, NULL,
                                     out_vis, out_dir, 0),
              IGLOO_ERROR_BUFFER_TOO_SMALL);
    VIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND, NULL,
                                     out_vis, out_dir, F - 1),
              IGLOO_ERROR_BUFFER_TOO_SMALL);
    VIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND, NULL,
                                     out_vis, out_dir, SIZE_MAX),
              IGLOO_ERROR_INVALID_ARGUMENT);
    igloo_visibility_options_default(&o);
    o.flags = IGLOO_STRAND_POINT;
    VIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND, &o,
                                     out_vis, out_dir, F),
              IGLOO_ERROR_BUFFER_TOO_SMALL);
    VIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, TUFT_STRANDS, &o,
                                     out_vis, out_dir, 2 * F),
              IGLOO_ERROR_INVALID_ARGUMENT);
    VIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, UINT32_MAX - 1, &o,
                                     out_vis, out_dir, 2 * F),
              IGLOO_ERROR_INVALID_ARGUMENT);
    /* A surface point lies on no strand. */
    VIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, 0, NULL, out_vis, out_dir,
                                     F),
              IGLOO_ERROR_INVALID_ARGUMENT);
    VIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, vec3(0, 0, 0),
                                     IGLOO_NO_STRAND, NULL, out_vis, out_dir, F),
              IGLOO_ERROR_INVALID_ARGUMENT);
    for (b = 0; b < 3; b++) {
        for (c = 0; c < 3; c++) {
            IglooVec3 p = origin, n = up;
            *(c == 0 ? &p.x : c == 1 ? &p.y : &p.z) = bad_floats[b];
            *(c == 0 ? &n.x : c == 1 ? &n.y : &n.z) = bad_floats[b];
            VIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, p, up, IGLOO_NO_STRAND, NULL,
                                             out_vis, out_dir, F),
                      IGLOO_ERROR_INVALID_ARGUMENT);
            VIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, n, IGLOO_NO_STRAND,
                                             NULL, out_vis, out_dir, F),
                      IGLOO_ERROR_INVALID_ARGUMENT);
        }
        for (c = 0; c < OPTION_FLOATS; c++) {
            o = options_with(c, bad_floats[b]);
            if (c == 3 && b == 1) {
                continue; /* max_distance = +INFINITY is valid (tested above) */
            }
            VIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND,
                                             &o, out_vis, out_dir, F),
                      IGLOO_ERROR_INVALID_ARGUMENT);
        }
    }
    igloo_visibility_options_default(&o);
    o.size = 0;
    VIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND, &o,
                                     out_vis, out_dir, F),
              IGLOO_ERROR_INVALID_ARGUMENT);

    CHECK(igloo_scene_segment_count(NULL) == 0);
    CHECK(igloo_scene_triangle_count(NULL) == 0);
    igloo_scene_free(NULL); /* a no-op */
    passed++;
}

/* ---- 16 threads on one layout and one scene --------------------------------------------- */

#define THREADS 16
#define POINTS 24

/* Shading points: under the tuft (surface points) and on strands (strand points). */
static IglooVec3 point_at(int i) {
    return vec3(0.05f * (float)(i % 6) - 0.12f, 0.04f * (float)(i / 6) - 0.06f,
                i % 2 ? 0.0f : 0.45f);
}

typedef struct Results {
    float brute[POINTS][F];
    float scene[POINTS][F];
    float strand[POINTS][2 * F];
    IglooVec3 dirs[POINTS][F];
    int bad_status;
    int bad_message;
} Results;

static Results reference;
static Results per_thread[THREADS];

static void compute(Results *r) {
    IglooVisibilityOptions strand_opts;
    const IglooVec3 up = vec3(0, 0, 1);
    int i;
    igloo_visibility_options_default(&strand_opts);
    strand_opts.flags = IGLOO_STRAND_POINT;
    r->bad_status = 0;
    r->bad_message = 0;
    for (i = 0; i < POINTS; i++) {
        uint32_t strand = (uint32_t)(i * 7) % TUFT_STRANDS;
        const IglooVec3 a = tuft_points[strand * TUFT_VERTS + 1];
        IglooVec3 t = tuft_points[strand * TUFT_VERTS + 2];
        float len;
        t = vec3(t.x - a.x, t.y - a.y, t.z - a.z);
        len = sqrtf(dot3(t, t));
        t = vec3(t.x / len, t.y / len, t.z / len);
        r->bad_status += igloo_visibility(layout64, point_at(i), up, tuft_segments,
                                          TUFT_SEGMENTS, NULL, r->brute[i], r->dirs[i],
                                          F) != IGLOO_OK;
        r->bad_status += igloo_scene_visibility(tuft_scene, layout64, point_at(i), up,
                                                IGLOO_NO_STRAND, NULL, r->scene[i], NULL,
                                                F) != IGLOO_OK;
        r->bad_status += igloo_scene_visibility(tuft_scene, layout64, a, t, strand, &strand_opts,
                                                r->strand[i], NULL, 2 * F) != IGLOO_OK;
        /* Each thread's error message is its own. */
        r->bad_status += igloo_visibility(NULL, a, t, NULL, 0, NULL, NULL, NULL, 0) !=
                         IGLOO_ERROR_NULL_POINTER;
        r->bad_message += strstr(igloo_last_error_message(), "layout") == NULL;
    }
}

static void *worker(void *arg) {
    compute((Results *)arg);
    return NULL;
}

static void test_threads(void) {
    pthread_t threads[THREADS];
    int i, started = 0;
    compute(&reference);
    CHECK(reference.bad_status == 0 && reference.bad_message == 0);
    for (i = 0; i < THREADS; i++) {
        memset(&per_thread[i], 0, sizeof per_thread[i]);
        started += pthread_create(&threads[i], NULL, worker, &per_thread[i]) == 0;
    }
    CHECK(started == THREADS);
    for (i = 0; i < started; i++) {
        pthread_join(threads[i], NULL);
    }
    for (i = 0; i < THREADS; i++) {
        const Results *r = &per_thread[i];
        CHECK(r->bad_status == 0 && r->bad_message == 0);
        CHECK(memcmp(r->brute, reference.brute, sizeof r->brute) == 0);
        CHECK(memcmp(r->scene, reference.scene, sizeof r->scene) == 0);
        CHECK(memcmp(r->strand, reference.strand, sizeof r->strand) == 0);
        CHECK(memcmp(r->dirs, reference.dirs, sizeof r->dirs) == 0);
    }
    /* The results are not trivially equal: some point is shadowed. */
    {
        int shadowed = 0, k;
        for (i = 0; i < POINTS; i++) {
            for (k = 0; k < F; k++) {
                shadowed += reference.scene[i][k] < 1.0f;
            }
        }
        CHECK(shadowed > 0);
    }
}

/* ---- the density far field ------------------------------------------------------------- */

static void test_scene_density(void) {
    const IglooVec3 origin = vec3(0, 0, 0), up = vec3(0, 0, 1);
    IglooVisibilityOptions o;
    IglooScene *s = NULL;
    IglooStrands st = tuft_strands();
    float exact[F], dense[F];
    double blocked_exact = 0.0, blocked_dense = 0.0;
    size_t i;

    EXPECT(igloo_scene_add_density(NULL, 64), IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_scene_new(&st, NULL, 0, &s), IGLOO_OK);
    /* Without a grid, asking for the density far field is an error; outputs stay untouched. */
    igloo_visibility_options_default(&o);
    o.density_beyond = 0.05f;
    VIS_FAILS(igloo_scene_visibility(s, layout64, origin, up, IGLOO_NO_STRAND, &o, out_vis,
                                     out_dir, F),
              IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_scene_add_density(s, 0), IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_scene_add_density(s, 1), IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_scene_add_density(s, 513), IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_scene_add_density(s, UINT32_MAX), IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_scene_add_density(s, 64), IGLOO_OK);
    EXPECT(igloo_scene_add_density(s, 32), IGLOO_OK); /* replaces the first grid */
    /* With it: in [0, 1], and it darkens about as much as projecting every segment does. */
    EXPECT(igloo_scene_visibility(s, layout64, origin, up, IGLOO_NO_STRAND, NULL, exact, NULL,
                                  F),
           IGLOO_OK);
    EXPECT(igloo_scene_visibility(s, layout64, origin, up, IGLOO_NO_STRAND, &o, dense, NULL, F),
           IGLOO_OK);
    for (i = 0; i < F; i++) {
        CHECK(dense[i] >= 0.0f && dense[i] <= 1.0f);
        blocked_exact += 1.0 - exact[i];
        blocked_dense += 1.0 - dense[i];
    }
    CHECK(blocked_exact > 0.0);
    CHECK(blocked_dense > 0.5 * blocked_exact && blocked_dense < 2.0 * blocked_exact);
    /* A cap on the near segments: in [0, 1]; one segment at most is projected, so the far field
     * starts nearer and the result differs from the uncapped one. Without `density_beyond` the
     * cap is an error. */
    o.density_beyond = 0.5f;
    EXPECT(igloo_scene_visibility(s, layout64, origin, up, IGLOO_NO_STRAND, &o, dense, NULL, F),
           IGLOO_OK);
    o.near_segments = 1;
    EXPECT(igloo_scene_visibility(s, layout64, origin, up, IGLOO_NO_STRAND, &o, exact, NULL, F),
           IGLOO_OK);
    {
        int differs = 0;
        for (i = 0; i < F; i++) {
            CHECK(exact[i] >= 0.0f && exact[i] <= 1.0f);
            differs |= exact[i] != dense[i];
        }
        CHECK(differs);
    }
    o.density_beyond = 0.0f;
    VIS_FAILS(igloo_scene_visibility(s, layout64, origin, up, IGLOO_NO_STRAND, &o, out_vis,
                                     out_dir, F),
              IGLOO_ERROR_INVALID_ARGUMENT);
    o.near_segments = 0;
    o.density_beyond = 0.05f;
    /* A density far field radius is ignored by the brute-force call. */
    EXPECT(igloo_visibility(layout64, origin, up, NULL, 0, &o, out_vis, NULL, F), IGLOO_OK);
    igloo_scene_free(s);
}

static void test_options_preset(void) {
    const IglooVec3 origin = vec3(0, 0, 0), up = vec3(0, 0, 1);
    IglooVisibilityOptions o, sentinel;
    IglooScene *s = NULL, *empty = NULL;
    IglooStrands st = tuft_strands();
    uint32_t faces = 7;
    const uint32_t want_faces[3] = {64, 256, 1024};
    uint32_t q;

    memset(&sentinel, 0xAB, sizeof sentinel);
    EXPECT(igloo_scene_new(&st, NULL, 0, &s), IGLOO_OK);
    o = sentinel;
    EXPECT(igloo_visibility_options_preset(NULL, IGLOO_QUALITY_DEFAULT, &o, &faces),
           IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_visibility_options_preset(s, IGLOO_QUALITY_DEFAULT, NULL, &faces),
           IGLOO_ERROR_NULL_POINTER);
    /* The presets use the density far field: without a grid, an error naming the call to make. */
    EXPECT(igloo_visibility_options_preset(s, IGLOO_QUALITY_DEFAULT, &o, &faces),
           IGLOO_ERROR_INVALID_ARGUMENT);
    CHECK(strstr(igloo_last_error_message(), "igloo_scene_add_density") != NULL);
    CHECK(memcmp(&o, &sentinel, sizeof o) == 0 && faces == 7);
    EXPECT(igloo_scene_add_density(s, IGLOO_PRESET_DENSITY_RESOLUTION), IGLOO_OK);
    EXPECT(igloo_visibility_options_preset(s, 3, &o, &faces), IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_visibility_options_preset(s, UINT32_MAX, &o, &faces),
           IGLOO_ERROR_INVALID_ARGUMENT);
    CHECK(memcmp(&o, &sentinel, sizeof o) == 0 && faces == 7);
    for (q = IGLOO_QUALITY_PREVIEW; q <= IGLOO_QUALITY_FINAL; q++) {
        IglooLayout *l = NULL;
        IglooVisibilityOptions d;
        EXPECT(igloo_visibility_options_preset(s, q, &o, &faces), IGLOO_OK);
        CHECK(faces == want_faces[q]);
        /* The far field on, the rest the defaults. */
        igloo_visibility_options_default(&d);
        CHECK(o.size == sizeof(IglooVisibilityOptions));
        CHECK(o.density_beyond > 0.0f && isfinite(o.density_beyond));
        CHECK(o.near_segments == 64);
        d.density_beyond = o.density_beyond;
        d.near_segments = o.near_segments;
        CHECK(memcmp(&o, &d, sizeof o) == 0);
        /* And they run. */
        EXPECT(igloo_layout_new(faces, 0, &l), IGLOO_OK);
        EXPECT(igloo_scene_visibility(s, l, origin, up, IGLOO_NO_STRAND, &o, out_vis, NULL,
                                      faces),
               IGLOO_OK);
        igloo_layout_free(l);
    }
    /* `out_faces` may be NULL. */
    EXPECT(igloo_visibility_options_preset(s, IGLOO_QUALITY_FINAL, &o, NULL), IGLOO_OK);
    /* Without strands there is nothing to aggregate: the exact defaults, no grid needed. */
    EXPECT(igloo_scene_new(NULL, NULL, 0, &empty), IGLOO_OK);
    EXPECT(igloo_visibility_options_preset(empty, IGLOO_QUALITY_DEFAULT, &o, &faces), IGLOO_OK);
    {
        IglooVisibilityOptions d;
        igloo_visibility_options_default(&d);
        CHECK(memcmp(&o, &d, sizeof o) == 0 && faces == 256);
    }
    igloo_scene_free(empty);
    igloo_scene_free(s);
}

/* ---- lighting, materials and igloo_shade ------------------------------------------------ */

static IglooVec3 out_rgb; /* igloo_shade's output, filled with the sentinel before a call */

static void fill_rgb(void) { out_rgb = vec3(SENTINEL, SENTINEL, SENTINEL); }

static int rgb_untouched(void) {
    return out_rgb.x == SENTINEL && out_rgb.y == SENTINEL && out_rgb.z == SENTINEL;
}

static int close_to(float got, double want, double tol) {
    return fabs((double)got - want) <= tol * (fabs(want) > 1.0 ? fabs(want) : 1.0);
}

static float all_visible[2 * MAX_OUT];
static float half_visible[2 * MAX_OUT];

static void fill_visibility(void) {
    size_t i;
    for (i = 0; i < 2 * MAX_OUT; i++) {
        all_visible[i] = 1.0f;
        half_visible[i] = 0.5f;
    }
}

static IglooMaterial material(uint32_t kind) {
    IglooMaterial m;
    memset(&m, 0xCD, sizeof m);
    if (igloo_material_default(kind, &m) != IGLOO_OK) {
        failed++;
        fprintf(stderr, "FAIL: igloo_material_default(%u)\n", kind);
    }
    return m;
}

static IglooVisibilityOptions strand_options(void) {
    IglooVisibilityOptions o;
    igloo_visibility_options_default(&o);
    o.flags = IGLOO_STRAND_POINT;
    return o;
}

/* A lighting of one constant environment. */
static IglooLighting *constant_lighting(float radiance) {
    IglooLighting *l = NULL;
    EXPECT(igloo_lighting_new(&l), IGLOO_OK);
    EXPECT(igloo_lighting_set_constant(l, vec3(radiance, radiance, radiance)), IGLOO_OK);
    return l;
}

/* Shades a surface point (origin, normal +z) or a strand point (origin, tangent +x) with all
 * faces visible; returns the red channel, or NAN on failure. */
static float shade_simple(const IglooLayout *layout, const IglooLighting *l, uint32_t kind,
                          int strand, const float *vis) {
    IglooMaterial m = material(kind);
    IglooVisibilityOptions o = strand_options();
    uint32_t faces = igloo_layout_face_count(layout);
    IglooVec3 out = vec3(NAN, NAN, NAN);
    m.specular = vec3(0, 0, 0);
    if (igloo_shade(layout, l, vec3(0, 0, 0), strand ? vec3(1, 0, 0) : vec3(0, 0, 1),
                    strand ? &o : NULL, vis, strand ? 2 * (size_t)faces : faces, &m,
                    strand ? vec3(0, 1, 0) : vec3(0, 0, 1), &out) != IGLOO_OK) {
        fprintf(stderr, "shade_simple: %s\n", igloo_last_error_message());
        return NAN;
    }
    return out.x;
}

static void test_material_default(void) {
    const uint32_t kinds[3] = {IGLOO_MATERIAL_LAMBERT, IGLOO_MATERIAL_KAJIYA_KAY,
                               IGLOO_MATERIAL_FIBER};
    const uint32_t bad_kinds[4] = {0, 4, 0x80000001u, UINT32_MAX};
    IglooMaterial m, untouched;
    size_t i;
    for (i = 0; i < 3; i++) {
        memset(&m, 0xCD, sizeof m);
        EXPECT(igloo_material_default(kinds[i], &m), IGLOO_OK);
        CHECK(m.size == sizeof(IglooMaterial) && m.kind == kinds[i]);
        CHECK(m.color.x == 1.0f && m.color.y == 1.0f && m.color.z == 1.0f);
        CHECK(m.specular.x == 0.0f && m.specular.y == 0.0f && m.specular.z == 0.0f);
        CHECK(m.exponent == 40.0f && m.beta_m == 0.3f && m.beta_n == 0.3f);
        CHECK(fabsf(m.alpha - 0.0349066f) < 1e-6f && m.eta == 1.55f);
        CHECK(m.multiple_scattering == 1);
        EXPECT(igloo_material_default(kinds[i], NULL), IGLOO_ERROR_NULL_POINTER);
    }
    for (i = 0; i < 4; i++) {
        memset(&m, 0xCD, sizeof m);
        memset(&untouched, 0xCD, sizeof untouched);
        EXPECT(igloo_material_default(bad_kinds[i], &m), IGLOO_ERROR_INVALID_ARGUMENT);
        CHECK(memcmp(&m, &untouched, sizeof m) == 0);
        CHECK(strstr(igloo_last_error_message(), "kind") != NULL);
    }
}

/* The reference point of test_lighting_errors: a lighting's state, seen through igloo_shade
 * at a surface point and a strand point (bit patterns compared). */
static void lighting_signature(const IglooLighting *l, IglooVec3 sig[2]) {
    IglooMaterial lam = material(IGLOO_MATERIAL_LAMBERT), kk = material(IGLOO_MATERIAL_KAJIYA_KAY);
    IglooVisibilityOptions o = strand_options();
    kk.specular = vec3(0.5f, 0.5f, 0.5f);
    sig[0] = sig[1] = vec3(NAN, NAN, NAN);
    EXPECT(igloo_shade(layout64, l, vec3(0.1f, 0.2f, 0.0f), vec3(0, 0, 1), NULL, all_visible, F,
                       &lam, vec3(0, 0, 1), &sig[0]),
           IGLOO_OK);
    EXPECT(igloo_shade(layout64, l, vec3(0.1f, 0.2f, 0.0f), vec3(0.6f, 0.0f, 0.8f), &o,
                       all_visible, 2 * F, &kk, vec3(0, 1, 0), &sig[1]),
           IGLOO_OK);
}

static void test_lighting_errors(void) {
    static double sentinel_storage;
    IglooLighting *const sentinel = (IglooLighting *)(void *)&sentinel_storage;
    IglooLighting *l = sentinel, *many = NULL;
    IglooVec3 before[2], after[2];
    const IglooVec3 o3 = vec3(0, 0, 2), z = vec3(0, 0, 1), down = vec3(0, 0, -1),
                    white = vec3(1, 1, 1), hu = vec3(0.5f, 0, 0), hv = vec3(0, 0.5f, 0);
    float rgb[4 * 2 * 3];
    float rot[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    size_t count, i;
    int b, c;

    EXPECT(igloo_lighting_new(NULL), IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_lighting_new(&l), IGLOO_OK);
    CHECK(l != sentinel && l != NULL);
    CHECK(igloo_lighting_light_count(l) == 0);
    CHECK(igloo_lighting_light_count(NULL) == 0);
    igloo_lighting_free(NULL); /* a no-op */

    /* A new lighting is black. */
    {
        IglooVec3 sig[2];
        lighting_signature(l, sig);
        CHECK(sig[0].x == 0.0f && sig[0].y == 0.0f && sig[1].z == 0.0f);
    }

    /* Something of every kind, so that a failed call has something to leave unchanged. */
    EXPECT(igloo_lighting_set_sky(l, vec3(1.0f, 0.9f, 0.8f), vec3(0.1f, 0.1f, 0.1f), z),
           IGLOO_OK);
    EXPECT(igloo_lighting_add_rect(l, o3, hu, hv, down, white, 3.0f), IGLOO_OK);
    EXPECT(igloo_lighting_add_disk(l, vec3(1, 0, 2), down, 0.3f, white, 2.0f), IGLOO_OK);
    EXPECT(igloo_lighting_add_sphere(l, vec3(-1, 0, 1), 0.25f, vec3(1, 0.5f, 0.2f), 4.0f),
           IGLOO_OK);
    EXPECT(igloo_lighting_add_distant(l, vec3(0.6f, 0, 0.8f), white, 2.0f), IGLOO_OK);
    CHECK(igloo_lighting_light_count(l) == 4);
    lighting_signature(l, before);
    CHECK(before[0].x > 0.0f && before[1].x > 0.0f);
    count = igloo_lighting_light_count(l);

#define LIGHT_FAILS(call, want)                                                                 \
    do {                                                                                        \
        EXPECT(call, want);                                                                     \
        CHECK(igloo_lighting_light_count(l) == count);                                          \
    } while (0)

    /* NULL lighting, for every setter. */
    LIGHT_FAILS(igloo_lighting_set_constant(NULL, white), IGLOO_ERROR_NULL_POINTER);
    LIGHT_FAILS(igloo_lighting_set_sky(NULL, white, white, z), IGLOO_ERROR_NULL_POINTER);
    for (i = 0; i < 8 * 3; i++) rgb[i] = 0.5f;
    LIGHT_FAILS(igloo_lighting_set_environment_map(NULL, 4, 2, rgb, 24, NULL, F),
                IGLOO_ERROR_NULL_POINTER);
    LIGHT_FAILS(igloo_lighting_add_rect(NULL, o3, hu, hv, down, white, 1.0f),
                IGLOO_ERROR_NULL_POINTER);
    LIGHT_FAILS(igloo_lighting_add_disk(NULL, o3, down, 1.0f, white, 1.0f),
                IGLOO_ERROR_NULL_POINTER);
    LIGHT_FAILS(igloo_lighting_add_sphere(NULL, o3, 1.0f, white, 1.0f), IGLOO_ERROR_NULL_POINTER);
    LIGHT_FAILS(igloo_lighting_add_distant(NULL, z, white, 1.0f), IGLOO_ERROR_NULL_POINTER);

    /* NaN and infinities in every float input of every setter. */
    for (b = 0; b < 3; b++) {
        const float x = bad_floats[b];
        for (c = 0; c < 3; c++) {
#define WITH(v, value) (c == 0 ? vec3(value, (v).y, (v).z) : c == 1 ? vec3((v).x, value, (v).z) \
                                                                    : vec3((v).x, (v).y, value))
            LIGHT_FAILS(igloo_lighting_set_constant(l, WITH(white, x)),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_set_sky(l, WITH(white, x), white, z),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_set_sky(l, white, WITH(white, x), z),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_set_sky(l, white, white, WITH(z, x)),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_add_rect(l, WITH(o3, x), hu, hv, down, white, 1.0f),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_add_rect(l, o3, WITH(hu, x), hv, down, white, 1.0f),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_add_rect(l, o3, hu, WITH(hv, x), down, white, 1.0f),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_add_rect(l, o3, hu, hv, WITH(down, x), white, 1.0f),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_add_rect(l, o3, hu, hv, down, WITH(white, x), 1.0f),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_add_disk(l, WITH(o3, x), down, 1.0f, white, 1.0f),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_add_disk(l, o3, WITH(down, x), 1.0f, white, 1.0f),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_add_disk(l, o3, down, 1.0f, WITH(white, x), 1.0f),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_add_sphere(l, WITH(o3, x), 1.0f, white, 1.0f),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_add_sphere(l, o3, 1.0f, WITH(white, x), 1.0f),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_add_distant(l, WITH(z, x), white, 1.0f),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_add_distant(l, z, WITH(white, x), 1.0f),
                        IGLOO_ERROR_INVALID_ARGUMENT);
#undef WITH
        }
        LIGHT_FAILS(igloo_lighting_add_rect(l, o3, hu, hv, down, white, x),
                    IGLOO_ERROR_INVALID_ARGUMENT);
        LIGHT_FAILS(igloo_lighting_add_disk(l, o3, down, x, white, 1.0f),
                    IGLOO_ERROR_INVALID_ARGUMENT);
        LIGHT_FAILS(igloo_lighting_add_disk(l, o3, down, 1.0f, white, x),
                    IGLOO_ERROR_INVALID_ARGUMENT);
        LIGHT_FAILS(igloo_lighting_add_sphere(l, o3, x, white, 1.0f), IGLOO_ERROR_INVALID_ARGUMENT);
        LIGHT_FAILS(igloo_lighting_add_sphere(l, o3, 1.0f, white, x), IGLOO_ERROR_INVALID_ARGUMENT);
        LIGHT_FAILS(igloo_lighting_add_distant(l, z, white, x), IGLOO_ERROR_INVALID_ARGUMENT);
        /* ... and in the environment map's texels (each channel) and rotation (each entry). */
        for (c = 0; c < 3; c++) {
            for (i = 0; i < 24; i++) rgb[i] = 0.5f;
            rgb[3 * 5 + c] = x;
            LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, rgb, 24, NULL, F),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            CHECK(strstr(igloo_last_error_message(), "texel (1, 1)") != NULL);
        }
        for (i = 0; i < 24; i++) rgb[i] = 0.5f;
        for (c = 0; c < 9; c++) {
            float bad_rot[9];
            memcpy(bad_rot, rot, sizeof rot);
            bad_rot[c] = x;
            LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, rgb, 24, bad_rot, F),
                        IGLOO_ERROR_INVALID_ARGUMENT);
        }
    }

    /* Finite values out of range. */
    LIGHT_FAILS(igloo_lighting_set_constant(l, vec3(1, -0.1f, 1)), IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_set_sky(l, white, white, vec3(0, 0, 0)),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_set_sky(l, white, white, vec3(0, 0, 2)),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_set_sky(l, vec3(-1, 1, 1), white, z), IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_add_rect(l, o3, vec3(0, 0, 0), hv, down, white, 1.0f),
                IGLOO_ERROR_INVALID_ARGUMENT); /* no area */
    LIGHT_FAILS(igloo_lighting_add_rect(l, o3, hu, vec3(1.0f, 0, 0), down, white, 1.0f),
                IGLOO_ERROR_INVALID_ARGUMENT); /* parallel edges */
    LIGHT_FAILS(igloo_lighting_add_rect(l, o3, hu, hv, vec3(0, 0, -2), white, 1.0f),
                IGLOO_ERROR_INVALID_ARGUMENT); /* not unit */
    LIGHT_FAILS(igloo_lighting_add_rect(l, o3, hu, hv, vec3(0.6f, 0, -0.8f), white, 1.0f),
                IGLOO_ERROR_INVALID_ARGUMENT); /* not perpendicular */
    CHECK(strstr(igloo_last_error_message(), "perpendicular") != NULL);
    LIGHT_FAILS(igloo_lighting_add_rect(l, o3, hu, hv, down, vec3(1, 1, -1), 1.0f),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_add_rect(l, o3, hu, hv, down, white, -1.0f),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_add_rect(l, o3, hu, hv, down, vec3(1e30f, 1, 1), 1e30f),
                IGLOO_ERROR_INVALID_ARGUMENT); /* the radiance overflows */
    LIGHT_FAILS(igloo_lighting_add_rect(l, vec3(2e9f, 0, 0), hu, hv, down, white, 1.0f),
                IGLOO_ERROR_INVALID_ARGUMENT); /* beyond the coordinate limit */
    LIGHT_FAILS(igloo_lighting_add_rect(l, o3, vec3(2e9f, 0, 0), hv, down, white, 1.0f),
                IGLOO_ERROR_INVALID_ARGUMENT);
    {
        const float radii[4] = {0.0f, -0.0f, -1.0f, 2e9f};
        for (i = 0; i < 4; i++) {
            LIGHT_FAILS(igloo_lighting_add_disk(l, o3, down, radii[i], white, 1.0f),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            LIGHT_FAILS(igloo_lighting_add_sphere(l, o3, radii[i], white, 1.0f),
                        IGLOO_ERROR_INVALID_ARGUMENT);
        }
    }
    LIGHT_FAILS(igloo_lighting_add_disk(l, o3, vec3(0, 0, 0), 1.0f, white, 1.0f),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_add_disk(l, o3, vec3(0, 0.5f, 0), 1.0f, white, 1.0f),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_add_disk(l, o3, down, 1.0f, white, -2.0f),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_add_sphere(l, o3, 1.0f, vec3(0, -1, 0), 1.0f),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_add_distant(l, vec3(0, 0, 0), white, 1.0f),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_add_distant(l, vec3(1, 1, 0), white, 1.0f),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_add_distant(l, z, white, -0.5f), IGLOO_ERROR_INVALID_ARGUMENT);

    /* The environment map: sizes, counts (0 and SIZE_MAX), pointers, rotation, face count. */
    LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, NULL, 24, NULL, F),
                IGLOO_ERROR_NULL_POINTER);
    LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, NULL, 0, NULL, F),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, rgb, 0, NULL, F),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, rgb, 23, NULL, F),
                IGLOO_ERROR_INVALID_ARGUMENT);
    CHECK(strstr(igloo_last_error_message(), "24") != NULL); /* says how many it needs */
    LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, rgb, 25, NULL, F),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, rgb, SIZE_MAX, NULL, F),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, NULL, SIZE_MAX, NULL, F),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_set_environment_map(l, 0, 2, rgb, 0, NULL, F),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 0, rgb, 0, NULL, F),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_set_environment_map(l, UINT32_MAX, UINT32_MAX, rgb, SIZE_MAX,
                                                   NULL, F),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_set_environment_map(l, 16384, 8193, rgb, 3u * 16384u * 8193u,
                                                   NULL, F),
                IGLOO_ERROR_INVALID_ARGUMENT); /* one row over IGLOO_MAX_ENVIRONMENT_TEXELS */
    LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, rgb, 24, NULL, 0),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, rgb, 24, NULL, IGLOO_MAX_FACES + 1),
                IGLOO_ERROR_INVALID_ARGUMENT);
    LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, rgb, 24, NULL, UINT32_MAX),
                IGLOO_ERROR_INVALID_ARGUMENT);
    rgb[7] = -0.25f;
    LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, rgb, 24, NULL, F),
                IGLOO_ERROR_INVALID_ARGUMENT);
    rgb[7] = 0.5f;
    {
        const float shear[9] = {1, 0, 0, 0.5f, 1, 0, 0, 0, 1};  /* determinant 1, not a rotation */
        const float mirror[9] = {-1, 0, 0, 0, 1, 0, 0, 0, 1};
        const float scaled[9] = {2, 0, 0, 0, 2, 0, 0, 0, 2};
        const float zero[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
        LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, rgb, 24, shear, F),
                    IGLOO_ERROR_INVALID_ARGUMENT);
        LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, rgb, 24, mirror, F),
                    IGLOO_ERROR_INVALID_ARGUMENT);
        LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, rgb, 24, scaled, F),
                    IGLOO_ERROR_INVALID_ARGUMENT);
        LIGHT_FAILS(igloo_lighting_set_environment_map(l, 4, 2, rgb, 24, zero, F),
                    IGLOO_ERROR_INVALID_ARGUMENT);
    }
#undef LIGHT_FAILS

    /* None of the failures changed the lighting. */
    lighting_signature(l, after);
    CHECK(memcmp(before, after, sizeof before) == 0);

    /* Valid extremes: zero intensity and black colours, the largest sizes, a 1 x 1 map. */
    EXPECT(igloo_lighting_add_rect(l, o3, hu, hv, down, white, 0.0f), IGLOO_OK);
    EXPECT(igloo_lighting_add_sphere(l, vec3(0, 0, 5e8f), 1e9f, vec3(0, 0, 0), 1.0f), IGLOO_OK);
    EXPECT(igloo_lighting_add_disk(l, o3, z, 1e9f, white, 0.0f), IGLOO_OK);
    EXPECT(igloo_lighting_add_distant(l, down, vec3(0, 0, 0), 0.0f), IGLOO_OK);
    CHECK(igloo_lighting_light_count(l) == count + 4);
    EXPECT(igloo_lighting_set_environment_map(l, 1, 1, rgb, 3, NULL, 1), IGLOO_OK);
    EXPECT(igloo_lighting_set_environment_map(l, 4, 2, rgb, 24, rot, IGLOO_MAX_FACES), IGLOO_OK);
    EXPECT(igloo_lighting_set_constant(l, vec3(0, 0, 0)), IGLOO_OK);
    igloo_lighting_free(l);

    /* IGLOO_MAX_LIGHTS lights fit; one more is refused, of either kind. */
    EXPECT(igloo_lighting_new(&many), IGLOO_OK);
    {
        int bad = 0;
        for (i = 0; i < IGLOO_MAX_LIGHTS; i++) {
            bad += igloo_lighting_add_distant(many, z, white, 1.0f) != IGLOO_OK;
        }
        CHECK(bad == 0);
    }
    CHECK(igloo_lighting_light_count(many) == IGLOO_MAX_LIGHTS);
    EXPECT(igloo_lighting_add_distant(many, z, white, 1.0f), IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_lighting_add_sphere(many, o3, 1.0f, white, 1.0f), IGLOO_ERROR_INVALID_ARGUMENT);
    CHECK(igloo_lighting_light_count(many) == IGLOO_MAX_LIGHTS);
    igloo_lighting_free(many);
}

static void test_shade_errors(void) {
    IglooLighting *l = constant_lighting(1.0f);
    IglooMaterial m = material(IGLOO_MATERIAL_KAJIYA_KAY), bad;
    IglooVisibilityOptions so = strand_options(), o;
    const IglooVec3 p = vec3(0, 0, 0), t = vec3(1, 0, 0), view = vec3(0, 1, 0);
    float vis[2 * F];
    size_t i;
    int b, c;
    for (i = 0; i < 2 * F; i++) vis[i] = 0.75f;

#define SHADE_FAILS(call, want)                                                                 \
    do {                                                                                        \
        fill_rgb();                                                                             \
        EXPECT(call, want);                                                                     \
        CHECK(rgb_untouched());                                                                 \
    } while (0)

    /* The call that the failures below vary: it succeeds. */
    fill_rgb();
    EXPECT(igloo_shade(layout64, l, p, t, &so, vis, 2 * F, &m, view, &out_rgb), IGLOO_OK);
    CHECK(close_to(out_rgb.x, 0.75, 1e-3) && out_rgb.x == out_rgb.y && out_rgb.y == out_rgb.z);

    /* NULL pointers. */
    SHADE_FAILS(igloo_shade(NULL, l, p, t, &so, vis, 2 * F, &m, view, &out_rgb),
                IGLOO_ERROR_NULL_POINTER);
    CHECK(strstr(igloo_last_error_message(), "layout") != NULL);
    SHADE_FAILS(igloo_shade(layout64, NULL, p, t, &so, vis, 2 * F, &m, view, &out_rgb),
                IGLOO_ERROR_NULL_POINTER);
    CHECK(strstr(igloo_last_error_message(), "lighting") != NULL);
    SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, NULL, 2 * F, &m, view, &out_rgb),
                IGLOO_ERROR_NULL_POINTER);
    CHECK(strstr(igloo_last_error_message(), "visibility") != NULL);
    SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, vis, 2 * F, NULL, view, &out_rgb),
                IGLOO_ERROR_NULL_POINTER);
    CHECK(strstr(igloo_last_error_message(), "material") != NULL);
    EXPECT(igloo_shade(layout64, l, p, t, &so, vis, 2 * F, &m, view, NULL),
           IGLOO_ERROR_NULL_POINTER);
    CHECK(strstr(igloo_last_error_message(), "out_radiance") != NULL);
    /* NULL options are the defaults: a surface point, F values. */
    fill_rgb();
    EXPECT(igloo_shade(layout64, l, p, t, NULL, vis, F, &m, view, &out_rgb), IGLOO_OK);
    CHECK(!rgb_untouched());

    /* Counts: 0, SIZE_MAX, and every length but the point's face count. */
    SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, NULL, 0, &m, view, &out_rgb),
                IGLOO_ERROR_INVALID_ARGUMENT);
    SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, vis, 0, &m, view, &out_rgb),
                IGLOO_ERROR_INVALID_ARGUMENT);
    SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, vis, SIZE_MAX, &m, view, &out_rgb),
                IGLOO_ERROR_INVALID_ARGUMENT);
    SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, NULL, SIZE_MAX, &m, view, &out_rgb),
                IGLOO_ERROR_INVALID_ARGUMENT);
    SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, vis, 2 * F - 1, &m, view, &out_rgb),
                IGLOO_ERROR_INVALID_ARGUMENT);
    SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, vis, F, &m, view, &out_rgb),
                IGLOO_ERROR_INVALID_ARGUMENT); /* a strand point has two hemispheres */
    CHECK(strstr(igloo_last_error_message(), "128") != NULL);
    SHADE_FAILS(igloo_shade(layout64, l, p, t, NULL, vis, 2 * F, &m, view, &out_rgb),
                IGLOO_ERROR_INVALID_ARGUMENT); /* a surface point has one */
    CHECK(strstr(igloo_last_error_message(), "IGLOO_STRAND_POINT") != NULL);

    /* NaN and infinities in every float input: point, axis, view, visibility, material,
     * options. */
    for (b = 0; b < 3; b++) {
        const float x = bad_floats[b];
        for (c = 0; c < 3; c++) {
            IglooVec3 bp = p, bt = t, bv = view;
            *(c == 0 ? &bp.x : c == 1 ? &bp.y : &bp.z) = x;
            *(c == 0 ? &bt.x : c == 1 ? &bt.y : &bt.z) = x;
            *(c == 0 ? &bv.x : c == 1 ? &bv.y : &bv.z) = x;
            SHADE_FAILS(igloo_shade(layout64, l, bp, t, &so, vis, 2 * F, &m, view, &out_rgb),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            SHADE_FAILS(igloo_shade(layout64, l, p, bt, &so, vis, 2 * F, &m, view, &out_rgb),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, vis, 2 * F, &m, bv, &out_rgb),
                        IGLOO_ERROR_INVALID_ARGUMENT);
        }
        for (c = 0; c < 3; c++) {
            float bvis[2 * F];
            memcpy(bvis, vis, sizeof bvis);
            bvis[c == 0 ? 0 : c == 1 ? F : 2 * F - 1] = x;
            SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, bvis, 2 * F, &m, view, &out_rgb),
                        IGLOO_ERROR_INVALID_ARGUMENT);
        }
        for (c = 0; c < 11; c++) {
            float *fields[11];
            uint32_t kind;
            bad = m;
            fields[0] = &bad.color.x;
            fields[1] = &bad.color.y;
            fields[2] = &bad.color.z;
            fields[3] = &bad.specular.x;
            fields[4] = &bad.specular.y;
            fields[5] = &bad.specular.z;
            fields[6] = &bad.exponent;
            fields[7] = &bad.beta_m;
            fields[8] = &bad.beta_n;
            fields[9] = &bad.alpha;
            fields[10] = &bad.eta;
            *fields[c] = x;
            /* Checked whatever the kind, used or not. */
            for (kind = IGLOO_MATERIAL_LAMBERT; kind <= IGLOO_MATERIAL_FIBER; kind++) {
                bad.kind = kind;
                SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, vis, 2 * F, &bad, view,
                                        &out_rgb),
                            IGLOO_ERROR_INVALID_ARGUMENT);
            }
        }
        for (c = 0; c < OPTION_FLOATS; c++) {
            o = options_with(c, x);
            o.flags = IGLOO_STRAND_POINT;
            if (c == 3 && b == 1) {
                continue; /* max_distance = +INFINITY is valid */
            }
            SHADE_FAILS(igloo_shade(layout64, l, p, t, &o, vis, 2 * F, &m, view, &out_rgb),
                        IGLOO_ERROR_INVALID_ARGUMENT);
        }
    }

    /* Finite values out of range. */
    SHADE_FAILS(igloo_shade(layout64, l, p, vec3(0, 0, 0), &so, vis, 2 * F, &m, view, &out_rgb),
                IGLOO_ERROR_INVALID_ARGUMENT);
    SHADE_FAILS(igloo_shade(layout64, l, p, vec3(2, 0, 0), &so, vis, 2 * F, &m, view, &out_rgb),
                IGLOO_ERROR_INVALID_ARGUMENT);
    SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, vis, 2 * F, &m, vec3(0, 0, 0), &out_rgb),
                IGLOO_ERROR_INVALID_ARGUMENT);
    SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, vis, 2 * F, &m, vec3(0, 1.01f, 0), &out_rgb),
                IGLOO_ERROR_INVALID_ARGUMENT);
    CHECK(strstr(igloo_last_error_message(), "view") != NULL);
    {
        const float bad_vis[4] = {-0.01f, 1.01f, -1e30f, 1e30f};
        for (i = 0; i < 4; i++) {
            float bvis[2 * F];
            memcpy(bvis, vis, sizeof bvis);
            bvis[F + 3] = bad_vis[i];
            SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, bvis, 2 * F, &m, view, &out_rgb),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            CHECK(strstr(igloo_last_error_message(), "visibility[67]") != NULL);
        }
    }
    {
        /* field, value: each out of its documented range. */
        const float ranges[14][2] = {
            {0, -0.1f}, {3, -1.0f},  {6, -1.0f},  {6, 10001.0f}, {7, 0.0f},   {7, 1.01f},
            {8, -0.3f}, {8, 2.0f},   {9, 0.5f},   {9, -0.6f},    {10, 1.0f},  {10, 4.0f},
            {10, 0.5f}, {0, -1e30f},
        };
        for (i = 0; i < 14; i++) {
            float *fields[11];
            bad = m;
            fields[0] = &bad.color.x;
            fields[1] = &bad.color.y;
            fields[2] = &bad.color.z;
            fields[3] = &bad.specular.x;
            fields[4] = &bad.specular.y;
            fields[5] = &bad.specular.z;
            fields[6] = &bad.exponent;
            fields[7] = &bad.beta_m;
            fields[8] = &bad.beta_n;
            fields[9] = &bad.alpha;
            fields[10] = &bad.eta;
            *fields[(int)ranges[i][0]] = ranges[i][1];
            SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, vis, 2 * F, &bad, view, &out_rgb),
                        IGLOO_ERROR_INVALID_ARGUMENT);
            CHECK(strstr(igloo_last_error_message(), "material->") != NULL);
        }
        /* multiple_scattering is 0 or 1. */
        bad = material(IGLOO_MATERIAL_FIBER);
        bad.multiple_scattering = 2;
        SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, vis, 2 * F, &bad, view, &out_rgb),
                    IGLOO_ERROR_INVALID_ARGUMENT);
        CHECK(strstr(igloo_last_error_message(), "material->multiple_scattering") != NULL);
        /* A fiber's colour is a reflectance, at most 1; other kinds' colours are not bounded. */
        bad = material(IGLOO_MATERIAL_FIBER);
        bad.color.y = 1.5f;
        SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, vis, 2 * F, &bad, view, &out_rgb),
                    IGLOO_ERROR_INVALID_ARGUMENT);
        bad.kind = IGLOO_MATERIAL_KAJIYA_KAY;
        fill_rgb();
        EXPECT(igloo_shade(layout64, l, p, t, &so, vis, 2 * F, &bad, view, &out_rgb), IGLOO_OK);
        CHECK(out_rgb.y > out_rgb.x);
    }
    /* The material's size and kind. */
    {
        const uint32_t sizes[5] = {0, 4, sizeof(IglooMaterial) - 2, sizeof(IglooMaterial) + 4,
                                   UINT32_MAX};
        const uint32_t kinds[3] = {0, 4, UINT32_MAX};
        for (i = 0; i < 5; i++) {
            bad = m;
            bad.size = sizes[i];
            SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, vis, 2 * F, &bad, view, &out_rgb),
                        IGLOO_ERROR_INVALID_ARGUMENT);
        }
        for (i = 0; i < 3; i++) {
            bad = m;
            bad.kind = kinds[i];
            SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, vis, 2 * F, &bad, view, &out_rgb),
                        IGLOO_ERROR_INVALID_ARGUMENT);
        }
    }
    /* The options' size and flags. */
    o = so;
    o.size = 0;
    SHADE_FAILS(igloo_shade(layout64, l, p, t, &o, vis, 2 * F, &m, view, &out_rgb),
                IGLOO_ERROR_INVALID_ARGUMENT);
    o = so;
    o.flags |= 1u << 20;
    SHADE_FAILS(igloo_shade(layout64, l, p, t, &o, vis, 2 * F, &m, view, &out_rgb),
                IGLOO_ERROR_INVALID_ARGUMENT);

    /* A result that overflows is an error, not an infinity. */
    {
        IglooLighting *hot = constant_lighting(3e38f);
        bad = material(IGLOO_MATERIAL_LAMBERT);
        bad.color = vec3(1e30f, 1e30f, 1e30f);
        SHADE_FAILS(igloo_shade(layout64, hot, p, vec3(0, 0, 1), NULL, vis, F, &bad, view,
                                &out_rgb),
                    IGLOO_ERROR_INVALID_ARGUMENT);
        CHECK(strstr(igloo_last_error_message(), "finite") != NULL);
        igloo_lighting_free(hot);
    }

    /* A failure leaves a message; the next success clears it. */
    SHADE_FAILS(igloo_shade(layout64, l, p, t, &so, vis, 3, &m, view, &out_rgb),
                IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_shade(layout64, l, p, t, &so, vis, 2 * F, &m, view, &out_rgb), IGLOO_OK);
    CHECK(igloo_last_error_message()[0] == '\0');
#undef SHADE_FAILS
    igloo_lighting_free(l);
}

/* What hair passes on forward to surfaces: igloo_fiber_albedos gives a brown fiber's shares
 * (more red than blue, less than all), igloo_lighting_set_hair_forward checks its value, and
 * a surface point under half-covered faces then receives 0.5^(1 - forward) of the open sky's
 * light instead of half; strand points are not changed. */
static void test_hair_forward(void) {
    IglooLighting *one = constant_lighting(1.0f), *lit = constant_lighting(1.0f);
    IglooMaterial brown = material(IGLOO_MATERIAL_FIBER), lam = material(IGLOO_MATERIAL_LAMBERT);
    IglooVisibilityOptions so = strand_options();
    IglooVec3 forward = vec3(NAN, NAN, NAN), backward = vec3(NAN, NAN, NAN), out;
    float full, half;
    brown.color = vec3(0.3f, 0.15f, 0.05f);
    EXPECT(igloo_fiber_albedos(&brown, &forward, &backward), IGLOO_OK);
    CHECK(forward.x > forward.z && forward.z > 0.0f && forward.x + backward.x < 1.0f);
    CHECK(backward.x > 0.0f && backward.z > 0.0f);
    EXPECT(igloo_fiber_albedos(&brown, NULL, NULL), IGLOO_OK);
    EXPECT(igloo_fiber_albedos(NULL, &forward, NULL), IGLOO_ERROR_NULL_POINTER);
    out = vec3(7, 7, 7);
    EXPECT(igloo_fiber_albedos(&lam, &out, NULL), IGLOO_ERROR_INVALID_ARGUMENT);
    CHECK(out.x == 7.0f && strstr(igloo_last_error_message(), "kind") != NULL);

    EXPECT(igloo_lighting_set_hair_forward(NULL, forward), IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_lighting_set_hair_forward(lit, vec3(1.5f, 0, 0)), IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_lighting_set_hair_forward(lit, vec3(NAN, 0, 0)), IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_lighting_set_hair_forward(lit, vec3(-0.1f, 0, 0)), IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_lighting_set_hair_forward(lit, forward), IGLOO_OK);

    full = shade_simple(layout64, one, IGLOO_MATERIAL_LAMBERT, 0, all_visible);
    CHECK(close_to(shade_simple(layout64, lit, IGLOO_MATERIAL_LAMBERT, 0, all_visible), full,
                   1e-6));
    CHECK(close_to(shade_simple(layout64, one, IGLOO_MATERIAL_LAMBERT, 0, half_visible),
                   0.5 * full, 1e-6));
    half = shade_simple(layout64, lit, IGLOO_MATERIAL_LAMBERT, 0, half_visible);
    CHECK(close_to(half, pow(0.5, 1.0 - forward.x) * full, 1e-4));
    /* Strand points: the same with and without. */
    EXPECT(igloo_shade(layout64, one, vec3(0, 0, 0), vec3(1, 0, 0), &so, half_visible,
                       2 * igloo_layout_face_count(layout64), &brown, vec3(0, 1, 0), &out),
           IGLOO_OK);
    full = out.x;
    EXPECT(igloo_shade(layout64, lit, vec3(0, 0, 0), vec3(1, 0, 0), &so, half_visible,
                       2 * igloo_layout_face_count(layout64), &brown, vec3(0, 1, 0), &out),
           IGLOO_OK);
    CHECK(out.x == full);
    igloo_lighting_free(one);
    igloo_lighting_free(lit);
}

/* The point form factor of an a x b rectangle in a parallel plane at distance c, with the
 * point below one corner: (1/pi) times the cosine-weighted solid angle. */
static double corner_form_factor(double a, double b, double c) {
    double x = a / c, y = b / c, sx = sqrt(1.0 + x * x), sy = sqrt(1.0 + y * y);
    return (x / sx * atan(y / sx) + y / sy * atan(x / sy)) / (2.0 * 3.14159265358979);
}

static void test_shade_values(void) {
    IglooLayout *l256 = NULL;
    IglooLighting *one = constant_lighting(1.0f), *l = NULL;
    IglooMaterial lam = material(IGLOO_MATERIAL_LAMBERT);
    IglooVisibilityOptions so = strand_options();
    const IglooVec3 origin = vec3(0, 0, 0), z = vec3(0, 0, 1), down = vec3(0, 0, -1);
    float full, half;
    size_t i;
    EXPECT(igloo_layout_new(256, 0, &l256), IGLOO_OK);

    /* Constant radiance 1, white Lambert, nothing in the way: 1 (ambient occlusion). */
    CHECK(close_to(shade_simple(layout64, one, IGLOO_MATERIAL_LAMBERT, 0, all_visible), 1.0,
                   1e-3));
    CHECK(close_to(shade_simple(l256, one, IGLOO_MATERIAL_LAMBERT, 0, all_visible), 1.0, 1e-3));
    /* White Kajiya-Kay diffuse at a strand point: 1 too. */
    CHECK(close_to(shade_simple(layout64, one, IGLOO_MATERIAL_KAJIYA_KAY, 1, all_visible), 1.0,
                   1e-3));
    CHECK(close_to(shade_simple(l256, one, IGLOO_MATERIAL_KAJIYA_KAY, 1, all_visible), 1.0,
                   1e-3));
    /* The default (nearly white) fiber conserves energy: about 1. */
    CHECK(close_to(shade_simple(l256, one, IGLOO_MATERIAL_FIBER, 1, all_visible), 1.0, 0.05));
    /* Half visibility halves the result, exactly, for every material that scatters once;
     * a fiber with the light between fibers gets more than half (the half-covered faces pass
     * on what the hair scatters forward, and the hair scatters some back), never more than
     * with nothing in the way. */
    {
        uint32_t kind;
        for (kind = IGLOO_MATERIAL_LAMBERT; kind <= IGLOO_MATERIAL_FIBER; kind++) {
            int strand = kind != IGLOO_MATERIAL_LAMBERT;
            full = shade_simple(l256, one, kind, strand, all_visible);
            half = shade_simple(l256, one, kind, strand, half_visible);
            if (kind == IGLOO_MATERIAL_FIBER) {
                CHECK(full > 0.5f && half > 0.5f * full && half <= full);
            } else {
                CHECK(full > 0.5f && half == 0.5f * full);
            }
        }
    }

    /* A unit square light at height 1 above a white Lambert point, facing it, radiance 2:
     * the outgoing radiance is 2 times the form factor (four corner rectangles 0.5 x 0.5). */
    EXPECT(igloo_lighting_new(&l), IGLOO_OK);
    EXPECT(igloo_lighting_add_rect(l, vec3(0, 0, 1), vec3(0.5f, 0, 0), vec3(0, 0.5f, 0), down,
                                   vec3(1, 1, 1), 2.0f),
           IGLOO_OK);
    {
        const double want = 2.0 * 4.0 * corner_form_factor(0.5, 0.5, 1.0);
        float got64 = shade_simple(layout64, l, IGLOO_MATERIAL_LAMBERT, 0, all_visible);
        float got256 = shade_simple(l256, l, IGLOO_MATERIAL_LAMBERT, 0, all_visible);
        CHECK(close_to(got256, want, 5e-3));
        CHECK(close_to(got64, want, 2e-2));
        printf("rect light over a Lambert point: %.5f (F=64), %.5f (F=256), analytic %.5f\n",
               got64, got256, want);
        /* Half visibility halves it. */
        half = shade_simple(l256, l, IGLOO_MATERIAL_LAMBERT, 0, half_visible);
        CHECK(half == 0.5f * got256);
    }
    /* Off-centre: the point below a corner of a 2 x 1 rectangle at height 0.5, its colour and
     * intensity multiplied. */
    igloo_lighting_free(l);
    EXPECT(igloo_lighting_new(&l), IGLOO_OK);
    EXPECT(igloo_lighting_add_rect(l, vec3(1.0f, 0.5f, 0.5f), vec3(1.0f, 0, 0), vec3(0, 0.5f, 0),
                                   down, vec3(0.5f, 1.0f, 0.25f), 4.0f),
           IGLOO_OK);
    {
        const double ff = corner_form_factor(2.0, 1.0, 0.5);
        IglooVec3 rgb;
        EXPECT(igloo_shade(l256, l, origin, z, NULL, all_visible, 256, &lam, z, &rgb), IGLOO_OK);
        CHECK(close_to(rgb.x, 2.0 * ff, 1e-2) && close_to(rgb.y, 4.0 * ff, 1e-2) &&
              close_to(rgb.z, 1.0 * ff, 1e-2));
        /* Behind the light (above its plane), and facing away from it: nothing. */
        EXPECT(igloo_shade(l256, l, vec3(0, 0, 1), z, NULL, all_visible, 256, &lam, z, &rgb),
               IGLOO_OK);
        CHECK(rgb.x == 0.0f && rgb.y == 0.0f && rgb.z == 0.0f);
        EXPECT(igloo_shade(l256, l, origin, down, NULL, all_visible, 256, &lam, down, &rgb),
               IGLOO_OK);
        CHECK(rgb.x == 0.0f && rgb.y == 0.0f && rgb.z == 0.0f);
    }
    igloo_lighting_free(l);

    /* A sphere light of radius r at distance d straight above: radiance L sin^2(asin(r/d)). A
     * disk of radius R at height h facing the point: L R^2 / (h^2 + R^2) (a 12-gon of the
     * disk's area stands in for it: within 1%). */
    EXPECT(igloo_lighting_new(&l), IGLOO_OK);
    EXPECT(igloo_lighting_add_sphere(l, vec3(0, 0, 3), 1.0f, vec3(1, 1, 1), 3.0f), IGLOO_OK);
    CHECK(close_to(shade_simple(l256, l, IGLOO_MATERIAL_LAMBERT, 0, all_visible),
                   3.0 / 9.0, 5e-3));
    igloo_lighting_free(l);
    EXPECT(igloo_lighting_new(&l), IGLOO_OK);
    EXPECT(igloo_lighting_add_disk(l, vec3(0, 0, 2), down, 1.0f, vec3(1, 1, 1), 5.0f), IGLOO_OK);
    CHECK(close_to(shade_simple(l256, l, IGLOO_MATERIAL_LAMBERT, 0, all_visible), 5.0 / 5.0,
                   1e-2));
    /* A disk facing away lights nothing. */
    EXPECT(igloo_lighting_add_disk(l, vec3(0, 0, 2), z, 1.0f, vec3(1, 1, 1), 100.0f), IGLOO_OK);
    CHECK(close_to(shade_simple(l256, l, IGLOO_MATERIAL_LAMBERT, 0, all_visible), 1.0, 1e-2));
    igloo_lighting_free(l);

    /* A sun straight above: Lambert gives E / pi, less a little for the face's spread. Below
     * the horizon it gives nothing; a strand point sees it from both sides. */
    EXPECT(igloo_lighting_new(&l), IGLOO_OK);
    EXPECT(igloo_lighting_add_distant(l, z, vec3(1, 1, 1), 3.14159265f), IGLOO_OK);
    CHECK(close_to(shade_simple(l256, l, IGLOO_MATERIAL_LAMBERT, 0, all_visible), 1.0, 1e-2));
    igloo_lighting_free(l);
    EXPECT(igloo_lighting_new(&l), IGLOO_OK);
    EXPECT(igloo_lighting_add_distant(l, down, vec3(1, 1, 1), 1.0f), IGLOO_OK);
    CHECK(shade_simple(l256, l, IGLOO_MATERIAL_LAMBERT, 0, all_visible) == 0.0f);
    CHECK(shade_simple(l256, l, IGLOO_MATERIAL_KAJIYA_KAY, 1, all_visible) > 0.0f);
    igloo_lighting_free(l);

    /* A sky of top 3 and bottom 1 around the normal: Lambert gives 2 + (2/3) * 1. */
    EXPECT(igloo_lighting_new(&l), IGLOO_OK);
    EXPECT(igloo_lighting_set_sky(l, vec3(3, 3, 3), vec3(1, 1, 1), z), IGLOO_OK);
    CHECK(close_to(shade_simple(l256, l, IGLOO_MATERIAL_LAMBERT, 0, all_visible), 8.0 / 3.0,
                   1e-2));
    /* ... and a white Kajiya-Kay strand across it sees the mean, 2, from every side. */
    CHECK(close_to(shade_simple(l256, l, IGLOO_MATERIAL_KAJIYA_KAY, 1, all_visible), 2.0, 1e-2));
    igloo_lighting_free(l);

    /* Environment maps: a constant map is the constant environment; a map bright in its top
     * half lights a point facing map +Y (world +Y with NULL to_world, world +Z with the Z-up
     * rotation); a bright column at u = 0.25 lights a point facing +X. */
    {
        enum { W = 64, H = 32 };
        static float map[W * H * 3];
        const float z_up[9] = {1, 0, 0, 0, 0, 1, 0, -1, 0};
        IglooVec3 rgb_up, rgb_down;
        int x, y, k;
        for (i = 0; i < W * H * 3; i++) map[i] = 0.5f;
        EXPECT(igloo_lighting_new(&l), IGLOO_OK);
        EXPECT(igloo_lighting_set_environment_map(l, W, H, map, W * H * 3, NULL, 256), IGLOO_OK);
        CHECK(close_to(shade_simple(l256, l, IGLOO_MATERIAL_LAMBERT, 0, all_visible), 0.5,
                       5e-3));
        CHECK(close_to(shade_simple(l256, l, IGLOO_MATERIAL_KAJIYA_KAY, 1, all_visible), 0.5,
                       5e-3));
        for (y = 0; y < H; y++)
            for (x = 0; x < W; x++)
                for (k = 0; k < 3; k++) map[3 * (y * W + x) + k] = y < H / 2 ? 2.0f : 0.0f;
        EXPECT(igloo_lighting_set_environment_map(l, W, H, map, W * H * 3, NULL, 256), IGLOO_OK);
        EXPECT(igloo_shade(l256, l, origin, vec3(0, 1, 0), NULL, all_visible, 256, &lam,
                           vec3(0, 1, 0), &rgb_up),
               IGLOO_OK);
        EXPECT(igloo_shade(l256, l, origin, vec3(0, -1, 0), NULL, all_visible, 256, &lam,
                           vec3(0, -1, 0), &rgb_down),
               IGLOO_OK);
        CHECK(close_to(rgb_up.x, 2.0, 0.02) && rgb_down.x < 0.02f);
        EXPECT(igloo_lighting_set_environment_map(l, W, H, map, W * H * 3, z_up, 256), IGLOO_OK);
        EXPECT(igloo_shade(l256, l, origin, z, NULL, all_visible, 256, &lam, z, &rgb_up),
               IGLOO_OK);
        EXPECT(igloo_shade(l256, l, origin, down, NULL, all_visible, 256, &lam, down, &rgb_down),
               IGLOO_OK);
        CHECK(close_to(rgb_up.x, 2.0, 0.02) && rgb_down.x < 0.02f);
        /* Longitude: +X at u = 0.25, -X at u = 0.75, +Z at u = 0.5. */
        for (y = 0; y < H; y++)
            for (x = 0; x < W; x++)
                for (k = 0; k < 3; k++)
                    map[3 * (y * W + x) + k] = (x >= W / 8 && x < 3 * W / 8) ? 1.0f : 0.0f;
        EXPECT(igloo_lighting_set_environment_map(l, W, H, map, W * H * 3, NULL, 256), IGLOO_OK);
        {
            const IglooVec3 axes[4] = {{1, 0, 0}, {-1, 0, 0}, {0, 0, 1}, {0, 0, -1}};
            float v[4];
            for (k = 0; k < 4; k++) {
                IglooVec3 rgb;
                EXPECT(igloo_shade(l256, l, origin, axes[k], NULL, all_visible, 256, &lam,
                                   axes[k], &rgb),
                       IGLOO_OK);
                v[k] = rgb.x;
            }
            CHECK(v[0] > 0.3f && v[1] < 0.01f && v[0] > 3.0f * v[2] && v[0] > 3.0f * v[3]);
            CHECK(fabsf(v[2] - v[3]) < 0.01f);
        }
        igloo_lighting_free(l);
    }

    /* A sun seen by the fiber: a highlight that moves with the eye (the faces keep directions);
     * Kajiya-Kay's specular adds to its diffuse. */
    EXPECT(igloo_lighting_new(&l), IGLOO_OK);
    EXPECT(igloo_lighting_add_distant(l, vec3(0, 0.6f, 0.8f), vec3(1, 1, 1), 1.0f), IGLOO_OK);
    {
        IglooMaterial fiber = material(IGLOO_MATERIAL_FIBER), kk = material(IGLOO_MATERIAL_KAJIYA_KAY);
        IglooVec3 a, b, c2;
        fiber.color = vec3(0.6f, 0.4f, 0.2f);
        EXPECT(igloo_shade(l256, l, origin, vec3(1, 0, 0), &so, all_visible, 512, &fiber,
                           vec3(0, 0.6f, 0.8f), &a),
               IGLOO_OK);
        EXPECT(igloo_shade(l256, l, origin, vec3(1, 0, 0), &so, all_visible, 512, &fiber,
                           vec3(0.8f, 0.6f, 0), &b),
               IGLOO_OK);
        CHECK(a.x > 0.0f && b.x > 0.0f && a.x != b.x);
        CHECK(a.x > a.y && a.y > a.z); /* the colour comes through */
        kk.color = vec3(0.3f, 0.2f, 0.1f);
        EXPECT(igloo_shade(l256, l, origin, vec3(1, 0, 0), &so, all_visible, 512, &kk,
                           vec3(0, 0.6f, 0.8f), &a),
               IGLOO_OK);
        kk.specular = vec3(0.5f, 0.5f, 0.5f);
        EXPECT(igloo_shade(l256, l, origin, vec3(1, 0, 0), &so, all_visible, 512, &kk,
                           vec3(0, 0.6f, 0.8f), &c2),
               IGLOO_OK);
        CHECK(c2.x > a.x && c2.z > a.z);
    }
    igloo_lighting_free(l);

    /* With real visibility: shading with the faces of igloo_scene_visibility at a strand point
     * of the tuft. Shadowed is darker than unshadowed; the frame must be the one the
     * visibility used (same point, axis and options), and a fixed frame is the same frame at
     * every point. */
    {
        const IglooVec3 a = tuft_points[1], c2 = tuft_points[2];
        IglooVec3 t = vec3(c2.x - a.x, c2.y - a.y, c2.z - a.z), lit, shadowed, again;
        float n = sqrtf(dot3(t, t)), vis[2 * F];
        IglooMaterial kk = material(IGLOO_MATERIAL_KAJIYA_KAY);
        t = vec3(t.x / n, t.y / n, t.z / n);
        EXPECT(igloo_scene_visibility(tuft_scene, layout64, a, t, 0, &so, vis, NULL, 2 * F),
               IGLOO_OK);
        EXPECT(igloo_shade(layout64, one, a, t, &so, all_visible, 2 * F, &kk, z, &lit), IGLOO_OK);
        EXPECT(igloo_shade(layout64, one, a, t, &so, vis, 2 * F, &kk, z, &shadowed), IGLOO_OK);
        EXPECT(igloo_shade(layout64, one, a, t, &so, vis, 2 * F, &kk, z, &again), IGLOO_OK);
        CHECK(shadowed.x < lit.x && shadowed.x > 0.0f);
        CHECK(memcmp(&shadowed, &again, sizeof again) == 0);
    }
    igloo_lighting_free(one);
    igloo_layout_free(l256);
}

/* ---- 16 threads shading with one layout and one lighting -------------------------------- */

#define SHADE_POINTS 12

typedef struct ShadeResults {
    IglooVec3 rgb[SHADE_POINTS][3]; /* Lambert surface, Kajiya-Kay and fiber strand points */
    int bad_status;
    int first; /* the point this thread starts from, so that threads go in different orders */
} ShadeResults;

static IglooLighting *shared_lighting;
static float shade_vis[SHADE_POINTS][2 * F];
static ShadeResults shade_reference;
static ShadeResults shade_per_thread[THREADS];

static void shade_compute(ShadeResults *r) {
    IglooMaterial m[3];
    IglooVisibilityOptions so = strand_options();
    int k, j;
    m[0] = material(IGLOO_MATERIAL_LAMBERT);
    m[1] = material(IGLOO_MATERIAL_KAJIYA_KAY);
    m[2] = material(IGLOO_MATERIAL_FIBER);
    m[0].color = vec3(0.8f, 0.6f, 0.5f);
    m[1].color = vec3(0.4f, 0.25f, 0.1f);
    m[1].specular = vec3(0.3f, 0.3f, 0.3f);
    m[2].color = vec3(0.5f, 0.3f, 0.15f);
    r->bad_status = 0;
    for (k = 0; k < SHADE_POINTS; k++) {
        int i = (k + r->first) % SHADE_POINTS;
        IglooVec3 p = point_at(i), t = vec3(0.6f, 0.0f, 0.8f), view = vec3(0.0f, -0.6f, 0.8f);
        /* Materials in changing orders, so that each thread's cache is in its own state. */
        for (j = 0; j < 3; j++) {
            int which = (j + i) % 3;
            r->bad_status +=
                igloo_shade(layout64, shared_lighting, p, which ? t : vec3(0, 0, 1),
                            which ? &so : NULL, shade_vis[i], which ? 2 * F : F, &m[which], view,
                            &r->rgb[i][which]) != IGLOO_OK;
        }
    }
}

static void *shade_worker(void *arg) {
    shade_compute((ShadeResults *)arg);
    return NULL;
}

static void test_shade_threads(void) {
    pthread_t threads[THREADS];
    int i, k, started = 0;
    enum { W = 32, H = 16 };
    static float map[W * H * 3];
    IglooVisibilityOptions so = strand_options();
    for (i = 0; i < W * H * 3; i++) map[i] = 0.2f + 0.01f * (float)(i % 37);
    map[3 * (3 * W + 20)] = 500.0f; /* a sun in the map */
    EXPECT(igloo_lighting_new(&shared_lighting), IGLOO_OK);
    EXPECT(igloo_lighting_set_environment_map(shared_lighting, W, H, map, W * H * 3, NULL, F),
           IGLOO_OK);
    EXPECT(igloo_lighting_add_rect(shared_lighting, vec3(0, 0, 1.5f), vec3(0.4f, 0, 0),
                                   vec3(0, 0.3f, 0), vec3(0, 0, -1), vec3(1, 0.9f, 0.8f), 5.0f),
           IGLOO_OK);
    EXPECT(igloo_lighting_add_sphere(shared_lighting, vec3(1, 1, 1), 0.2f, vec3(0.2f, 0.4f, 1),
                                     8.0f),
           IGLOO_OK);
    EXPECT(igloo_lighting_add_distant(shared_lighting, vec3(0, 0.6f, 0.8f), vec3(1, 1, 1), 2.0f),
           IGLOO_OK);
    for (i = 0; i < SHADE_POINTS; i++) {
        EXPECT(igloo_scene_visibility(tuft_scene, layout64, point_at(i), vec3(0.6f, 0.0f, 0.8f),
                                      IGLOO_NO_STRAND, &so, shade_vis[i], NULL, 2 * F),
               IGLOO_OK);
    }
    shade_compute(&shade_reference);
    CHECK(shade_reference.bad_status == 0);
    for (i = 0; i < THREADS; i++) {
        memset(&shade_per_thread[i], 0, sizeof shade_per_thread[i]);
        shade_per_thread[i].first = i;
        started += pthread_create(&threads[i], NULL, shade_worker, &shade_per_thread[i]) == 0;
    }
    CHECK(started == THREADS);
    for (i = 0; i < started; i++) {
        pthread_join(threads[i], NULL);
    }
    for (i = 0; i < THREADS; i++) {
        CHECK(shade_per_thread[i].bad_status == 0);
        CHECK(memcmp(shade_per_thread[i].rgb, shade_reference.rgb, sizeof shade_reference.rgb) ==
              0);
    }
    /* Not trivially equal: the points differ. */
    {
        int differ = 0;
        for (k = 1; k < SHADE_POINTS; k++) {
            differ += shade_reference.rgb[k][1].x != shade_reference.rgb[0][1].x;
        }
        CHECK(differ > 0 && shade_reference.rgb[0][2].x > 0.0f);
    }
    igloo_lighting_free(shared_lighting);
}


/* ---- the cache ---- */

static IglooCache *new_cache(const IglooScene *scene, const IglooLighting *l, uint32_t bins,
                             uint64_t max_bytes) {
    IglooCacheOptions co;
    IglooCache *c = NULL;
    igloo_cache_options_default(&co);
    co.azimuth_bins = bins;
    co.max_bytes = max_bytes;
    EXPECT(igloo_cache_new(scene, layout64, l, NULL, &co, &c), IGLOO_OK);
    return c;
}

static int close_rel(IglooVec3 a, IglooVec3 b, float rel) {
    float m = fmaxf(fmaxf(fabsf(b.x), fabsf(b.y)), fmaxf(fabsf(b.z), 1e-3f));
    return fabsf(a.x - b.x) <= rel * m && fabsf(a.y - b.y) <= rel * m &&
           fabsf(a.z - b.z) <= rel * m;
}

#define CACHE_SAMPLES 64
#define LATTICE_STRANDS 9
#define CACHE_THREADS 16
static IglooCache *shared_cache;
static IglooVec3 cache_reference[CACHE_SAMPLES];
static const IglooVec3 ground_tri[3] = {{-1, -1, 0}, {1, -1, 0}, {0, 1, 0}};

/* Sample i: a strand sample for even i, a surface sample under the tuft for odd i. */
static IglooStatus cache_sample(const IglooCache *c, int i, IglooVec3 *out) {
    static const IglooVec3 view = {0, 0.6f, 0.8f};
    if (i % 2 == 0) {
        IglooMaterial m = material(IGLOO_MATERIAL_FIBER);
        return igloo_cache_shade_strand(c, (uint32_t)(i * 37) % TUFT_SEGMENTS,
                                        unit_float((uint32_t)i, 9), 0.02f, &m, view, out);
    }
    return igloo_cache_irradiance(c, 7, ground_tri,
                                  vec3(0.3f * unit_float((uint32_t)i, 10) - 0.15f,
                                       0.3f * unit_float((uint32_t)i, 11) - 0.15f, 0.0f),
                                  vec3(0, 0, 1), 0.02f, out);
}

static void *cache_thread(void *arg) {
    int start = (int)(intptr_t)arg, k, bad = 0;
    for (k = 0; k < CACHE_SAMPLES; k++) {
        int i = (start + k * 5) % CACHE_SAMPLES;
        IglooVec3 v;
        if (cache_sample(shared_cache, i, &v) != IGLOO_OK ||
            memcmp(&v, &cache_reference[i], sizeof v) != 0)
            bad++;
    }
    return (void *)(intptr_t)bad;
}

static void test_cache(void) {
    static double sentinel_storage;
    IglooCache *const sentinel = (IglooCache *)(void *)&sentinel_storage;
    IglooLighting *l = constant_lighting(1.0f);
    IglooCacheOptions co;
    IglooCacheStats st;
    IglooVisibilityOptions o = strand_options(), so = strand_options(), dense;
    IglooMaterial fiber = material(IGLOO_MATERIAL_FIBER), lam = material(IGLOO_MATERIAL_LAMBERT);
    IglooCache *c = sentinel, *one = NULL;
    IglooScene *s = NULL;
    IglooStrands strands = tuft_strands();
    IglooVec3 v = vec3(SENTINEL, SENTINEL, SENTINEL), w;
    const IglooVec3 view = vec3(0, 0.6f, 0.8f), up = vec3(0, 0, 1);
    const IglooVec3 degenerate[3] = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
    pthread_t threads[CACHE_THREADS];
    float vis[2 * F];
    int i, started = 0;

    /* Defaults, and NULL. */
    memset(&co, 0xCD, sizeof co);
    igloo_cache_options_default(&co);
    CHECK(co.size == sizeof co && co.azimuth_bins == 8 && co.max_bytes == (uint64_t)1 << 30 &&
          co.refine == 2 && co.contrast == 0.2f && co.strand_contrast == 0.0f &&
          co.surface_face_factor == 4);
    igloo_cache_options_default(NULL);
    igloo_cache_free(NULL);

    /* igloo_cache_new refuses what it cannot use and leaves *out untouched. */
    EXPECT(igloo_cache_new(NULL, layout64, l, NULL, NULL, &c), IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_cache_new(tuft_scene, NULL, l, NULL, NULL, &c), IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_cache_new(tuft_scene, layout64, NULL, NULL, NULL, &c), IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_cache_new(tuft_scene, layout64, l, NULL, NULL, NULL), IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_cache_new(tuft_scene, layout64, l, &o, NULL, &c), IGLOO_ERROR_INVALID_ARGUMENT);
    igloo_visibility_options_default(&dense);
    dense.density_beyond = 0.1f;
    EXPECT(igloo_cache_new(tuft_scene, layout64, l, &dense, NULL, &c),
           IGLOO_ERROR_INVALID_ARGUMENT);
    {
        /* A size this library does not know: none, a part of the struct, a newer header's. */
        const uint32_t sizes[] = {0, 4, (uint32_t)offsetof(IglooCacheOptions, max_bytes),
                                  (uint32_t)sizeof co + 8};
        for (i = 0; i < (int)(sizeof sizes / sizeof sizes[0]); i++) {
            co.size = sizes[i];
            EXPECT(igloo_cache_new(tuft_scene, layout64, l, NULL, &co, &c),
                   IGLOO_ERROR_INVALID_ARGUMENT);
        }
        igloo_cache_options_default(&co);
        /* The older header's struct, which ends before surface_face_factor: its default. */
        co.size = (uint32_t)offsetof(IglooCacheOptions, surface_face_factor);
        co.surface_face_factor = 0;
        EXPECT(igloo_cache_new(tuft_scene, layout64, l, NULL, &co, &one), IGLOO_OK);
        igloo_cache_free(one);
        one = NULL;
        igloo_cache_options_default(&co);
    }
    {
        /* No surface faces, more than 16 times the layout's, more than a layout may have. */
        const uint32_t factors[] = {0, 17};
        IglooLayout *big = NULL;
        for (i = 0; i < 2; i++) {
            co.surface_face_factor = factors[i];
            EXPECT(igloo_cache_new(tuft_scene, layout64, l, NULL, &co, &c),
                   IGLOO_ERROR_INVALID_ARGUMENT);
        }
        EXPECT(igloo_layout_new(8192, 0, &big), IGLOO_OK);
        co.surface_face_factor = 16;
        EXPECT(igloo_cache_new(tuft_scene, big, l, NULL, &co, &c), IGLOO_ERROR_INVALID_ARGUMENT);
        igloo_layout_free(big);
        igloo_cache_options_default(&co);
    }
    co.azimuth_bins = 0;
    EXPECT(igloo_cache_new(tuft_scene, layout64, l, NULL, &co, &c), IGLOO_ERROR_INVALID_ARGUMENT);
    igloo_cache_options_default(&co);
    co.refine = 9;
    EXPECT(igloo_cache_new(tuft_scene, layout64, l, NULL, &co, &c), IGLOO_ERROR_INVALID_ARGUMENT);
    igloo_cache_options_default(&co);
    co.contrast = NAN;
    EXPECT(igloo_cache_new(tuft_scene, layout64, l, NULL, &co, &c), IGLOO_ERROR_INVALID_ARGUMENT);
    co.contrast = -0.5f;
    EXPECT(igloo_cache_new(tuft_scene, layout64, l, NULL, &co, &c), IGLOO_ERROR_INVALID_ARGUMENT);
    igloo_cache_options_default(&co);
    co.strand_contrast = NAN;
    EXPECT(igloo_cache_new(tuft_scene, layout64, l, NULL, &co, &c), IGLOO_ERROR_INVALID_ARGUMENT);
    co.strand_contrast = -1.0f;
    EXPECT(igloo_cache_new(tuft_scene, layout64, l, NULL, &co, &c), IGLOO_ERROR_INVALID_ARGUMENT);
    CHECK(c == sentinel);

    /* A sample on a record is the per-sample query: igloo_scene_visibility and igloo_shade at
     * that point. Along the strands a root is its strand's first record; on the lattice (here
     * of spacing 1/8, exact in binary) a root on a vertex is the vertex's nearest strand point.
     * Either way a sample at the root reads it. */
    {
        IglooVec3 points[LATTICE_STRANDS * 3];
        uint32_t counts[LATTICE_STRANDS];
        IglooStrands ls;
        IglooScene *grid = NULL;
        IglooCache *gc;
        memset(&ls, 0, sizeof ls);
        for (i = 0; i < LATTICE_STRANDS; i++) {
            IglooVec3 root = vec3(0.5f * (float)(i % 3) - 0.5f, 0.5f * (float)(i / 3) - 0.5f, 0.25f);
            points[3 * i] = root;
            points[3 * i + 1] = vec3(root.x + 0.125f * (float)(i % 2), root.y, root.z + 0.25f);
            points[3 * i + 2] = vec3(root.x, root.y + 0.125f, root.z + 0.5f);
            counts[i] = 3;
        }
        ls.points = points;
        ls.point_count = LATTICE_STRANDS * 3;
        ls.vertex_counts = counts;
        ls.strand_count = LATTICE_STRANDS;
        ls.width = 0.01f;
        ls.opacity = 0.6f;
        EXPECT(igloo_scene_new(&ls, NULL, 0, &grid), IGLOO_OK);
        /* Along the strands (the default) a root is its strand's first record; even strands
         * check that, odd ones the lattice (strand_contrast infinite). */
        for (i = 0; i < LATTICE_STRANDS; i++) {
            IglooCacheOptions go;
            igloo_cache_options_default(&go);
            go.azimuth_bins = 1u << 16;
            if (i % 2)
                go.strand_contrast = INFINITY;
            gc = NULL;
            EXPECT(igloo_cache_new(grid, layout64, l, NULL, &go, &gc), IGLOO_OK);
            const IglooVec3 *g = &points[3 * i];
            IglooVec3 d = vec3(g[1].x - g[0].x, g[1].y - g[0].y, g[1].z - g[0].z);
            float len = sqrtf(dot3(d, d));
            d = vec3(d.x / len, d.y / len, d.z / len);
            EXPECT(igloo_scene_visibility(grid, layout64, g[0], d, (uint32_t)i, &so, vis, NULL,
                                          2 * F),
                   IGLOO_OK);
            EXPECT(igloo_shade(layout64, l, g[0], d, &so, vis, 2 * F, &fiber, view, &w),
                   IGLOO_OK);
            EXPECT(igloo_cache_shade_strand(gc, (uint32_t)(2 * i), 0.0f, 0.125f, &fiber, view, &v),
                   IGLOO_OK);
            CHECK(close_rel(v, w, 1e-3f)); /* the records keep light in half precision */
            /* The same record's bins, for a host's own BSDF: their light sums to the faces'
             * (a face of layout64 is 2 pi / 64 sr; the lighting is a white 1). */
            {
                IglooLightBin bins[2 * F];
                size_t n = 0, k;
                double sum = 0.0, want = 0.0;
                EXPECT(igloo_cache_strand_light_len(gc, &n), IGLOO_OK);
                CHECK(n > 0 && n <= 2 * F);
                EXPECT(igloo_cache_strand_light(gc, (uint32_t)(2 * i), 0.0f, 0.125f, bins, n),
                       IGLOO_OK);
                for (k = 0; k < n; k++) {
                    CHECK(bins[k].solid_angle > 0.0f && bins[k].radiance.x >= 0.0f);
                    sum += bins[k].radiance.x * bins[k].solid_angle;
                }
                for (k = 0; k < 2 * F; k++)
                    want += vis[k] * (2.0 * 3.14159265358979 / F);
                CHECK(fabs(sum - want) <= 1e-3 * want);
                if (i == 0) {
                    EXPECT(igloo_cache_strand_light_len(NULL, &n), IGLOO_ERROR_NULL_POINTER);
                    EXPECT(igloo_cache_strand_light_len(gc, NULL), IGLOO_ERROR_NULL_POINTER);
                    EXPECT(igloo_cache_strand_light(NULL, 0, 0.0f, 0.125f, bins, n),
                           IGLOO_ERROR_NULL_POINTER);
                    EXPECT(igloo_cache_strand_light(gc, 0, 0.0f, 0.125f, NULL, n),
                           IGLOO_ERROR_NULL_POINTER);
                    EXPECT(igloo_cache_strand_light(gc, 0, 0.0f, 0.125f, bins, n - 1),
                           IGLOO_ERROR_BUFFER_TOO_SMALL);
                    EXPECT(igloo_cache_strand_light(gc, 0, 0.0f, 0.125f, NULL, 0),
                           IGLOO_ERROR_BUFFER_TOO_SMALL);
                    EXPECT(igloo_cache_strand_light(gc, 2 * LATTICE_STRANDS, 0.0f, 0.125f, bins,
                                                    n),
                           IGLOO_ERROR_INVALID_ARGUMENT);
                    EXPECT(igloo_cache_strand_light(gc, 0, NAN, 0.125f, bins, n),
                           IGLOO_ERROR_INVALID_ARGUMENT);
                    EXPECT(igloo_cache_strand_light(gc, 0, 0.0f, -1.0f, bins, n),
                           IGLOO_ERROR_INVALID_ARGUMENT);
                }
            }
            igloo_cache_free(gc);
        }
        igloo_scene_free(grid);
    }
    /* A surface record is the per-sample query at its point, on an igloo of surface_face_factor
     * times the layout's faces. */
    for (i = 1; i <= 4; i *= 4) {
        IglooVisibilityOptions surface;
        IglooVec3 p = ground_tri[0];
        IglooLayout *fine = NULL;
        IglooCache *sc = NULL;
        float fine_vis[4 * F];
        igloo_cache_options_default(&co);
        co.surface_face_factor = (uint32_t)i;
        EXPECT(igloo_cache_new(tuft_scene, layout64, l, NULL, &co, &sc), IGLOO_OK);
        EXPECT(igloo_layout_new(F * (uint32_t)i, 0, &fine), IGLOO_OK);
        igloo_visibility_options_default(&surface);
        p.z += 1e-4f * (1.0f + sqrtf(dot3(p, p)));
        EXPECT(igloo_scene_visibility(tuft_scene, fine, p, up, IGLOO_NO_STRAND, &surface,
                                      fine_vis, NULL, F * (size_t)i),
               IGLOO_OK);
        EXPECT(igloo_shade(fine, l, p, up, &surface, fine_vis, F * (size_t)i, &lam, view, &w),
               IGLOO_OK);
        EXPECT(igloo_cache_irradiance(sc, 3, ground_tri, ground_tri[0], up, 0.05f, &v), IGLOO_OK);
        /* Lambert of the default albedo: a E / pi. */
        w = vec3(w.x * 3.14159265f / lam.color.x, w.y * 3.14159265f / lam.color.y,
                 w.z * 3.14159265f / lam.color.z);
        CHECK(close_rel(v, w, 1e-4f));
        igloo_layout_free(fine);
        igloo_cache_free(sc);
    }
    c = new_cache(tuft_scene, l, 1u << 16, (uint64_t)1 << 30);
    EXPECT(igloo_cache_irradiance(c, 3, ground_tri, ground_tri[0], up, 0.05f, &v), IGLOO_OK);

    /* Bad samples: an error, and the output untouched. */
    v = vec3(SENTINEL, SENTINEL, SENTINEL);
    EXPECT(igloo_cache_shade_strand(NULL, 0, 0.5f, 0.05f, &fiber, view, &v),
           IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_cache_shade_strand(c, 0, 0.5f, 0.05f, NULL, view, &v), IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_cache_shade_strand(c, 0, 0.5f, 0.05f, &fiber, view, NULL),
           IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_cache_shade_strand(c, TUFT_SEGMENTS, 0.5f, 0.05f, &fiber, view, &v),
           IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_cache_shade_strand(c, UINT32_MAX, 0.5f, 0.05f, &fiber, view, &v),
           IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_cache_shade_strand(c, 0, 0.5f, 0.05f, &fiber, vec3(0, 0, 2), &v),
           IGLOO_ERROR_INVALID_ARGUMENT);
    for (i = 0; i < 3; i++) {
        EXPECT(igloo_cache_shade_strand(c, 0, bad_floats[i], 0.05f, &fiber, view, &v),
               IGLOO_ERROR_INVALID_ARGUMENT);
        EXPECT(igloo_cache_shade_strand(c, 0, 0.5f, bad_floats[i], &fiber, view, &v),
               IGLOO_ERROR_INVALID_ARGUMENT);
        EXPECT(igloo_cache_irradiance(c, 0, ground_tri, vec3(bad_floats[i], 0, 0), up, 0.05f, &v),
               IGLOO_ERROR_INVALID_ARGUMENT);
        EXPECT(igloo_cache_irradiance(c, 0, ground_tri, vec3(0, 0, 0), up, bad_floats[i], &v),
               IGLOO_ERROR_INVALID_ARGUMENT);
    }
    EXPECT(igloo_cache_shade_strand(c, 0, 0.5f, 0.0f, &fiber, view, &v),
           IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_cache_shade_strand(c, 0, 0.5f, -1.0f, &fiber, view, &v),
           IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_cache_irradiance(NULL, 0, ground_tri, vec3(0, 0, 0), up, 0.05f, &v),
           IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_cache_irradiance(c, 0, NULL, vec3(0, 0, 0), up, 0.05f, &v),
           IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_cache_irradiance(c, 0, ground_tri, vec3(0, 0, 0), up, 0.05f, NULL),
           IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_cache_irradiance(c, 0, degenerate, vec3(0, 0, 0), up, 0.05f, &v),
           IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(igloo_cache_irradiance(c, 0, ground_tri, vec3(0, 0, 0), vec3(0, 0, 0.5f), 0.05f, &v),
           IGLOO_ERROR_INVALID_ARGUMENT);
    CHECK(v.x == SENTINEL && v.y == SENTINEL && v.z == SENTINEL);
    EXPECT(igloo_cache_stats(NULL, &st), IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_cache_stats(c, NULL), IGLOO_ERROR_NULL_POINTER);
    EXPECT(igloo_cache_stats(c, &st), IGLOO_OK);
    CHECK(st.records > 0 && st.bytes > 0 && st.lookups >= st.computed && st.dropped == 0);
    igloo_cache_free(c);

    /* A scene with a cache on it takes no density grid; the cache outlives the scene. */
    EXPECT(igloo_scene_new(&strands, NULL, 0, &s), IGLOO_OK);
    one = new_cache(s, l, 8, (uint64_t)1 << 30);
    EXPECT(igloo_scene_add_density(s, 32), IGLOO_ERROR_INVALID_ARGUMENT);
    EXPECT(cache_sample(one, 0, &w), IGLOO_OK);
    igloo_scene_free(s);
    EXPECT(cache_sample(one, 0, &v), IGLOO_OK);
    CHECK(memcmp(&v, &w, sizeof v) == 0);
    igloo_cache_free(one);

    /* One thread's answers, then 16 threads at once on one fresh cache in other orders, and a
     * cache with no memory: bit-identical. */
    one = new_cache(tuft_scene, l, 8, (uint64_t)1 << 30);
    for (i = 0; i < CACHE_SAMPLES; i++) EXPECT(cache_sample(one, i, &cache_reference[i]), IGLOO_OK);
    igloo_cache_free(one);
    shared_cache = new_cache(tuft_scene, l, 8, (uint64_t)1 << 30);
    for (i = 0; i < CACHE_THREADS; i++) {
        if (pthread_create(&threads[i], NULL, cache_thread, (void *)(intptr_t)(i * 3)) == 0)
            started++;
        else
            break;
    }
    CHECK(started == CACHE_THREADS);
    for (i = 0; i < started; i++) {
        void *bad = NULL;
        pthread_join(threads[i], &bad);
        CHECK(bad == NULL);
    }
    igloo_cache_free(shared_cache);
    shared_cache = new_cache(tuft_scene, l, 8, 0);
    for (i = 0; i < CACHE_SAMPLES; i++) {
        EXPECT(cache_sample(shared_cache, i, &v), IGLOO_OK);
        CHECK(memcmp(&v, &cache_reference[i], sizeof v) == 0);
    }
    EXPECT(igloo_cache_stats(shared_cache, &st), IGLOO_OK);
    CHECK(st.records == 0 && st.bytes == 0 && st.dropped == st.computed && st.computed > 0);
    igloo_cache_free(shared_cache);
    igloo_lighting_free(l);
}

int main(void) {
    test_version_and_error();
    make_tuft();
    test_layout();
    test_options_default();
    test_visibility_results();
    test_visibility_errors();
    test_scene_equals_brute_force();
    test_scene();
    test_scene_density();
    test_options_preset();
    test_threads();
    fill_visibility();
    test_material_default();
    test_lighting_errors();
    test_shade_errors();
    test_shade_values();
    test_hair_forward();
    test_shade_threads();
    test_cache();
    igloo_scene_free(tuft_scene);
    igloo_layout_free(layout64);
    printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}

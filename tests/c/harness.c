/* The C harness: every exported function of igloo.h, called the way a C host calls it.
 *
 * For each pointer argument NULL, each count 0 and SIZE_MAX, and NaN/Inf in every float
 * input, the call must return its documented status, leave a message in
 * igloo_last_error_message() (and "" after a success), and leave every output untouched.
 * Results must make sense (nothing around -> visibility 1; a segment in front darkens a face),
 * and 16 threads sharing one layout and one scene must get exactly the single-threaded
 * results. Prints "N passed, M failed" last and exits non-zero on any failure.
 *
 * C99; built by ffi/tests/c_harness.rs with -Wall -Wextra -Werror -pedantic, once plainly and
 * once with -fsanitize=address,undefined. */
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
    default: o.density_beyond = value; break;
    }
    return o;
}
#define OPTION_FLOATS 6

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
        const uint32_t flags[5] = {IGLOO_MODEL_PAPER, IGLOO_COVERAGE_EVEN, IGLOO_FIXED_FRAME,
                                   IGLOO_COUNT_HIDDEN_STRANDS,
                                   IGLOO_MODEL_PAPER | IGLOO_COVERAGE_EVEN | IGLOO_FIXED_FRAME};
        for (i = 0; i < 5; i++) {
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
        const float fields[7][2] = {
            {0, -1.0f}, {1, 0.0f}, {1, 1.5f}, {2, -1.0f}, {3, 0.0f}, {4, -2.0f}, {5, -0.5f},
        };
        for (i = 0; i < 7; i++) {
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
#define SVIS_FAILS(call, want)                                                                  \
    do {                                                                                        \
        fill_outputs();                                                                         \
        EXPECT(call, want);                                                                     \
        CHECK(outputs_untouched());                                                             \
    } while (0)
    SVIS_FAILS(igloo_scene_visibility(NULL, layout64, origin, up, IGLOO_NO_STRAND, NULL, out_vis,
                                      out_dir, F),
               IGLOO_ERROR_NULL_POINTER);
    SVIS_FAILS(igloo_scene_visibility(tuft_scene, NULL, origin, up, IGLOO_NO_STRAND, NULL,
                                      out_vis, out_dir, F),
               IGLOO_ERROR_NULL_POINTER);
    SVIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND, NULL,
                                      NULL, out_dir, F),
               IGLOO_ERROR_NULL_POINTER);
    SVIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND, NULL,
                                      NULL, NULL, 0),
               IGLOO_ERROR_BUFFER_TOO_SMALL);
    SVIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND, NULL,
                                      out_vis, out_dir, 0),
               IGLOO_ERROR_BUFFER_TOO_SMALL);
    SVIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND, NULL,
                                      out_vis, out_dir, F - 1),
               IGLOO_ERROR_BUFFER_TOO_SMALL);
    SVIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND, NULL,
                                      out_vis, out_dir, SIZE_MAX),
               IGLOO_ERROR_INVALID_ARGUMENT);
    igloo_visibility_options_default(&o);
    o.flags = IGLOO_STRAND_POINT;
    SVIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND, &o,
                                      out_vis, out_dir, F),
               IGLOO_ERROR_BUFFER_TOO_SMALL);
    SVIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, TUFT_STRANDS, &o,
                                      out_vis, out_dir, 2 * F),
               IGLOO_ERROR_INVALID_ARGUMENT);
    SVIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, UINT32_MAX - 1, &o,
                                      out_vis, out_dir, 2 * F),
               IGLOO_ERROR_INVALID_ARGUMENT);
    /* A surface point lies on no strand. */
    SVIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, 0, NULL, out_vis, out_dir,
                                      F),
               IGLOO_ERROR_INVALID_ARGUMENT);
    SVIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, vec3(0, 0, 0),
                                      IGLOO_NO_STRAND, NULL, out_vis, out_dir, F),
               IGLOO_ERROR_INVALID_ARGUMENT);
    for (b = 0; b < 3; b++) {
        for (c = 0; c < 3; c++) {
            IglooVec3 p = origin, n = up;
            *(c == 0 ? &p.x : c == 1 ? &p.y : &p.z) = bad_floats[b];
            *(c == 0 ? &n.x : c == 1 ? &n.y : &n.z) = bad_floats[b];
            SVIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, p, up, IGLOO_NO_STRAND, NULL,
                                              out_vis, out_dir, F),
                       IGLOO_ERROR_INVALID_ARGUMENT);
            SVIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, n, IGLOO_NO_STRAND,
                                              NULL, out_vis, out_dir, F),
                       IGLOO_ERROR_INVALID_ARGUMENT);
        }
        for (c = 0; c < OPTION_FLOATS; c++) {
            o = options_with(c, bad_floats[b]);
            if (c == 3 && b == 1) {
                continue; /* max_distance = +INFINITY is valid (tested above) */
            }
            SVIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND,
                                              &o, out_vis, out_dir, F),
                       IGLOO_ERROR_INVALID_ARGUMENT);
        }
    }
    igloo_visibility_options_default(&o);
    o.size = 0;
    SVIS_FAILS(igloo_scene_visibility(tuft_scene, layout64, origin, up, IGLOO_NO_STRAND, &o,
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
    fill_outputs();
    EXPECT(igloo_scene_visibility(s, layout64, origin, up, IGLOO_NO_STRAND, &o, out_vis,
                                  out_dir, F),
           IGLOO_ERROR_INVALID_ARGUMENT);
    CHECK(outputs_untouched());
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
    /* A density far field radius is ignored by the brute-force call. */
    EXPECT(igloo_visibility(layout64, origin, up, NULL, 0, &o, out_vis, NULL, F), IGLOO_OK);
    igloo_scene_free(s);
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
    test_threads();
    igloo_scene_free(tuft_scene);
    igloo_layout_free(layout64);
    printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}

/* The header stands alone (nothing included before it), survives double inclusion, and
 * compiles as C99 and as C++11. Built by ffi/tests/c_harness.rs with
 *   gcc -std=c99 -Wall -Wextra -Werror -pedantic -fsyntax-only
 *   g++ -x c++ -std=c++11 -Wall -Wextra -Werror -pedantic -fsyntax-only */
#include "igloo.h"
#include "igloo.h"

#ifndef IGLOO_H
#error "include guard IGLOO_H is not defined"
#endif

/* Every declaration is usable: take each function's address and each type's size. */
typedef IglooStatus (*visibility_fn)(const IglooLayout *, IglooVec3, IglooVec3,
                                     const IglooSegment *, size_t,
                                     const IglooVisibilityOptions *, float *, IglooVec3 *,
                                     size_t);
typedef IglooStatus (*shade_fn)(const IglooLayout *, const IglooLighting *, IglooVec3,
                                IglooVec3, const IglooVisibilityOptions *, const float *,
                                size_t, const IglooMaterial *, IglooVec3, IglooVec3 *);
typedef IglooStatus (*environment_map_fn)(IglooLighting *, uint32_t, uint32_t, const float *,
                                          size_t, const float *, uint32_t);

int igloo_header_check(void);

int igloo_header_check(void) {
    visibility_fn v = igloo_visibility;
    shade_fn sh = igloo_shade;
    environment_map_fn env = igloo_lighting_set_environment_map;
    IglooMaterial material;
    IglooStatus s = IGLOO_OK;
    IglooVisibilityOptions o;
    IglooStrands strands;
    IglooMesh mesh;
    IglooSegment seg;
    o.size = (uint32_t)sizeof o;
    o.flags = IGLOO_STRAND_POINT | IGLOO_MODEL_PAPER | IGLOO_COVERAGE_EVEN | IGLOO_FIXED_FRAME |
              IGLOO_COUNT_HIDDEN_STRANDS;
    strands.point_count = IGLOO_MAX_POINTS;
    mesh.index_count = IGLOO_MAX_TRIANGLES;
    mesh.flags = IGLOO_MESH_TWO_SIDED;
    seg.width = 1.0f;
    material.size = (uint32_t)sizeof material;
    material.kind = IGLOO_MATERIAL_LAMBERT + IGLOO_MATERIAL_KAJIYA_KAY + IGLOO_MATERIAL_FIBER;
    (void)v;
    (void)sh;
    (void)env;
    (void)strands;
    (void)mesh;
    (void)seg;
    (void)igloo_version;
    (void)igloo_last_error_message;
    (void)igloo_layout_new;
    (void)igloo_layout_face_count;
    (void)igloo_layout_free;
    (void)igloo_visibility_options_default;
    (void)igloo_scene_new;
    (void)igloo_scene_visibility;
    (void)igloo_scene_segment_count;
    (void)igloo_scene_triangle_count;
    (void)igloo_scene_free;
    (void)igloo_scene_add_density;
    (void)igloo_visibility_options_preset;
    (void)igloo_lighting_new;
    (void)igloo_lighting_free;
    (void)igloo_lighting_light_count;
    (void)igloo_lighting_set_constant;
    (void)igloo_lighting_set_sky;
    (void)igloo_lighting_add_rect;
    (void)igloo_lighting_add_disk;
    (void)igloo_lighting_add_sphere;
    (void)igloo_lighting_add_distant;
    (void)igloo_material_default;
    return (int)s + (int)o.flags + (IGLOO_NO_STRAND == UINT32_MAX) + IGLOO_MAX_FACES +
           (IGLOO_MAX_LIGHTS > 0) + (IGLOO_MAX_ENVIRONMENT_TEXELS > 0) + (int)material.kind +
           IGLOO_ERROR_NULL_POINTER + IGLOO_ERROR_INVALID_ARGUMENT +
           IGLOO_ERROR_BUFFER_TOO_SMALL + IGLOO_ERROR_PANIC;
}

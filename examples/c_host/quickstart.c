/* The README's C quick start, compiled and run by ffi/tests/c_harness.rs so it cannot rot.
 *   cc -std=c99 -Iinclude examples/c_host/quickstart.c target/release/libigloo.a \
 *      -lpthread -lm -ldl -o quickstart && ./quickstart */
#include <igloo.h>
#include <stdio.h>

int main(void) {
    IglooLayout *layout = NULL;
    if (igloo_layout_new(64, 0, &layout) != IGLOO_OK) { /* 64 faces, rings chosen for you */
        fprintf(stderr, "igloo: %s\n", igloo_last_error_message());
        return 1;
    }
    /* One hair 0.5 above a surface point at the origin whose normal is +z. */
    IglooSegment hair = {{-0.3f, 0.0f, 0.5f}, {0.3f, 0.0f, 0.5f}, 0.02f, 0.8f};
    IglooVec3 point = {0.0f, 0.0f, 0.0f}, normal = {0.0f, 0.0f, 1.0f};
    float visibility[64];
    IglooVec3 directions[64];
    IglooStatus s = igloo_visibility(layout, point, normal, &hair, 1, NULL /* defaults */,
                                     visibility, directions, 64);
    if (s != IGLOO_OK) {
        fprintf(stderr, "igloo: %s\n", igloo_last_error_message());
        return 1;
    }
    float ao = 0.0f; /* cosine-weighted: each face is 2*pi/64 sr; divide by pi */
    for (int i = 0; i < 64; i++)
        ao += visibility[i] * directions[i].z * (2.0f * 3.14159265f / 64) / 3.14159265f;
    printf("igloo %s: ambient occlusion %.4f\n", igloo_version(), ao);
    igloo_layout_free(layout);
    return 0;
}

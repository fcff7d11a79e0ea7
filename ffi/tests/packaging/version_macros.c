/* The version macros of igloo.h against the library and against themselves. Built by
 * ffi/tests/packaging.rs against the installed prefix (pkg-config), and run:
 *   - IGLOO_VERSION_MAJOR/MINOR/PATCH are the fields of igloo_version()'s "MAJOR.MINOR.PATCH";
 *   - IGLOO_VERSION equals igloo_version_number(), is (MAJOR << 16) | (MINOR << 8) | PATCH
 *     computed here from the three macros, and decodes back to them;
 *   - IGLOO_VERSION is the header's expression of the three field macros, and it packs every
 *     field into its own place: redefined to other numbers, the fields come back out of
 *     IGLOO_VERSION for every triple below. A packing that repeats a field, such as
 *     (MAJOR << 16) | (MAJOR << 8) | PATCH, passes the checks above whenever the repeated
 *     fields happen to be equal (0.0.x), but not these.
 * Prints "N passed, M failed" last. */
#include <igloo.h>

#include <stdint.h>
#include <stdio.h>
#include <string.h>

static int passed, failed;

#define CHECK(cond)                                                                        \
    do {                                                                                   \
        if (cond) {                                                                        \
            passed++;                                                                      \
        } else {                                                                           \
            failed++;                                                                      \
            printf("FAIL %s:%d: %s\n", __FILE__, __LINE__, #cond);                         \
        }                                                                                  \
    } while (0)

/* The preprocessor can compare versions, as `#if IGLOO_VERSION >= ...` in a host does. */
#if !defined(IGLOO_VERSION_MAJOR) || !defined(IGLOO_VERSION_MINOR) ||                      \
    !defined(IGLOO_VERSION_PATCH) || !defined(IGLOO_VERSION)
#error "igloo.h lacks a version macro"
#endif
#if IGLOO_VERSION != IGLOO_VERSION_MAJOR * 65536 + IGLOO_VERSION_MINOR * 256 + IGLOO_VERSION_PATCH
#error "IGLOO_VERSION is not (MAJOR << 16) | (MINOR << 8) | PATCH in the preprocessor"
#endif

/* The header's values, taken before the fields are redefined below. */
static const uint32_t header_major = IGLOO_VERSION_MAJOR;
static const uint32_t header_minor = IGLOO_VERSION_MINOR;
static const uint32_t header_patch = IGLOO_VERSION_PATCH;
static const uint32_t header_packed = IGLOO_VERSION;

/* IGLOO_VERSION as the header spells it, with the three field macros standing for the
 * arguments: a macro expands where it is used, so this is the header's own expression. */
static uint32_t header_packing(uint32_t major, uint32_t minor, uint32_t patch) {
#undef IGLOO_VERSION_MAJOR
#undef IGLOO_VERSION_MINOR
#undef IGLOO_VERSION_PATCH
#define IGLOO_VERSION_MAJOR major
#define IGLOO_VERSION_MINOR minor
#define IGLOO_VERSION_PATCH patch
    return (uint32_t)(IGLOO_VERSION);
}

int main(void) {
    const char *text = igloo_version();
    unsigned major = 0, minor = 0, patch = 0;
    int consumed = 0;
    const uint32_t number = igloo_version_number();
    const uint32_t triples[][3] = {{0, 0, 1}, {0, 1, 0}, {1, 0, 0},   {1, 2, 3},
                                   {3, 2, 1}, {7, 0, 7}, {0, 7, 7},   {255, 254, 253},
                                   {256, 1, 2}, {65535, 255, 255}, {12, 34, 56}};
    size_t i;

    /* The header is the library's version: the string's three fields, and the number. */
    CHECK(text != NULL);
    CHECK(sscanf(text, "%u.%u.%u%n", &major, &minor, &patch, &consumed) == 3);
    CHECK(text[consumed] == '\0');
    CHECK(major == header_major);
    CHECK(minor == header_minor);
    CHECK(patch == header_patch);
    CHECK(number == header_packed);

    /* The packed number, computed here from the three fields and decoded back into them. */
    CHECK(header_packed == (header_major << 16 | header_minor << 8 | header_patch));
    CHECK(header_packed >> 16 == header_major);
    CHECK((header_packed >> 8 & 0xffu) == header_minor);
    CHECK((header_packed & 0xffu) == header_patch);
    CHECK(header_packing(header_major, header_minor, header_patch) == header_packed);

    /* The header's packing keeps each field apart, whatever the fields are. */
    for (i = 0; i < sizeof triples / sizeof triples[0]; i++) {
        const uint32_t a = triples[i][0], b = triples[i][1], c = triples[i][2];
        const uint32_t v = header_packing(a, b, c);
        CHECK(v == (a << 16 | b << 8 | c));
        CHECK(v >> 16 == a && (v >> 8 & 0xffu) == b && (v & 0xffu) == c);
        /* Changing any one field changes the number. */
        CHECK(header_packing(a + 1, b, c) != v);
        CHECK(header_packing(a, (b + 1) & 0xffu, c) != v);
        CHECK(header_packing(a, b, (c + 1) & 0xffu) != v);
    }

    printf("igloo %s, header %u.%u.%u (0x%06x)\n", text, (unsigned)header_major,
           (unsigned)header_minor, (unsigned)header_patch, (unsigned)header_packed);
    printf("%d passed, %d failed\n", passed, failed);
    return failed != 0;
}

// A C++17 host for igloo, built by CMake against an installed igloo (find_package(igloo)):
// renders the ambient occlusion of a tuft of hair standing on a floor, seen from straight
// above, and writes a binary PPM.
//
//   ffi/install.sh --prefix "$HOME/.local"
//   cmake -S examples/cpp_host -B build/cpp_host -DCMAKE_PREFIX_PATH="$HOME/.local"
//   cmake --build build/cpp_host && build/cpp_host/igloo_cpp_host 96 96 ao.ppm
//
// The C objects live in std::unique_ptr with deleters that call igloo_*_free, and a failed
// status becomes an igloo::Error carrying igloo_last_error_message(), so no path through the
// program leaks a handle. The floor and the hair are lit by a constant white environment
// through igloo_shade: with the defaults, a Lambert floor and Kajiya-Kay hair under radiance 1
// shade to their ambient occlusion times their colour.
#include <igloo.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace igloo {

/// A call that did not return IGLOO_OK, with the library's words for why.
class Error : public std::runtime_error {
  public:
    Error(const char *call, IglooStatus status)
        : std::runtime_error(std::string(call) + " failed (status " +
                             std::to_string(static_cast<int>(status)) +
                             "): " + igloo_last_error_message()) {}
};

inline void check(IglooStatus status, const char *call) {
    if (status != IGLOO_OK) throw Error(call, status);
}

/// Calls igloo_<object>_free; each is a no-op on NULL, as unique_ptr's deleter may assume.
template <auto Free> struct Deleter {
    template <typename T> void operator()(T *object) const noexcept { Free(object); }
};
using Layout = std::unique_ptr<IglooLayout, Deleter<igloo_layout_free>>;
using Scene = std::unique_ptr<IglooScene, Deleter<igloo_scene_free>>;
using Lighting = std::unique_ptr<IglooLighting, Deleter<igloo_lighting_free>>;

inline Layout make_layout(uint32_t faces_per_hemisphere) {
    IglooLayout *raw = nullptr;
    check(igloo_layout_new(faces_per_hemisphere, 0, &raw), "igloo_layout_new");
    return Layout(raw);
}

inline Scene make_scene(const IglooStrands &strands, const std::vector<IglooMesh> &meshes) {
    IglooScene *raw = nullptr;
    check(igloo_scene_new(&strands, meshes.data(), meshes.size(), &raw), "igloo_scene_new");
    return Scene(raw);
}

inline Lighting make_lighting() {
    IglooLighting *raw = nullptr;
    check(igloo_lighting_new(&raw), "igloo_lighting_new");
    return Lighting(raw);
}

inline IglooMaterial default_material(uint32_t kind) {
    IglooMaterial m{};
    check(igloo_material_default(kind, &m), "igloo_material_default");
    return m;
}

/// The library this program runs with must serve the header it was compiled with: the same
/// major version, and at least the header's minor (a minor only adds to the ABI).
inline void check_library_version() {
    const uint32_t library = igloo_version_number();
    if (library >> 16 != IGLOO_VERSION_MAJOR || library >> 8 < IGLOO_VERSION >> 8)
        throw std::runtime_error(std::string("libigloo ") + igloo_version() +
                                 " cannot serve a host built against igloo.h " +
                                 std::to_string(IGLOO_VERSION_MAJOR) + "." +
                                 std::to_string(IGLOO_VERSION_MINOR));
}

} // namespace igloo

namespace {

constexpr uint32_t kFaces = 128;        // faces per hemisphere of the igloo
constexpr int kStrands = 150;           // strands in the tuft
constexpr int kVerts = 9;               // vertices per strand
constexpr float kWidth = 0.012f;        // strand diameter, world units
constexpr float kHalfView = 1.0f;       // the image covers |x|, |z| <= kHalfView
constexpr float kFloorExtent = 3.0f;    // the floor is the square |x|, |z| <= 3 at y = 0
constexpr float kPi = 3.14159265358979f;

struct V3 {
    float x, y, z;
};
V3 operator+(V3 a, V3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
V3 operator-(V3 a, V3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
V3 operator*(V3 a, float s) { return {a.x * s, a.y * s, a.z * s}; }
float dot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
V3 normalize(V3 a) { return a * (1.0f / std::sqrt(dot(a, a))); }
IglooVec3 to_igloo(V3 a) { return {a.x, a.y, a.z}; }
V3 from_igloo(IglooVec3 a) { return {a.x, a.y, a.z}; }

// Deterministic jitter from hashed ids (no RNG state).
float rnd(uint32_t a, uint32_t b) {
    uint32_t x = a * 0x9e3779b9u ^ (b + 0x7f4a7c15u);
    x ^= x >> 16;
    x *= 0x7feb352du;
    x ^= x >> 15;
    x *= 0x846ca68bu;
    x ^= x >> 16;
    return static_cast<float>(x >> 8) * (1.0f / 16777216.0f);
}

/// The tuft: strands rooted in a disk of radius 0.25 on the floor, rising and arching out.
struct Hair {
    std::vector<IglooVec3> points;
    std::vector<uint32_t> counts;
};

Hair make_hair() {
    Hair hair;
    for (int s = 0; s < kStrands; ++s) {
        const float angle = 2.0f * kPi * (static_cast<float>(s) + 0.5f * rnd(s, 0)) / kStrands;
        const float root_r = 0.25f * std::sqrt(rnd(s, 1));
        const V3 out{std::cos(angle), 0.0f, std::sin(angle)};
        const V3 root = out * root_r;
        const float height = 0.35f + 0.15f * rnd(s, 2), reach = 0.3f + 0.3f * rnd(s, 3);
        for (int k = 0; k < kVerts; ++k) {
            const float t = static_cast<float>(k) / (kVerts - 1);
            // Up, then over: a quarter-ellipse from the root.
            const V3 p = root + out * (reach * (1.0f - std::cos(0.5f * kPi * t))) +
                         V3{0.0f, height * std::sin(0.5f * kPi * t), 0.0f};
            hair.points.push_back(to_igloo(p));
        }
        hair.counts.push_back(kVerts);
    }
    return hair;
}

/// What the vertical ray through (x, z) sees first from above: the highest strand whose
/// capsule (widened to half a pixel, so that strands thinner than a pixel do not alias away)
/// it crosses. Returns false for the floor.
bool hit_hair(const Hair &hair, float x, float z, float half_pixel, V3 *point, V3 *tangent,
              uint32_t *strand) {
    const float r = std::max(0.5f * kWidth, half_pixel);
    float best = -1.0f;
    for (int s = 0; s < kStrands; ++s) {
        for (int k = 0; k + 1 < kVerts; ++k) {
            const V3 a = from_igloo(hair.points[s * kVerts + k]);
            const V3 b = from_igloo(hair.points[s * kVerts + k + 1]);
            // Closest point of the segment's plan (x, z) to the pixel.
            const float dx = b.x - a.x, dz = b.z - a.z, len2 = dx * dx + dz * dz;
            float t = len2 > 0.0f ? ((x - a.x) * dx + (z - a.z) * dz) / len2 : 0.0f;
            t = std::clamp(t, 0.0f, 1.0f);
            const float ex = a.x + t * dx - x, ez = a.z + t * dz - z;
            if (ex * ex + ez * ez > r * r) continue;
            const V3 p = a + (b - a) * t;
            if (p.y > best) {
                best = p.y;
                *point = p;
                *tangent = normalize(b - a);
                *strand = static_cast<uint32_t>(s);
            }
        }
    }
    return best >= 0.0f;
}

unsigned char to_byte(float linear) {
    const float s = std::pow(std::clamp(linear, 0.0f, 1.0f), 1.0f / 2.2f);
    return static_cast<unsigned char>(s * 255.0f + 0.5f);
}

int run(int width, int height, const std::string &out_path) {
    igloo::check_library_version();

    const Hair hair = make_hair();
    IglooStrands strands{};
    strands.points = hair.points.data();
    strands.point_count = hair.points.size();
    strands.vertex_counts = hair.counts.data();
    strands.strand_count = hair.counts.size();
    strands.widths = nullptr;
    strands.width = kWidth;
    strands.opacities = nullptr;
    strands.opacity = 0.8f;

    const std::vector<IglooVec3> floor_vertices = {{-kFloorExtent, 0.0f, kFloorExtent},
                                                   {kFloorExtent, 0.0f, kFloorExtent},
                                                   {kFloorExtent, 0.0f, -kFloorExtent},
                                                   {-kFloorExtent, 0.0f, -kFloorExtent}};
    const std::vector<uint32_t> floor_indices = {0, 1, 2, 0, 2, 3}; // facing +y
    std::vector<IglooMesh> meshes(1);
    meshes[0].vertices = floor_vertices.data();
    meshes[0].vertex_count = floor_vertices.size();
    meshes[0].indices = floor_indices.data();
    meshes[0].index_count = floor_indices.size();
    meshes[0].flags = 0;

    const igloo::Layout layout = igloo::make_layout(kFaces);
    const igloo::Scene scene = igloo::make_scene(strands, meshes);
    const igloo::Lighting lighting = igloo::make_lighting();
    igloo::check(igloo_lighting_set_constant(lighting.get(), {1.0f, 1.0f, 1.0f}),
                 "igloo_lighting_set_constant");

    IglooMaterial floor = igloo::default_material(IGLOO_MATERIAL_LAMBERT);
    floor.color = {0.8f, 0.8f, 0.78f};
    IglooMaterial fur = igloo::default_material(IGLOO_MATERIAL_KAJIYA_KAY);
    fur.color = {0.62f, 0.40f, 0.22f};

    IglooVisibilityOptions surface{};
    igloo_visibility_options_default(&surface);
    surface.far_field = 1.5f; // distant groups of segments projected as one density each
    IglooVisibilityOptions on_strand = surface;
    on_strand.flags |= IGLOO_STRAND_POINT;

    const V3 up{0.0f, 1.0f, 0.0f}; // the floor's normal, and toward the eye
    const float pixel = 2.0f * kHalfView / static_cast<float>(std::max(width, height));
    std::vector<float> visibility(2 * kFaces);
    std::vector<unsigned char> image(static_cast<size_t>(width) * height * 3);
    for (int row = 0; row < height; ++row) {
        for (int col = 0; col < width; ++col) {
            const float x = (static_cast<float>(col) + 0.5f - 0.5f * width) * pixel;
            const float z = (static_cast<float>(row) + 0.5f - 0.5f * height) * pixel;
            V3 point{x, 0.0f, z}, axis = up;
            uint32_t strand = IGLOO_NO_STRAND;
            const bool on_hair = hit_hair(hair, x, z, 0.5f * pixel, &point, &axis, &strand);
            const IglooVisibilityOptions &options = on_hair ? on_strand : surface;
            const size_t n = on_hair ? 2 * kFaces : kFaces;
            if (!on_hair) point = point + up * 1e-4f; // just above the floor
            // The same point, axis and options for both calls, so that the faces line up.
            igloo::check(igloo_scene_visibility(scene.get(), layout.get(), to_igloo(point),
                                                to_igloo(axis), strand, &options,
                                                visibility.data(), nullptr, n),
                         "igloo_scene_visibility");
            IglooVec3 rgb{};
            igloo::check(igloo_shade(layout.get(), lighting.get(), to_igloo(point),
                                     to_igloo(axis), &options, visibility.data(), n,
                                     on_hair ? &fur : &floor, to_igloo(up), &rgb),
                         "igloo_shade");
            unsigned char *px = &image[3 * (static_cast<size_t>(row) * width + col)];
            px[0] = to_byte(rgb.x);
            px[1] = to_byte(rgb.y);
            px[2] = to_byte(rgb.z);
        }
    }

    std::ofstream out(out_path, std::ios::binary);
    out << "P6\n" << width << ' ' << height << "\n255\n";
    out.write(reinterpret_cast<const char *>(image.data()),
              static_cast<std::streamsize>(image.size()));
    out.close();
    if (!out) throw std::runtime_error("could not write " + out_path);
    std::cout << "igloo_cpp_host: igloo " << igloo_version() << ", wrote " << out_path << " ("
              << width << "x" << height << ", " << igloo_scene_segment_count(scene.get())
              << " segments, " << igloo_scene_triangle_count(scene.get()) << " triangles)\n";
    return 0;
}

} // namespace

int main(int argc, char **argv) {
    int width = 96, height = 96;
    std::string out_path = "ao.ppm";
    if (argc >= 3) {
        width = std::atoi(argv[1]);
        height = std::atoi(argv[2]);
    }
    if (argc >= 4) out_path = argv[3];
    if (argc == 2 || argc > 4 || width < 1 || height < 1 || width > 4096 || height > 4096) {
        std::cerr << "usage: igloo_cpp_host [width height [out.ppm]]\n";
        return 2;
    }
    try {
        return run(width, height, out_path);
    } catch (const std::exception &e) {
        std::cerr << "igloo_cpp_host: " << e.what() << '\n';
        return 1;
    }
}

#!/usr/bin/env python3
"""Write the fuzz targets' seed corpora: small valid inputs of every loader's format (cyHair,
glTF and GLB, OBJ, Radiance HDR) and argument bytes for the C-ABI targets. The EXR seeds come
from `cargo run --example exr_seeds` (the `exr` crate writes every compression OpenEXR has).

Deterministic; run from anywhere: `python3 fuzz/seeds/make_seeds.py`. Writes fuzz/corpus/<target>/.
"""
import base64
import json
import math
import os
import random
import struct

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "corpus")


def write(target, name, data):
    d = os.path.join(ROOT, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


# --- cyHair ---------------------------------------------------------------------------------
def hair(strands, flags, d_segments=0, d_thickness=0.01, d_transparency=0.0,
         d_color=(1.0, 1.0, 1.0), text=b"igloo fuzz seed"):
    """strands: list of point lists; flags: bit 0 segments, 1 points, 2 thickness,
    3 transparency, 4 colours."""
    points = [p for s in strands for p in s]
    head = b"HAIR" + struct.pack("<IIIIff3f", len(strands), len(points), flags, d_segments,
                                 d_thickness, d_transparency, *d_color)
    head += text.ljust(88, b"\0")[:88]
    assert len(head) == 128
    body = b""
    if flags & 1:
        body += b"".join(struct.pack("<H", len(s) - 1) for s in strands)
    body += b"".join(struct.pack("<3f", *p) for p in points)
    if flags & 4:
        body += b"".join(struct.pack("<f", 0.01 + 0.001 * i) for i in range(len(points)))
    if flags & 8:
        body += b"".join(struct.pack("<f", 0.1 * (i % 5)) for i in range(len(points)))
    if flags & 16:
        body += b"".join(struct.pack("<3f", 0.5, 0.3, 0.1) for _ in points)
    return head + body


def strand(x, y, n, curl=0.0):
    return [(x + curl * math.sin(k), y + curl * math.cos(k), 0.1 * k) for k in range(n)]


write("hair", "all_arrays.hair", hair([strand(0, 0, 4), strand(0.1, 0, 3, 0.02)], 0b11111))
write("hair", "points_only.hair",
      hair([strand(0, 0, 5), strand(1, 0, 5), strand(0, 1, 5)], 0b00010, d_segments=4))
write("hair", "defaults_authored.hair",
      hair([strand(0, 0, 2), strand(0.5, 0.5, 3)], 0b00011, d_thickness=0.05,
           d_transparency=0.25, d_color=(0.2, 0.4, 0.6)))
write("hair", "lone_point.hair", hair([[(0, 0, 0)], strand(0, 0, 3)], 0b00011))
write("hair", "empty.hair", hair([], 0b00010))
write("hair", "thickness_transparency.hair", hair([strand(0, 0, 6, 0.1)], 0b01111))


# --- glTF -----------------------------------------------------------------------------------
def gltf_document(binary):
    """Strands (LINE_STRIP with _WIDTH and COLOR_0, LINES), a triangle mesh with normals, a
    node hierarchy with a transform, a camera and a light; buffers as a data URI or GLB."""
    blob = b""
    views, accessors = [], []

    def add(data, count, kind, component=5126, target=None, minmax=None):
        nonlocal blob
        while len(blob) % 4:
            blob += b"\0"
        view = {"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)}
        if target:
            view["target"] = target
        views.append(view)
        blob += data
        acc = {"bufferView": len(views) - 1, "componentType": component, "count": count,
               "type": kind}
        if minmax:
            acc["min"], acc["max"] = minmax
        accessors.append(acc)
        return len(accessors) - 1

    strand_pts = [(0.0, 0.1 * k, 0.02 * k * k) for k in range(4)]
    pos = add(b"".join(struct.pack("<3f", *p) for p in strand_pts), 4, "VEC3",
              minmax=([0.0, 0.0, 0.0], [0.0, 0.3, 0.18]))
    width = add(b"".join(struct.pack("<f", 0.01) for _ in strand_pts), 4, "SCALAR")
    color = add(b"".join(struct.pack("<4B", 200, 100, 50, 255) for _ in strand_pts), 4, "VEC4",
                component=5121)
    accessors[color]["normalized"] = True
    opacity = add(b"".join(struct.pack("<f", 0.5) for _ in strand_pts), 4, "SCALAR")
    lines_pts = [(1.0, 0.0, 0.0), (1.0, 0.5, 0.0), (1.1, 1.0, 0.0)]
    lpos = add(b"".join(struct.pack("<3f", *p) for p in lines_pts), 3, "VEC3",
               minmax=([1.0, 0.0, 0.0], [1.1, 1.0, 0.0]))
    lidx = add(struct.pack("<4H", 0, 1, 1, 2), 4, "SCALAR", component=5123, target=34963)
    tri_pts = [(-1.0, 0.0, -1.0), (1.0, 0.0, -1.0), (1.0, 0.0, 1.0), (-1.0, 0.0, 1.0)]
    tpos = add(b"".join(struct.pack("<3f", *p) for p in tri_pts), 4, "VEC3",
               minmax=([-1.0, 0.0, -1.0], [1.0, 0.0, 1.0]))
    tnrm = add(b"".join(struct.pack("<3f", 0.0, 1.0, 0.0) for _ in tri_pts), 4, "VEC3")
    tidx = add(struct.pack("<6I", 0, 2, 1, 0, 3, 2), 6, "SCALAR", component=5125, target=34963)

    doc = {
        "asset": {"version": "2.0", "generator": "igloo fuzz seeds"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"type": "directional", "color": [1.0, 0.9, 0.8], "intensity": 3.0},
            {"type": "spot", "intensity": 10.0, "spot": {"outerConeAngle": 0.5}}]}},
        "scene": 0,
        "scenes": [{"nodes": [0, 3]}],
        "nodes": [
            {"children": [1, 2], "translation": [0.0, 1.0, 0.0], "scale": [2.0, 2.0, 2.0]},
            {"mesh": 0, "rotation": [0.0, 0.7071068, 0.0, 0.7071068]},
            {"mesh": 1, "matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]},
            {"camera": 0, "translation": [0.0, 1.0, 5.0],
             "extensions": {"KHR_lights_punctual": {"light": 0}}},
        ],
        "cameras": [{"type": "perspective",
                     "perspective": {"yfov": 0.8, "aspectRatio": 1.5, "znear": 0.1}}],
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.6, 0.7, 1.0]},
                       "doubleSided": True}],
        "meshes": [
            {"primitives": [
                {"mode": 3, "attributes": {"POSITION": pos, "_WIDTH": width, "COLOR_0": color,
                                           "_OPACITY": opacity}},
                {"mode": 1, "attributes": {"POSITION": lpos}, "indices": lidx}]},
            {"primitives": [{"mode": 4, "attributes": {"POSITION": tpos, "NORMAL": tnrm},
                             "indices": tidx, "material": 0}]},
        ],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
    }
    if binary:
        while len(blob) % 4:
            blob += b"\0"
        doc["buffers"][0]["byteLength"] = len(blob)
        js = json.dumps(doc, separators=(",", ":")).encode()
        while len(js) % 4:
            js += b" "
        chunks = struct.pack("<II", len(js), 0x4E4F534A) + js
        chunks += struct.pack("<II", len(blob), 0x004E4942) + blob
        return b"glTF" + struct.pack("<II", 2, 12 + len(chunks)) + chunks
    doc["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                + base64.b64encode(blob).decode())
    return json.dumps(doc, indent=1).encode()


write("gltf", "scene.gltf", gltf_document(False))
write("gltf", "scene.glb", gltf_document(True))
write("gltf", "minimal.gltf", b'{"asset":{"version":"2.0"}}')
write("gltf", "no_scene.gltf", json.dumps({
    "asset": {"version": "2.0"},
    "nodes": [{"children": [1]}, {"camera": 0}],
    "cameras": [{"type": "orthographic",
                 "orthographic": {"xmag": 1, "ymag": 1, "znear": 0.1, "zfar": 10}}]}).encode())


# --- OBJ ------------------------------------------------------------------------------------
write("obj", "quad_normals.obj", b"""# a quad with normals and texture coordinates
mtllib missing.mtl
o quad
v -1 0 -1
v 1 0 -1
v 1 0 1
v -1 0 1
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vn 0 1 0
usemtl skin
f 1/1/1 2/2/1 3/3/1 4/4/1
""")
write("obj", "groups_negative.obj", b"""g first
v 0 0 0
v 1 0 0
v 0 1 0
f -3 -2 -1
g second
v 0 0 1
v 1 0 1
v 0 1 1
v 1 1 1
f 4 5 7 6
l 1 2 3
p 1
""")
write("obj", "mixed_normals.obj", b"""v 0 0 0
v 1 0 0
v 0 1 0
v 1 1 0
vn 0 0 1
vn 0 0 0
f 1//1 2//2 3//1
f 2 4 3
""")


# --- Radiance HDR ---------------------------------------------------------------------------
def rgbe(r, g, b):
    m = max(r, g, b)
    if m < 1e-32:
        return bytes(4)
    mant, e = math.frexp(m)
    s = mant * 256.0 / m
    return bytes([int(r * s), int(g * s), int(b * s), e + 128])


def hdr(width, height, rle, header=b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nEXPOSURE=1.0\n\n"):
    out = header + b"-Y %d +X %d\n" % (height, width)
    for y in range(height):
        px = [rgbe(0.1 + x / width, 0.5 * y / height, 2.0 if x == 3 else 0.2)
              for x in range(width)]
        if not rle:
            out += b"".join(px)
            continue
        out += bytes([2, 2, width >> 8, width & 255])
        for c in range(4):
            comp = bytes(p[c] for p in px)
            i = 0
            while i < width:
                # A run of equal bytes, else a literal stretch.
                run = 1
                while i + run < width and run < 127 and comp[i + run] == comp[i]:
                    run += 1
                if run >= 3:
                    out += bytes([128 + run, comp[i]])
                    i += run
                else:
                    n = min(128, width - i)
                    out += bytes([n]) + comp[i:i + n]
                    i += n
    return out


write("hdr", "flat_4x2.hdr", hdr(4, 2, False))
write("hdr", "rle_16x4.hdr", hdr(16, 4, True))
write("hdr", "rle_8x2.hdr", hdr(8, 2, True))
write("hdr", "signature_rgbe.hdr", hdr(8, 2, True, header=b"#?RGBE\nFORMAT=32-bit_rle_rgbe\n\n"))
write("hdr", "one_pixel.hdr", hdr(1, 1, False))


# --- C-ABI argument bytes -------------------------------------------------------------------
rng = random.Random(8)
for target in ["visibility", "scene_visibility", "shade"]:
    for i in range(12):
        n = rng.choice([16, 64, 200, 400, 800])
        write(target, "random_%02d" % i, bytes(rng.randrange(256) for _ in range(n)))
    # Mostly "usual" choices: bytes whose residues pick the valid branch of every decoder step.
    write(target, "usual", bytes([7, 40, 3] * 100))

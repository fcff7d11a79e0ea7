"""Independent facts about the USD files in shared/data/usd, computed with OpenUSD (pxr) and a
separate de Casteljau / basis evaluation in Python, for tests/io_usd.rs to hard-code.

Run from the repository root:  .venv/bin/python tests/usd/facts.py
"""
import math
import os

from pxr import Gf, Usd, UsdGeom

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "data", "usd")
TIME = Usd.TimeCode.Default()
SEGMENTS = 4  # UsdOptions::default().segments_per_span


def stage(name):
    return Usd.Stage.Open(os.path.join(DATA, name))


def zup(p):
    return (p[0], p[2], -p[1])


def bezier(p0, p1, p2, p3, t):
    lerp = lambda a, b: tuple(x + (y - x) * t for x, y in zip(a, b))
    a, b, c = lerp(p0, p1), lerp(p1, p2), lerp(p2, p3)
    d, e = lerp(a, b), lerp(b, c)
    return lerp(d, e)


def cubic(basis, c, t):
    if basis == "bspline":
        w = [(1 - t) ** 3 / 6, (3 * t**3 - 6 * t**2 + 4) / 6,
             (-3 * t**3 + 3 * t**2 + 3 * t + 1) / 6, t**3 / 6]
    else:  # catmullRom
        w = [(-t**3 + 2 * t**2 - t) / 2, (3 * t**3 - 5 * t**2 + 2) / 2,
             (-3 * t**3 + 4 * t**2 + t) / 2, (t**3 - t**2) / 2]
    return tuple(sum(w[k] * c[k][i] for k in range(4)) for i in range(3))


def tessellate(basis, ctype, cvs):
    """Nonperiodic curves only (what the shared files hold)."""
    if ctype == "linear":
        return list(cvs)
    out = []
    if basis == "bezier":
        spans = (len(cvs) - 4) // 3 + 1
        for s in range(spans):
            c = cvs[3 * s:3 * s + 4]
            for k in range(SEGMENTS + (1 if s == spans - 1 else 0)):
                out.append(bezier(*c, k / SEGMENTS))
    else:
        spans = len(cvs) - 3
        for s in range(spans):
            c = cvs[s:s + 4]
            for k in range(SEGMENTS + (1 if s == spans - 1 else 0)):
                out.append(cubic(basis, c, k / SEGMENTS))
    return out


def curves_facts(name):
    s = stage(name)
    up_z = UsdGeom.GetStageUpAxis(s) == "Z"
    xf = UsdGeom.XformCache(TIME)
    prims = curves = points_in = points_out = 0
    lo, hi = [math.inf] * 3, [-math.inf] * 3
    wmin, wmax = math.inf, -math.inf
    for prim in Usd.PrimRange.Stage(s, Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)):
        if not prim.IsA(UsdGeom.BasisCurves):
            continue
        c = UsdGeom.BasisCurves(prim)
        prims += 1
        counts = c.GetCurveVertexCountsAttr().Get()
        pts = c.GetPointsAttr().Get()
        widths = c.GetWidthsAttr().Get()
        if widths is not None:
            wmin, wmax = min(wmin, min(widths)), max(wmax, max(widths))
        m = xf.GetLocalToWorldTransform(prim)
        curves += len(counts)
        points_in += len(pts)
        first = 0
        for n in counts:
            cvs = [tuple(p) for p in pts[first:first + n]]
            first += n
            out = tessellate(str(c.GetBasisAttr().Get()), str(c.GetTypeAttr().Get()), cvs)
            points_out += len(out)
            for p in out:
                w = m.Transform(Gf.Vec3d(*p))
                w = zup(w) if up_z else tuple(w)
                lo = [min(a, b) for a, b in zip(lo, w)]
                hi = [max(a, b) for a, b in zip(hi, w)]
        segs = sum(c.ComputeSegmentCounts(TIME))
        print(f"  {prim.GetPath()}: {c.GetTypeAttr().Get()}/{c.GetBasisAttr().Get()} "
              f"curves {len(counts)} points {len(pts)} usd-segments {segs} "
              f"widths {None if widths is None else len(widths)} {c.GetWidthsInterpolation()}")
    print(f"{name}: upAxis {UsdGeom.GetStageUpAxis(s)}; {prims} BasisCurves prims, {curves} curves, "
          f"{points_in} points; tessellated ({SEGMENTS}/span) {points_out} points; widths "
          f"{wmin}..{wmax}; world bounds (+Y up) {lo} .. {hi}")


def camera_facts(name):
    s = stage(name)
    for prim in s.Traverse():
        if prim.IsA(UsdGeom.Camera):
            cam = UsdGeom.Camera(prim).GetCamera(TIME)
            m = UsdGeom.XformCache(TIME).GetLocalToWorldTransform(prim)
            print(f"{name}: {prim.GetPath()} hfov {cam.GetFieldOfView(Gf.Camera.FOVHorizontal)} "
                  f"vfov {cam.GetFieldOfView(Gf.Camera.FOVVertical)} deg; world matrix {m}; "
                  f"origin {m.Transform(Gf.Vec3d(0, 0, 0))}; forward {m.TransformDir(Gf.Vec3d(0, 0, -1))}; "
                  f"metersPerUnit {UsdGeom.GetStageMetersPerUnit(s)}")


def environment_facts(name):
    s = stage(name)
    xf = UsdGeom.XformCache(TIME)
    meshes = triangles = 0
    for prim in s.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            meshes += 1
            triangles += sum(max(k - 2, 0) for k in UsdGeom.Mesh(prim).GetFaceVertexCountsAttr().Get())
        if prim.GetTypeName() == "RectLight":
            m = xf.GetLocalToWorldTransform(prim)
            print(f"  {prim.GetPath()} w {prim.GetAttribute('inputs:width').Get()} "
                  f"h {prim.GetAttribute('inputs:height').Get()} "
                  f"intensity {prim.GetAttribute('inputs:intensity').Get()} "
                  f"centre {m.Transform(Gf.Vec3d(0, 0, 0))} emits {m.TransformDir(Gf.Vec3d(0, 0, -1))}")
    print(f"{name}: {meshes} meshes, {triangles} triangles (fan)")


curves_facts("pixar_tree_twigs_BasisCurves3.usda")
curves_facts("pixar_usdGeomExamples_basisCurves.usda")
curves_facts("pixar_testUsdImagingGLCurves_moreCurves.usda")
camera_facts("usdwg_shaderball_camera.usda")
environment_facts("usdwg_shaderball_environment_rectlights.usda")

from pxr import UsdLux  # noqa: E402

print("UsdLux.BlackbodyTemperatureAsRgb(3000) =", UsdLux.BlackbodyTemperatureAsRgb(3000))

"""The AO estimator against closed-form cases, its standard error against the spread across
seeds, determinism, and the Mitsuba "ao" integrator."""

import math

import numpy as np
import pytest

from aomitsuba.bake import ao, sampling
from aomitsuba.errors import AomitsubaError


def grid(nx, ny, x0, x1, y0, y1):
    """Triangulated rectangle in the z=0 plane: ([V,3], [T,3])."""
    xs, ys = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(y0, y1, ny), indexing="ij")
    v = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], 1)
    i = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = i[:-1, :-1].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel(), i[:-1, 1:].ravel()
    return v, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int32)


def merge(*meshes):
    vs, fs, off = [], [], 0
    for v, f in meshes:
        vs.append(v)
        fs.append(f + off)
        off += len(v)
    return np.concatenate(vs), np.concatenate(fs)


def scene_of(vertices, faces):
    s = ao.VertexScene(faces, len(vertices), "llvm_ad_rgb")
    s.set_vertices(vertices)
    return s.scene


def capped_sphere(theta, rings=96, segments=256):
    """Unit sphere about the origin without the cap of half-angle theta around +z."""
    polar = np.linspace(theta, math.pi, rings)
    az = np.linspace(0, 2 * math.pi, segments, endpoint=False)
    p, a = np.meshgrid(polar, az, indexing="ij")
    v = np.stack([np.sin(p) * np.cos(a), np.sin(p) * np.sin(a), np.cos(p)], -1).reshape(-1, 3)
    i = np.arange(rings * segments).reshape(rings, segments)
    j = np.roll(i, -1, axis=1)
    f = np.concatenate([np.stack([i[:-1], i[1:], j[1:]], -1).reshape(-1, 3),
                        np.stack([i[:-1], j[1:], j[:-1]], -1).reshape(-1, 3)])
    return v, f.astype(np.int32)


N_POINTS = 400  # copies of the query point, each with its own randomization


def mean_ao(scene, point, normal, spp, seed=0, **kw):
    """Average over N_POINTS independently keyed estimates at one point: (mean, its std error)."""
    p = np.tile(np.asarray(point, float), (N_POINTS, 1))
    n = np.tile(np.asarray(normal, float), (N_POINTS, 1))
    a, se = ao.point_ao(scene, p, n, spp, seed=seed, **kw)
    assert np.all((a >= 0) & (a <= 1))
    return a.mean(), math.sqrt(np.sum(se.astype(float) ** 2)) / N_POINTS, a, se


def test_open_plane_is_one():
    v, f = grid(11, 11, -10, 10, -10, 10)
    a, se = ao.vertex_ao(v, np.tile([0.0, 0, 1], (len(v), 1)), f, 64, variant="llvm_ad_rgb")
    assert np.all(a == 1.0) and np.all(se == 0.0)


@pytest.mark.parametrize("theta_deg", [30.0, 60.0])
def test_cap_opening_gives_sin_squared(theta_deg):
    theta = math.radians(theta_deg)
    scene = scene_of(*capped_sphere(theta))
    m, se_m, a, se = mean_ao(scene, [0, 0, 0], [0, 0, 1], 256, epsilon=1e-4)
    exact = math.sin(theta) ** 2
    # The inscribed 256-gon rim narrows the opening by a relative ~(pi/256)^2 only.
    assert abs(m - exact) < 4 * se_m + 2e-4, (m, exact, se_m)
    # Stratification: far below the independent-sample error sqrt(p(1-p)/spp).
    assert np.mean(np.abs(a - exact)) < 0.5 * math.sqrt(exact * (1 - exact) / 256)


def test_cap_independent_sampler_is_unbiased_too():
    theta = math.radians(45.0)
    scene = scene_of(*capped_sphere(theta))
    m, se_m, _, _ = mean_ao(scene, [0, 0, 0], [0, 0, 1], 64, sampler="independent", epsilon=1e-4)
    assert abs(m - 0.5) < 4 * se_m + 2e-4


def test_floor_wall_corner_is_half():
    floor = grid(3, 3, -100, 100, -100, 100)
    wv, wf = grid(3, 3, 0, 100, -100, 100)           # the wall: plane x = 0, z in [0, 100]
    wv = np.stack([np.zeros(len(wv)), wv[:, 1], wv[:, 0]], 1)
    scene = scene_of(*merge(floor, (wv, wf)))
    m, se_m, _, _ = mean_ao(scene, [1e-3, 0, 0], [0, 0, 1], 256, epsilon=1e-5)
    assert abs(m - 0.5) < 4 * se_m + 1e-4, (m, se_m)


def bumpy():
    """A heightfield with deep grooves: occlusion of every degree, for the error statistics."""
    v, f = grid(40, 40, -1, 1, -1, 1)
    v[:, 2] = 0.3 * np.sin(6 * v[:, 0]) * np.cos(5 * v[:, 1])
    n = np.zeros_like(v)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    return v, n / np.linalg.norm(n, axis=1, keepdims=True), f


@pytest.mark.parametrize("sampler", ["sobol", "independent"])
def test_std_error_matches_spread_across_seeds(sampler):
    v, n, f = bumpy()
    scene = ao.VertexScene(f, len(v), "llvm_ad_rgb")
    runs = [ao.vertex_ao(v, n, f, 128, seed=s, sampler=sampler, scene=scene) for s in range(12)]
    a = np.stack([r[0] for r in runs]).astype(float)
    se = np.stack([r[1] for r in runs]).astype(float)
    observed = a.var(axis=0, ddof=1)          # [V] spread across seeds
    reported = (se ** 2).mean(axis=0)         # [V] mean reported variance
    busy = observed.mean(), reported.mean()
    assert 0.85 < busy[0] / busy[1] < 1.15, busy
    # Per vertex too: where the estimator claims near-zero error, it really is near zero.
    calm = reported < 1e-6
    assert np.all(observed[calm] < 1e-5)


def test_same_seed_same_output_other_seed_differs():
    v, n, f = bumpy()
    scene = ao.VertexScene(f, len(v), "llvm_ad_rgb")
    a1, s1 = ao.vertex_ao(v, n, f, 64, seed=7, frame_key=3, scene=scene)
    a2, s2 = ao.vertex_ao(v, n, f, 64, seed=7, frame_key=3)        # fresh scene, same result
    a3, _ = ao.vertex_ao(v, n, f, 64, seed=8, frame_key=3, scene=scene)
    a4, _ = ao.vertex_ao(v, n, f, 64, seed=7, frame_key=4, scene=scene)
    assert np.array_equal(a1, a2) and np.array_equal(s1, s2)
    assert not np.array_equal(a1, a3) and not np.array_equal(a1, a4)


def test_sobol_net_is_stratified():
    x, y = sampling.sobol_net(256)
    cells = (x >> 28).astype(int) * 16 + (y >> 28).astype(int)    # 16 x 16 squares
    assert len(np.unique(cells)) == 256
    cells = (x >> 24).astype(int) * 1 + 0 * y                       # 256 x 1 strips
    assert len(np.unique(cells)) == 256


def test_scrambled_net_stays_stratified():
    """Owen scrambling keeps the (0,m,2)-net: for every key, each replicate's 256 points
    fill all 16 x 16 squares and all 256 vertical strips; different keys give different points."""
    import drjit as dr
    import mitsuba as mi
    ao.resolve_variant("llvm_ad_rgb")
    n, keys = 256, 5
    j = dr.arange(mi.UInt32, 2 * n * keys) % (2 * n)                  # 2 replicates per key
    key = dr.arange(mi.UInt32, 2 * n * keys) // (2 * n) * 7919 + 11
    u = sampling.sample_2d("sobol", j, n, key)
    x, y = u.x.numpy().reshape(keys, 2, n), u.y.numpy().reshape(keys, 2, n)
    for k in range(keys):
        for r in range(2):
            assert len(np.unique((x[k, r] * 16).astype(int) * 16 + (y[k, r] * 16).astype(int))) == n
            assert len(np.unique((x[k, r] * n).astype(int))) == n
            assert len(np.unique((y[k, r] * n).astype(int))) == n
    assert not np.allclose(x[0, 0], x[1, 0]) and not np.allclose(x[0, 0], x[0, 1])
    assert abs(x.mean() - 0.5) < 0.01 and abs(y.mean() - 0.5) < 0.01


@pytest.mark.parametrize("kw, match", [
    (dict(spp=0), "spp must be a positive multiple"),
    (dict(spp=30), "spp must be a positive multiple"),
    (dict(spp=64, sampler="halton"), "unknown sampler"),
    (dict(spp=64, replicates=1), r"replicates must be in \[2, "),
])
def test_bad_settings_raise(kw, match):
    v, n, f = bumpy()
    with pytest.raises(AomitsubaError, match=match):
        ao.vertex_ao(v, n, f, **kw)


def test_unknown_variant_raises():
    with pytest.raises(AomitsubaError, match="unknown Mitsuba variant"):
        ao.resolve_variant("llvm_ad_nonsense")


def test_integrator_floor_next_to_wall():
    """Looking straight down on a floor beside a wall of height h (long in y): at distance d
    from the wall AO = 1 - (1 - d / sqrt(d^2 + h^2)) / 2 (one minus the wall's view factor)."""
    import mitsuba as mi
    ao.resolve_variant("llvm_ad_rgb")
    h, res = 0.5, 24
    T = mi.ScalarTransform4f
    scene = mi.load_dict({
        "type": "scene",
        "floor": {"type": "rectangle", "to_world": T().scale([50, 50, 1])},
        "wall": {"type": "rectangle",  # plane x = 0, z in [0, h]
                 "to_world": T().translate([0, 0, h / 2]) @ T().rotate([0, 1, 0], 90) @ T().scale([h / 2, 50, 1])},
        "sensor": {"type": "orthographic",  # sees x, y in [0.02, 2.02] x [-1, 1]
                   "to_world": T().look_at(origin=[1.02, 0, 10], target=[1.02, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res, "height": res, "pixel_format": "rgba",
                            "rfilter": {"type": "box"}},
                   "sampler": {"type": "stratified", "sample_count": 1, "jitter": False}},
    })
    img = np.array(mi.render(scene, integrator=mi.load_dict({"type": "ao", "samples": 256, "epsilon": 1e-5})))
    pos = np.array(mi.render(scene, integrator=mi.load_dict({"type": "aov", "aovs": "p:position"})))
    assert img.shape == (res, res, 5)                 # RGBA + the std_error AOV
    assert np.all(img[..., 3] == 1.0)                 # every pixel sees the floor
    d = pos[..., 0]
    assert d.min() > 0.0 and abs(pos[..., 2]).max() < 1e-5
    exact = 1 - (1 - d / np.sqrt(d ** 2 + h ** 2)) / 2
    err, se = img[..., 0] - exact, img[..., 4]
    assert abs(err.mean()) < 4 * np.sqrt((se ** 2).sum()) / err.size + 1e-4
    assert 0.7 < np.sqrt(np.mean(err ** 2) / np.mean(se ** 2)) < 1.3   # honest per-pixel error


def test_integrator_marks_background():
    import mitsuba as mi
    ao.resolve_variant("llvm_ad_rgb")
    scene = mi.load_dict({
        "type": "scene", "ball": {"type": "sphere", "radius": 0.5},
        "sensor": {"type": "perspective", "fov": 40,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, -4, 0], target=[0, 0, 0], up=[0, 0, 1]),
                   "film": {"type": "hdrfilm", "width": 16, "height": 16, "pixel_format": "rgba",
                            "rfilter": {"type": "box"}}},
    })
    img = np.array(mi.render(scene, integrator=mi.load_dict({"type": "ao", "sample_count": 16})))
    assert img[0, 0, 3] == 0.0 and img[8, 8, 3] == 1.0
    assert img[8, 8, 0] == 1.0                        # a lone convex ball is unoccluded


def test_integrator_from_xml():
    import mitsuba as mi
    ao.resolve_variant("llvm_ad_rgb")
    scene = mi.load_string("""<scene version="3.0.0">
        <integrator type="ao"><integer name="samples" value="32"/><float name="max_distance" value="0.25"/></integrator>
        <shape type="rectangle"/>
        <shape type="sphere"><point name="center" x="0" y="0" z="0.5"/><float name="radius" value="0.3"/></shape>
        <sensor type="perspective"><float name="fov" value="50"/>
            <transform name="to_world"><lookat origin="0, -3, 2" target="0, 0, 0" up="0, 0, 1"/></transform>
            <film type="hdrfilm"><integer name="width" value="24"/><integer name="height" value="24"/>
                <string name="pixel_format" value="rgba"/><rfilter type="box"/></film></sensor>
    </scene>""")
    assert "samples=32" in str(scene.integrator()) and "max_distance=0.25" in str(scene.integrator())
    img = np.array(mi.render(scene))
    fg = img[..., 3] > 0
    assert fg.mean() > 0.2 and img[..., 0][fg].min() < 0.9 and img[..., 0][fg].max() == 1.0


def test_no_kernel_recompiled_across_frames():
    """Seeds and frame keys are opaque and the mesh is updated in place, so new frames (new
    positions, new keys) replay the cached estimator kernel instead of compiling it. (Small
    Mitsuba-internal update kernels may see a new buffer address and recompile; they are not
    checked.)"""
    import drjit as dr
    v, n, f = bumpy()
    scene = ao.VertexScene(f, len(v), "llvm_ad_rgb")
    ao.vertex_ao(v, n, f, 64, seed=1, frame_key=0, scene=scene)   # compiles
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()                                          # clear
        for key in (5, 6, 7):
            w = v + 0.01 * key * np.sin(7 * v[:, :1])
            ao.vertex_ao(w, n, f, 64, seed=key, frame_key=key, scene=scene)
        tracing = [k for k in dr.kernel_history()
                   if k.get("type") == dr.KernelType.JIT and k.get("size", 0) >= len(v) * 64]
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert len(tracing) == 3 and all(k.get("cache_hit") for k in tracing)

"""Adaptive sampling: fixed-bake samples per vertex, counts from the pilot alone, unbiased,
stored counts, resume and Dask identity, settings errors."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from aomitsuba.bake import adaptive as ad
from aomitsuba.bake import ao
from aomitsuba.bake.bake import bake
from aomitsuba.bake.dataset import Dataset
from aomitsuba.bake.distributed import connect, distributed_bake, identical
from aomitsuba.bake.scene import load_scene
from aomitsuba.character import load_character
from aomitsuba.errors import AomitsubaError
from aomitsuba.motion.retarget import skin
from aomitsuba.motion.synth import synthesize

SETTINGS = ad.Adaptive(0.01, 16, 256)
FRAMES, CHUNK = "0:12", 4


@pytest.fixture(scope="module")
def character():
    return load_character("procedural")


@pytest.fixture(scope="module")
def motion():
    return synthesize(frames=40, seed=3)


@pytest.fixture(scope="module")
def reference(tmp_path_factory, character, motion):
    out = tmp_path_factory.mktemp("adaptive") / "ds"
    bake(character, [motion], out, SETTINGS, frames=FRAMES, chunk_frames=CHUNK)
    return out


@pytest.fixture(scope="module")
def posed(character, motion):
    v, n = skin(character, motion, frames=[7])
    return v[0], n[0]


def test_each_vertex_gets_the_fixed_bakes_samples_at_its_count(character, posed):
    v, n = posed
    a, se, spp, rays = ad.adaptive_vertex_ao(v, n, character.faces, SETTINGS, seed=5, frame_key=7)
    assert set(np.unique(spp)) <= set(SETTINGS.levels) and len(np.unique(spp)) >= 3
    assert rays == character.n_vertices * SETTINGS.min_spp + spp.sum()
    for s in np.unique(spp):
        fa, fse = ao.vertex_ao(v, n, character.faces, int(s), seed=5, frame_key=7)
        m = spp == s
        np.testing.assert_array_equal(a[m], fa[m])
        np.testing.assert_array_equal(se[m], fse[m])


def test_counts_depend_on_the_pilot_only(character, posed):
    v, n = posed
    _, _, spp, _ = ad.adaptive_vertex_ao(v, n, character.faces, SETTINGS, seed=5, frame_key=7)
    _, pilot_se = ao.vertex_ao(v, n, character.faces, SETTINGS.min_spp, seed=5, frame_key=7 | ad.PILOT_BIT)
    avg = ad.ring_average(character.faces, character.n_vertices)
    np.testing.assert_array_equal(spp, ad.allocate(pilot_se, SETTINGS, avg))
    # a vertex whose (averaged) pilot error is already below the target keeps min_spp; the
    # predicted error at the count reaches the target, one level less would not
    var = avg @ pilot_se.astype(np.float64) ** 2
    pred = np.sqrt(var) * (SETTINGS.min_spp / spp) ** ad.RATE["sobol"]
    inner = spp < SETTINGS.max_spp
    assert np.all(pred[inner] <= SETTINGS.target_error * (1 + 1e-6))
    lower = spp > SETTINGS.min_spp
    assert np.all(np.sqrt(var[lower]) * (SETTINGS.min_spp / (spp[lower] / 2)) ** ad.RATE["sobol"]
                  > SETTINGS.target_error)


def test_unbiased_against_the_analytic_sphere_occlusion():
    """Points on a plane under a sphere wholly above their horizon: AO = 1 - cos(t) r^2 / d^2."""
    import mitsuba as mi
    ao.resolve_variant()
    r, h = 0.5, 1.0
    scene = mi.load_dict({"type": "scene", "ball": {"type": "sphere", "center": [0, 0, h], "radius": r}})
    x = np.linspace(0.0, 2.5, 4000)
    pts = np.stack([x, np.zeros_like(x), np.zeros_like(x)], 1).astype(np.float32)
    nrm = np.tile(np.float32([0, 0, 1]), (len(x), 1))
    d2 = x ** 2 + h ** 2
    exact = 1 - (h / np.sqrt(d2)) * r ** 2 / d2
    import scipy.sparse as sp
    band = sp.diags([np.ones(len(x) - abs(k)) for k in range(-3, 4)], list(range(-3, 4)), format="csr")
    average = sp.diags(1.0 / np.asarray(band.sum(1)).ravel()) @ band   # neighbours along the line
    a, se, spp, _ = ad.adaptive_point_ao(scene, pts, nrm, ad.Adaptive(0.004, 64, 2048), seed=1,
                                         frame_key=0, average=average)
    err = a.astype(np.float64) - exact
    assert len(np.unique(spp)) >= 3            # the stopping rule was exercised
    sem = err.std(ddof=1) / math.sqrt(len(err))
    assert abs(err.mean()) < 4 * sem, (err.mean(), sem)
    # honest per-point errors: RMS error matches the RMS reported standard error
    ratio = np.sqrt(np.mean(err ** 2)) / np.sqrt(np.mean(se.astype(np.float64) ** 2))
    assert 0.8 < ratio < 1.25, ratio


def test_dataset_stores_sample_counts(reference, character):
    ds = Dataset.open(reference)
    assert "sample_count" in ds.arrays
    counts = ds.sample_count
    assert counts.shape == (12, character.n_vertices)
    assert set(np.unique(counts)) <= set(SETTINGS.levels)
    info = ds.info()
    assert info["target_error"] == 0.01 and info["min_spp"] == 16 and info["max_spp"] == 256
    assert info["spp"] == 16
    assert math.isclose(info["samples"]["mean_spp"], counts.mean())
    assert math.isclose(sum(info["samples"]["share_by_spp"].values()), 1.0, abs_tol=1e-3)
    # the chunk markers count every ray, the pilot's included
    rays = sum(ds.chunk_stats(c)["rays"] for c in range(ds.n_chunks))
    assert rays == counts.sum() + counts.size * SETTINGS.min_spp


def test_fixed_bake_has_no_sample_counts(tmp_path, character, motion):
    bake(character, [motion], tmp_path / "ds", 16, frames="0:4", chunk_frames=CHUNK)
    ds = Dataset.open(tmp_path / "ds")
    assert "sample_count" not in ds.arrays and not ds.adaptive
    assert np.all(ds.sample_count == 16)
    assert ds.info()["target_error"] is None


def test_same_seed_same_result_and_resume(tmp_path, reference, character, motion):
    class Stop(Exception):
        pass

    def stop_after_first(p):
        if p.frames_this_run >= CHUNK:
            raise Stop

    out = tmp_path / "ds"
    with pytest.raises(Stop):
        bake(character, [motion], out, SETTINGS, frames=FRAMES, chunk_frames=CHUNK, progress=stop_after_first)
    assert 0 < int(Dataset.open(out).done_mask().sum()) < 12
    s = bake(character, [motion], out, SETTINGS, frames=FRAMES, chunk_frames=CHUNK)
    assert s.frames_baked < 12
    assert identical(reference, out)


def test_resume_refuses_other_sampling(reference, character, motion):
    with pytest.raises(AomitsubaError, match="target_error"):
        bake(character, [motion], reference, ad.Adaptive(0.02, 16, 256), frames=FRAMES, chunk_frames=CHUNK)
    with pytest.raises(AomitsubaError, match="other settings"):
        bake(character, [motion], reference, 16, frames=FRAMES, chunk_frames=CHUNK)


def test_dask_workers_bake_the_same_dataset(tmp_path, reference, character, motion):
    with connect(workers=2) as client:
        s = distributed_bake(character, [motion], tmp_path / "ds", SETTINGS, frames=FRAMES,
                             chunk_frames=CHUNK, client=client)
    assert not s.failed
    assert identical(reference, tmp_path / "ds")


@pytest.mark.parametrize("settings, message", [
    (ad.Adaptive(0.0, 16, 256), "target_error"), (ad.Adaptive(0.01, 12, 256), "power of two"),
    (ad.Adaptive(0.01, 16, 200), "max_spp must be min_spp"), (ad.Adaptive(0.01, 64, 65536), "at most"),
    (ad.Adaptive(float("nan"), 16, 256), "target_error")])
def test_bad_settings_are_refused(settings, message):
    with pytest.raises(AomitsubaError, match=message):
        settings.check(4)


def test_sampling_options():
    assert ad.sampling(64) == 64
    assert ad.sampling(None, 0.004, 64, 1024) == ad.Adaptive(0.004, 64, 1024)
    for spp, e in ((None, None), (64, 0.004)):
        with pytest.raises(AomitsubaError, match="exactly one"):
            ad.sampling(spp, e)


def test_scene_file_target_error(tmp_path):
    base = 'character = "procedural"\n[[motions]]\nsynth = { frames = 4 }\n[bake]\n'
    (tmp_path / "a.toml").write_text(base + "target_error = 0.004\nmax_spp = 1024\n")
    b = load_scene(tmp_path / "a.toml").bake
    assert b["spp"] is None and b["target_error"] == 0.004 and b["max_spp"] == 1024
    (tmp_path / "b.toml").write_text(base + "target_error = 0.004\nspp = 64\n")
    with pytest.raises(AomitsubaError, match="b.toml.*not both"):
        load_scene(tmp_path / "b.toml")


def test_cli_bake_and_info(tmp_path):
    out = tmp_path / "ds"
    cmd = [sys.executable, "-m", "aomitsuba", "bake", "--character", "procedural", "--motion", "synth:5",
           "--out", str(out), "--target-error", "0.02", "--min-spp", "16", "--max-spp", "128"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "adaptive to 0.02" in p.stdout
    p = subprocess.run([sys.executable, "-m", "aomitsuba", "dataset", "info", str(out), "--json"],
                       capture_output=True, text=True)
    info = json.loads(p.stdout)
    assert info["samples"]["min_spp"] >= 16 and info["samples"]["max_spp"] <= 128
    bad = subprocess.run(cmd[:-8] + ["--out", str(tmp_path / "x"), "--target-error", "0.02", "--spp", "64"],
                         capture_output=True, text=True)
    assert bad.returncode == 1 and "exactly one" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "x").exists()


def test_scene_sampling():
    b = {"spp": 1024, "target_error": None, "min_spp": 64, "max_spp": 8192}
    assert ad.scene_sampling(b) == 1024 and ad.scene_sampling(b, 256) == 256
    b = {**b, "spp": None, "target_error": 0.004}
    assert ad.scene_sampling(b) == ad.Adaptive(0.004, 64, 8192)
    assert ad.scene_sampling(b, 128) == 128   # --spp overrides the scene's adaptive sampling


def test_corrupt_sample_counts_are_caught_and_rebaked(tmp_path, reference, character, motion):
    import shutil

    import zarr
    t = tmp_path / "ds"
    shutil.copytree(reference, t)
    g = zarr.open_group(str(t), mode="r+", zarr_format=3)
    g["sample_count"][5:6] = g["sample_count"][5:6] * 2   # still decodes, wrong counts
    ds = Dataset.open(t)
    assert ds.verify_arrays() == {1: ["sample_count"]}
    s = bake(character, [motion], t, SETTINGS, frames=FRAMES, chunk_frames=CHUNK)
    assert s.corrupt_chunks == (1,) and s.frames_baked == CHUNK
    assert identical(reference, t)


def test_validation_inputs_describe_an_adaptive_gt(tmp_path, reference):
    """The validation page names an adaptive GT as such (its ``spp`` is only the floor)."""
    from aomitsuba.cli import main as cli
    from aomitsuba.validate.inputs import load_inputs
    assert cli(["fit", str(reference), "--out", str(tmp_path / "m.npz"), "--method", "static"]) == 0
    inp = load_inputs(tmp_path / "m.npz", reference)
    mean = Dataset.open(reference).sample_count.mean()
    assert inp.gt_sampling == f"adaptive: {mean:.0f} spp on average, to a 0.01 standard error"

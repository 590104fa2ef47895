"""The resumable dataset: bake, resume after kill -9, extend, refuse mismatches, export."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from aomitsuba.bake.bake import bake, parse_frames
from aomitsuba.bake.dataset import Dataset
from aomitsuba.character import load_character
from aomitsuba.errors import AomitsubaError
from aomitsuba.motion.synth import synthesize

ARRAYS = ("ao", "std_error", "features", "rotations", "root_translation", "labels", "sequence",
          "frame_index", "source")


@pytest.fixture(scope="module")
def character():
    return load_character("procedural")


@pytest.fixture(scope="module")
def motions():
    return synthesize(frames=60, seed=0), synthesize(frames=30, seed=1)


def same(a: Dataset, b: Dataset):
    for k in ARRAYS:
        x, y = getattr(a, k), getattr(b, k)
        assert x.shape == y.shape and np.array_equal(x, y), k


def test_bake_reads_back(tmp_path, character, motions):
    s = bake(character, [motions[0]], tmp_path / "ds", spp=16, frames="0:20:2", chunk_frames=4)
    assert (s.frames_baked, s.chunks_baked, s.rays) == (10, 3, 10 * character.n_vertices * 16)
    ds = Dataset.open(tmp_path / "ds")
    assert ds.ao.shape == ds.std_error.shape == (10, character.n_vertices)
    assert ds.ao.dtype == np.float32 and np.all((ds.ao >= 0) & (ds.ao <= 1))
    assert np.all(ds.std_error >= 0) and ds.std_error.mean() > 0
    assert ds.features.shape == (10, 6 * (len(motions[0].joints) - 1))  # root left out
    np.testing.assert_array_equal(ds.frame_index, motions[0].frame_index[0:20:2])
    np.testing.assert_array_equal(ds.labels, motions[0].labels[0:20:2])
    np.testing.assert_array_equal(ds.rotations, motions[0].rotations[0:20:2])
    info = ds.info()
    assert info["frames"] == 10 and info["vertices"] == character.n_vertices
    assert info["character_hash"] == character.content_hash and info["spp"] == 16
    assert info["sampler"] == "sobol" and ds.verify() == []


def test_frames_agree_with_direct_estimate(tmp_path, character, motions):
    """A stored frame is vertex_ao of the skinned pose, keyed by its dataset frame number."""
    from aomitsuba.bake.ao import mesh_epsilon, vertex_ao
    from aomitsuba.motion.retarget import skin
    bake(character, [motions[0]], tmp_path / "ds", spp=16, frames="5:9", chunk_frames=4)
    ds = Dataset.open(tmp_path / "ds")
    v, n = skin(character, motions[0], frames=[7])
    a, se = vertex_ao(v[0], n[0], character.faces, 16, seed=0, frame_key=2,
                      epsilon=mesh_epsilon(character.vertices))
    np.testing.assert_array_equal(ds.ao[2], a.astype(np.float16).astype(np.float32))
    np.testing.assert_array_equal(ds.std_error[2], se.astype(np.float16).astype(np.float32))


def _cli(*args):
    return [sys.executable, "-m", "aomitsuba", *map(str, args)]


def test_kill_and_resume_equals_uninterrupted(tmp_path, character, motions):
    m = tmp_path / "m.npz"
    motions[0].save(m)
    args = ("bake", "--character", "procedural", "--motion", m, "--frames", "0:48", "--spp", 128,
            "--chunk-frames", 4, "--out", tmp_path / "killed")
    p = subprocess.Popen(_cli(*args), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    done = tmp_path / "killed" / "done"
    deadline = time.time() + 120
    while time.time() < deadline and (not done.is_dir() or len(os.listdir(done)) < 2):
        time.sleep(0.02)
    p.send_signal(signal.SIGKILL)
    p.wait()
    partial = Dataset.open(tmp_path / "killed")
    n_done = int(partial.done_mask().sum())
    assert 0 < n_done < 48, "the kill should land mid-bake"
    assert partial.ao.shape[0] == n_done and partial.verify() == []
    r = subprocess.run(_cli(*args), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert f"baked {48 - n_done} frames" in r.stdout
    bake(character, [motions[0]], tmp_path / "whole", spp=128, frames="0:48", chunk_frames=4)
    same(Dataset.open(tmp_path / "killed"), Dataset.open(tmp_path / "whole"))


def test_chunk_without_marker_is_rebaked(tmp_path, character, motions):
    out = tmp_path / "ds"
    bake(character, [motions[0]], out, spp=16, frames="0:12", chunk_frames=4)
    before = Dataset.open(out).ao
    (out / "done" / "00000001.json").unlink()         # as if killed after writing chunk 1's arrays
    ds = Dataset.open(out, "r+")
    ds._group["ao"][4:8] = 0.0                        # ... half-written garbage
    assert ds.pending_chunks() == [1] and ds.ao.shape[0] == 8
    s = bake(character, [motions[0]], out, spp=16, frames="0:12", chunk_frames=4)
    assert s.chunks_baked == 1
    np.testing.assert_array_equal(Dataset.open(out).ao, before)


def test_extend_with_motions_equals_one_bake(tmp_path, character, motions):
    a, b = motions
    bake(character, [a], tmp_path / "ext", spp=16, frames="0:10", chunk_frames=4)
    s = bake(character, [a, b], tmp_path / "ext", spp=16, frames="0:10", chunk_frames=4)
    # frames 8..9 share chunk 2 with b's first frames: that chunk is re-baked
    assert s.frames_baked == 12 and s.chunks_baked == 3
    bake(character, [a, b], tmp_path / "one", spp=16, frames="0:10", chunk_frames=4)
    same(Dataset.open(tmp_path / "ext"), Dataset.open(tmp_path / "one"))
    ds = Dataset.open(tmp_path / "ext")
    assert len(set(ds.sequence[:10]) & set(ds.sequence[10:])) == 0   # sequence ids stay unique
    assert [m["count"] for m in ds.info()["motions"]] == [10, 10]


def test_other_character_or_settings_refused(tmp_path, character, motions):
    out = tmp_path / "ds"
    bake(character, [motions[0]], out, spp=16, frames="0:4", chunk_frames=4)
    other = dataclasses.replace(character, name="other", vertices=character.vertices * 1.01)
    with pytest.raises(AomitsubaError, match="dataset holds character 'procedural'"):
        bake(other, [motions[0]], out, spp=16, frames="0:4")
    with pytest.raises(AomitsubaError, match="spp=16 here, 32 asked"):
        bake(character, [motions[0]], out, spp=32, frames="0:4")
    with pytest.raises(AomitsubaError, match="seed=0 here, 5 asked"):
        bake(character, [motions[0]], out, spp=16, seed=5, frames="0:4")


@pytest.mark.parametrize("spec, match", [
    ("0:100", "out of range"), ("5:5", "selects nothing"), ("0:10:0", "selects nothing"),
    ("a:b", "integers"), ("1:2:3:4", "not A:B:S"), ("70", "out of range")])
def test_bad_frames(spec, match):
    with pytest.raises(AomitsubaError, match=match):
        parse_frames(spec, 60, "motion x")


def test_parse_frames():
    np.testing.assert_array_equal(parse_frames("10:20:5", 60, "m"), [10, 15])
    np.testing.assert_array_equal(parse_frames(":3", 60, "m"), [0, 1, 2])
    np.testing.assert_array_equal(parse_frames("7", 60, "m"), [7])


def test_cli_errors_are_one_line(tmp_path, character, motions):
    bake(character, [motions[0]], tmp_path / "ds", spp=16, frames="0:4")
    cases = [
        (("bake", "--character", "nobody", "--motion", "synth:10", "--spp", 16, "--out", tmp_path / "x"),
         "unknown character"),
        (("bake", "--character", "procedural", "--motion", tmp_path / "none.npz", "--spp", 16,
          "--out", tmp_path / "x"), "no such motion file"),
        (("bake", "--character", "procedural", "--motion", "synth:10", "--frames", "0:50", "--spp", 16,
          "--out", tmp_path / "x"), "out of range"),
        (("bake", "--character", "procedural", "--motion", "synth:10", "--spp", 0, "--out", tmp_path / "x"),
         "spp must be a positive multiple"),
        (("dataset", "info", tmp_path / "nothing"), "no such dataset"),
    ]
    for args, match in cases:
        r = subprocess.run(_cli(*args), capture_output=True, text=True)
        assert r.returncode == 1, (args, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and match in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "x").exists()


def test_cli_info_and_export(tmp_path, character, motions):
    bake(character, [motions[0]], tmp_path / "ds", spp=16, frames="0:6", chunk_frames=4)
    r = subprocess.run(_cli("dataset", "info", tmp_path / "ds", "--json"), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert (info["frames"], info["vertices"], info["spp"], info["sampler"]) == \
        (6, character.n_vertices, 16, "sobol")
    assert info["character_hash"] == character.content_hash and sum(info["classes"].values()) == 6
    out = tmp_path / "x.npz"
    r = subprocess.run(_cli("dataset", "export", tmp_path / "ds", "--out", out), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    with np.load(out, allow_pickle=False) as z:
        assert z["ao"].dtype == np.float32 and z["ao"].shape == (6, character.n_vertices)
        assert z["std_error"].dtype == np.float32 and z["features"].dtype == np.float32
        assert z["features"].shape[0] == 6 and z["frame_index"].tolist() == list(range(6))
        assert z["labels"].dtype.kind == "U" and len(z["labels"]) == 6
        assert json.loads(str(z["attrs"]))["character_hash"] == character.content_hash
    # the model stage's loader reads both forms alike
    from aomitsuba.model.data import load_training_data
    f1, a1, *_ = load_training_data(out)
    f2, a2, *_ = load_training_data(tmp_path / "ds")
    assert np.array_equal(a1, a2) and np.array_equal(f1, f2)


def test_open_rejects_non_datasets(tmp_path):
    with pytest.raises(AomitsubaError, match="no such dataset"):
        Dataset.open(tmp_path)
    (tmp_path / "zarr.json").write_text("{not json")
    with pytest.raises(AomitsubaError, match="unreadable dataset"):
        Dataset.open(tmp_path)


def test_ground_plane_occludes_below_and_adds_root_height(tmp_path, character, motions):
    """An infinite floor hides every downward direction, at any distance: AO only drops, and
    upward-facing vertices above the floor keep theirs."""
    from aomitsuba.motion.retarget import skin
    bake(character, [motions[0]], tmp_path / "g", spp=32, frames="0:4", ground=True)
    bake(character, [motions[0]], tmp_path / "n", spp=32, frames="0:4")
    g, n = Dataset.open(tmp_path / "g"), Dataset.open(tmp_path / "n")
    assert g.features.shape[1] == n.features.shape[1] + 7  # root tilt (6D) and height
    assert g.attrs["ground"] is True
    se = np.sqrt(g.std_error ** 2 + n.std_error ** 2)
    assert np.mean(g.ao <= n.ao + 3 * se + 1e-3) > 0.999
    v, nrm = skin(character, motions[0], frames=range(4))
    # The floor can hide at most the part of the hemisphere below the horizon, (1 - n_z) / 2
    # of it (cosine-weighted); an unoccluded vertex loses exactly that.
    below = (1 - nrm[..., 2]) / 2
    drop = n.ao - g.ao
    assert np.mean(drop - below) < 3 * np.sqrt(np.sum(se ** 2)) / se.size + 1e-3
    side = np.abs(nrm[..., 2]) < 0.1
    assert drop[side].mean() > 0.3


def test_old_feature_version_is_recomputed_and_upgraded(tmp_path, character, motions):
    """A dataset baked under feature version 1 (root tilt kept) reads with today's features,
    refuses to grow until `dataset upgrade` rewrites them, then grows like a fresh bake."""
    from aomitsuba.motion.features import remove_heading
    out = tmp_path / "old"
    bake(character, [motions[0]], out, spp=16, frames="0:6", chunk_frames=4)
    current = Dataset.open(out).features
    ds = Dataset.open(out, "r+")
    r = ds.rotations.astype(np.float64)
    r[:, 0] = remove_heading(r[:, 0])
    v1 = np.swapaxes(r[..., :2], -1, -2).reshape(len(r), -1).astype(np.float32)
    arr = ds._group["features"]
    arr.resize((arr.shape[0], v1.shape[1]))
    arr[:6] = v1
    ds._update_attrs({"feature_version": 1, "feature_dim": v1.shape[1]})
    np.testing.assert_array_equal(Dataset.open(out).features, current)
    with pytest.raises(AomitsubaError, match="feature_version=1 here, 2 asked.*dataset upgrade"):
        bake(character, [motions[0], motions[1]], out, spp=16, frames="0:6", chunk_frames=4)
    r = subprocess.run(_cli("dataset", "upgrade", out), capture_output=True, text=True)
    assert r.returncode == 0 and "from version 1 to 2" in r.stdout
    d = Dataset.open(out)
    assert d.attrs["feature_version"] == 2 and d.attrs["feature_dim"] == current.shape[1]
    np.testing.assert_array_equal(d._read("features"), current)
    bake(character, [motions[0], motions[1]], out, spp=16, frames="0:6", chunk_frames=4)
    bake(character, [motions[0], motions[1]], tmp_path / "one", spp=16, frames="0:6", chunk_frames=4)
    same(Dataset.open(out), Dataset.open(tmp_path / "one"))
    r = subprocess.run(_cli("dataset", "upgrade", out), capture_output=True, text=True)
    assert "already at version 2" in r.stdout

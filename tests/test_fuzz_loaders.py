"""Fuzzing the file loaders (hypothesis): whatever the bytes, a loader returns a valid object or
raises AomitsubaError (the CLI's one-line error); never another exception, never a hang.

Each loader gets mutations of a valid file: bytes flipped, truncated, spliced with random
bytes, and text tokens replaced (numbers by huge/NaN/negative ones, names by other names).
"""

import json
import shutil
import tempfile
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

hyp = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st

from aomitsuba.errors import AomitsubaError  # noqa: E402

FUZZ = settings(max_examples=150, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

mutation = st.one_of(
    st.tuples(st.just("flip"), st.integers(0, 10**9), st.integers(1, 255)),
    st.tuples(st.just("truncate"), st.integers(0, 10**9), st.just(0)),
    st.tuples(st.just("splice"), st.integers(0, 10**9), st.binary(min_size=1, max_size=12)),
    st.tuples(st.just("token"), st.integers(0, 10**9),
              st.sampled_from(["nan", "-1", "1e400", "0", "", "[", "{", '"', "Hips", "99999999999", "-0.0"])),
)


def _mutate(data: bytes, muts) -> bytes:
    b = bytearray(data)
    for kind, pos, arg in muts:
        if not b:
            break
        i = pos % len(b)
        if kind == "flip":
            b[i] ^= arg
        elif kind == "truncate":
            del b[i:]
        elif kind == "splice":
            b[i:i] = arg
        else:  # replace the whitespace-delimited token at i
            lo = max(b.rfind(b" ", 0, i), b.rfind(b"\n", 0, i)) + 1
            hi = min([j for j in (b.find(b" ", i), b.find(b"\n", i)) if j >= 0] or [len(b)])
            b[lo:hi] = arg.encode()
    return bytes(b)


def _check(loader, path: Path):
    try:
        loader(path)
    except AomitsubaError as e:
        assert "\n" not in str(e).strip()


def _fuzz_file(loader, name: str, data: bytes, muts, extra=None):
    d = Path(tempfile.mkdtemp())
    try:
        for n, content in (extra or {}).items():
            (d / n).write_bytes(content)
        (d / name).write_bytes(_mutate(data, muts))
        _check(loader, d / name)
    finally:
        shutil.rmtree(d, ignore_errors=True)


BVH = resources.files("aomitsuba.motion").joinpath("data/cc_base_tpose.bvh").read_bytes()


@FUZZ
@given(st.lists(mutation, min_size=1, max_size=3))
def test_bvh_reader(muts):
    from aomitsuba.motion.bvh import read_bvh
    _fuzz_file(read_bvh, "m.bvh", BVH, muts)


@FUZZ
@given(st.lists(mutation, min_size=1, max_size=3), st.sampled_from([".json", ".toml"]))
def test_joint_map(muts, suffix):
    from aomitsuba.motion.jointmap import load_joint_map
    text = json.dumps({"CC_Base_Hip": "Hips", "CC_Base_Spine01": "LowerBack"}) if suffix == ".json" \
        else 'CC_Base_Hip = "Hips"\nCC_Base_Spine01 = "LowerBack"\n'
    _fuzz_file(load_joint_map, "map" + suffix, text.encode(), muts)


def _character_files() -> dict:
    rig = {"Hips": {"parent": "", "roll": 0.0, "head": {"default_position": [0, 0, 0]},
                    "tail": {"default_position": [0, 0, 0.5]}},
           "Spine": {"parent": "Hips", "roll": 0.0, "head": {"default_position": [0, 0, 0.5]},
                     "tail": {"default_position": [0, 0, 1.0]}}}
    return {"c.obj": b"v 0 0 0\nv 1 0 0\nv 0 10 0\nv 1 10 0\ng body\nf 1 2 4 3\n",
            "rig.json": json.dumps(rig).encode(),
            "w.json": json.dumps({"weights": {"Hips": [[0, 1.0], [1, 1.0]], "Spine": [[2, 1.0], [3, 1.0]]}}).encode(),
            "me.toml": b'obj = "c.obj"\nrig = "rig.json"\nweights = "w.json"\n'}


@FUZZ
@given(st.lists(mutation, min_size=1, max_size=3), st.sampled_from(["me.toml", "c.obj", "rig.json", "w.json"]))
def test_character_files(muts, target):
    from aomitsuba.character.makehuman import load_character_file
    files = _character_files()
    d = Path(tempfile.mkdtemp())
    try:
        for n, content in files.items():
            (d / n).write_bytes(_mutate(content, muts) if n == target else content)
        _check(load_character_file, d / "me.toml")
    finally:
        shutil.rmtree(d, ignore_errors=True)


@pytest.fixture(scope="module")
def model_files(tmp_path_factory):
    from aomitsuba.export.aoz import save_aoz
    from aomitsuba.model import ClusteredAO
    from aomitsuba.model.io import save_model
    rng = np.random.default_rng(0)
    x = rng.normal(size=(60, 6)).astype(np.float32)
    ao = np.clip(0.5 + 0.1 * x[:, :1] @ rng.normal(size=(1, 20)), 0, 1).astype(np.float32)
    m = ClusteredAO(n_clusters=2, n_dims=2).fit(x, ao)
    d = tmp_path_factory.mktemp("fuzz")
    save_model(m, d / "m.npz")
    save_aoz(m, d / "m.aoz", "u8")
    return (d / "m.npz").read_bytes(), (d / "m.aoz").read_bytes()


@FUZZ
@given(st.lists(mutation, min_size=1, max_size=2), st.sampled_from(["npz", "aoz"]))
def test_model_and_aoz_loaders(model_files, muts, kind):
    from aomitsuba.model.io import load_model
    data = model_files[0] if kind == "npz" else model_files[1]
    _fuzz_file(load_model, "m." + kind, data, muts)

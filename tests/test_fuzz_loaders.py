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


# -- issue 34: declared sizes in glTF files and .npy headers inside .npz ---------------------------

SMALL_FUZZ = settings(max_examples=40, deadline=None, derandomize=True,
                      suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

_ODD = st.one_of(st.integers(-3, 40), st.sampled_from([10**9, 2**63, -(2**40), None, 1.5, "x", [], True]))
_FIELDS = st.sampled_from([
    ("accessors", "count"), ("accessors", "byteOffset"), ("accessors", "bufferView"),
    ("accessors", "componentType"), ("accessors", "type"),
    ("bufferViews", "byteOffset"), ("bufferViews", "byteLength"), ("bufferViews", "byteStride"),
    ("bufferViews", "buffer"), ("buffers", "byteLength"), ("buffers", "uri"),
    ("nodes", "children"), ("nodes", "mesh"), ("nodes", "skin"), ("skins", "joints"),
    ("skins", "inverseBindMatrices"), ("scenes", "nodes"), ("meshes", "primitives"),
])
_URIS = st.sampled_from(["/dev/zero", "../outside.bin", "data.bin", "sub", "%2e%2e/outside.bin", "", "data:,",
                         "data:application/octet-stream;base64,AAAA", "http://example.com/x.bin"])


@pytest.fixture(scope="module")
def gltf_doc(tmp_path_factory):
    import pygltflib as g
    from _gltf_builder import build
    d = tmp_path_factory.mktemp("fuzz_gltf")
    build(d / "c.glb")
    gl = g.GLTF2().load(str(d / "c.glb"))
    blob = gl.binary_blob()
    gl.buffers[0].uri = "data.bin"
    gl._glb_data = None
    gl.save_json(str(d / "c.gltf"))
    return json.loads((d / "c.gltf").read_text()), blob


@SMALL_FUZZ
@given(st.lists(st.tuples(_FIELDS, st.integers(0, 50), st.one_of(_ODD, _URIS, st.lists(st.integers(-2, 9),
                                                                                          max_size=4))),
                min_size=1, max_size=3))
def test_gltf_declared_sizes_and_graphs(gltf_doc, edits):
    """Edited accessors, bufferViews, buffers (sizes, URIs), nodes (children: cycles, bad
    indices), skins and scenes: the character and its animation load or raise AomitsubaError."""
    from aomitsuba.character.gltf import load_gltf
    from aomitsuba.motion.gltf import gltf_motion
    doc, blob = json.loads(json.dumps(gltf_doc[0])), gltf_doc[1]
    for (key, field), index, value in edits:
        items = doc.get(key) or []
        if items:
            items[index % len(items)][field] = value
    top = Path(tempfile.mkdtemp())
    d = top / "in"
    try:
        (d / "sub").mkdir(parents=True)
        (d / "data.bin").write_bytes(blob)
        (top / "outside.bin").write_bytes(blob)   # what "../outside.bin" would reach
        (d / "c.gltf").write_text(json.dumps(doc))
        _check(load_gltf, str(d / "c.gltf"))
        _check(lambda p: gltf_motion(str(p)), d / "c.gltf")
    finally:
        shutil.rmtree(top, ignore_errors=True)


@SMALL_FUZZ
@given(st.lists(st.integers(-2, 10**12), max_size=3), st.sampled_from(["<f4", "<f8", "|u1", ">i2", "|O", "V8", "<c16"]),
       st.integers(0, 64), st.sampled_from(["rotations.npy", "fps.npy", "format.npy"]))
def test_npy_headers_inside_npz(tmp_path_factory, shape, descr, n_bytes, member):
    """A member whose .npy header declares any shape and dtype over any bytes: the motion and
    model loaders load it or raise AomitsubaError, and never allocate what it declares."""
    import io
    import zipfile

    from aomitsuba.model.io import load_model
    from aomitsuba.motion import Motion
    buf = io.BytesIO()
    try:
        np.lib.format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": False, "shape": tuple(shape)})
    except ValueError:
        return
    d = Path(tempfile.mkdtemp())
    try:
        with zipfile.ZipFile(d / "m.npz", "w") as z:
            z.writestr("format.npy" if member != "format.npy" else "other.npy", b"")
            z.writestr(member, buf.getvalue() + b"\x01" * n_bytes)
        _check(Motion.load, d / "m.npz")
        _check(load_model, d / "m.npz")
    finally:
        shutil.rmtree(d, ignore_errors=True)


_ANIM_FIELDS = st.sampled_from([("samplers", "input"), ("samplers", "output"), ("samplers", "interpolation"),
                                ("channels", "sampler"), ("channels", "target")])
_ANIM_VALUES = st.one_of(st.integers(-2, 30), st.sampled_from([None, "STEP", "CUBICSPLINE", "SPLINE", 2**40,
                                                               {"node": 99, "path": "rotation"},
                                                               {"node": 2, "path": "scale"},
                                                               {"node": 0, "path": "weights"}]))


@SMALL_FUZZ
@given(st.lists(st.tuples(_ANIM_FIELDS, st.integers(0, 5), _ANIM_VALUES), min_size=1, max_size=3),
       st.binary(min_size=4, max_size=4), st.integers(0, 10**6))
def test_gltf_animations(gltf_doc, edits, word, at):
    """Edited animation samplers and channels, and a 4-byte word of the buffer overwritten
    (key times, values, matrices): the animation imports or raises AomitsubaError."""
    from aomitsuba.motion.gltf import gltf_motion
    doc, blob = json.loads(json.dumps(gltf_doc[0])), bytearray(gltf_doc[1])
    anim = doc["animations"][0]
    for (key, field), index, value in edits:
        items = anim[key]
        items[index % len(items)][field] = value
    i = (at % (len(blob) // 4)) * 4
    blob[i:i + 4] = word
    d = Path(tempfile.mkdtemp())
    try:
        (d / "data.bin").write_bytes(bytes(blob))
        (d / "c.gltf").write_text(json.dumps(doc))
        _check(lambda p: gltf_motion(str(p)), d / "c.gltf")
    finally:
        shutil.rmtree(d, ignore_errors=True)

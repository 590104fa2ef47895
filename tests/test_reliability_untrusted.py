"""Issue 34, item 2: untrusted files are read bounded. Declared sizes (zip members, .npy headers,
glTF accessors, bufferViews and buffers) are checked against the real file before anything is
allocated; glTF buffer URIs stay inside the file's folder; node graphs are trees; key times
are finite and bounded; FIFOs are refused, never read; flags are range-checked."""

import io
import json
import os
import subprocess
import sys
import zipfile

import numpy as np
import pygltflib as g
import pytest
from _gltf_builder import build

from aomitsuba import bounded
from aomitsuba.errors import AomitsubaError


def _npz(path, **members):
    """A zip of raw members (bytes) or arrays (saved as .npy)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, value in members.items():
            if isinstance(value, np.ndarray):
                buf = io.BytesIO()
                np.save(buf, value)
                value = buf.getvalue()
            z.writestr(name, value)
    return path


def _huge_header(shape=(10**12,)) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f4", "fortran_order": False, "shape": shape})
    return buf.getvalue() + b"\0" * 64


def _loaders():
    from aomitsuba.model.io import load_model
    from aomitsuba.motion import Motion
    return {"model": load_model, "motion": Motion.load}


@pytest.mark.parametrize("kind", ["model", "motion"])
def test_npy_header_declaring_a_huge_shape_is_refused_before_allocating(tmp_path, kind):
    p = _npz(tmp_path / "x.npz", **{"format.npy": np.array("aomitsuba-motion"), "rotations.npy": _huge_header()})
    with pytest.raises(AomitsubaError, match=r"rotations.npy: declares shape \[1000000000000\] of float32"):
        _loaders()[kind](p)


def test_npz_zip_bomb_and_total_size_limit(tmp_path, monkeypatch):
    p = _npz(tmp_path / "b.npz", **{"a.npy": np.zeros(1 << 18, np.float32)})   # 1 MiB of zeros, ~1 kB packed
    bounded.check_npz(p)                                                    # fine by default
    monkeypatch.setattr(bounded, "RATIO_FROM", 1 << 16)
    with pytest.raises(AomitsubaError, match="a zip bomb"):
        bounded.check_npz(p)
    monkeypatch.setattr(bounded, "RATIO_FROM", bounded.DEFAULT_MAX_BYTES)
    monkeypatch.setenv("AOMITSUBA_MAX_BYTES", str(1 << 19))
    with pytest.raises(AomitsubaError, match=r"over the limit of 524,288 \(\$AOMITSUBA_MAX_BYTES\)"):
        _loaders()["model"](p)
    monkeypatch.setenv("AOMITSUBA_MAX_BYTES", "lots")
    with pytest.raises(AomitsubaError, match="AOMITSUBA_MAX_BYTES: must be a positive integer"):
        bounded.max_bytes()


def test_aoz_member_headers_and_manifest_are_bounded(tmp_path):
    from aomitsuba.export.aoz import FORMAT, read_aoz
    manifest = {"format": FORMAT, "schema_version": 3, "model": {}, "sizes": {}, "quantization": {},
                "arrays": {"x": {"file": "x.npy", "dtype": "float32", "shape": [10**12], "sha256": "0"}}}
    p = _npz(tmp_path / "m.aoz", **{"manifest.json": json.dumps(manifest), "x.npy": _huge_header()})
    with pytest.raises(AomitsubaError, match=r"array 'x': declares shape \[1000000000000\]"):
        read_aoz(p)
    p = _npz(tmp_path / "deep.aoz", **{"manifest.json": "[" * 100000 + "]" * 100000})
    with pytest.raises(AomitsubaError, match="nested too deeply"):
        read_aoz(p)
    p = _npz(tmp_path / "big.aoz", **{"manifest.json": b" " * (2 << 20)})
    with pytest.raises(AomitsubaError, match="manifest.json declares 2,097,152 bytes"):
        read_aoz(p)


def test_fifo_inputs_are_refused_not_read(tmp_path):
    fifo = tmp_path / "m.npz"
    os.mkfifo(fifo)
    for kind, loader in _loaders().items():
        with pytest.raises(AomitsubaError, match="not a regular file"):
            loader(fifo)
    from aomitsuba.export.aoz import read_aoz
    os.mkfifo(tmp_path / "m.aoz")
    with pytest.raises(AomitsubaError, match="not a regular file"):
        read_aoz(tmp_path / "m.aoz")
    from aomitsuba.character.gltf_file import GltfFile
    os.mkfifo(tmp_path / "c.glb")
    with pytest.raises(AomitsubaError, match="not a regular file"):
        GltfFile(tmp_path / "c.glb")


# -- glTF ------------------------------------------------------------------------------------------

def _edited(tmp_path, edit, name="c.gltf", external=True):
    """The test character as a .gltf with an external buffer ``data.bin``, edited by
    ``edit(gl, folder)`` (which may write more files)."""
    src = tmp_path / "src.glb"
    if not src.exists():
        build(src)
    gl = g.GLTF2().load(str(src))
    folder = tmp_path / "in"
    folder.mkdir(exist_ok=True)
    if external:
        (folder / "data.bin").write_bytes(gl.binary_blob())
        gl.buffers[0].uri = "data.bin"
        gl._glb_data = None
    edit(gl, folder)
    out = folder / name
    gl.save_json(str(out))
    return out


def _load(path):
    from aomitsuba.character.gltf import load_gltf
    return load_gltf(str(path))


def test_the_unedited_external_buffer_character_loads(tmp_path):
    ch = _load(_edited(tmp_path, lambda gl, f: None))
    assert ch.n_vertices > 0


@pytest.mark.parametrize("uri, problem", [
    ("/dev/zero", "must be a relative path"),
    ("../../../../etc/hostname", "must be a relative path"),
    ("%2E%2E/secret.bin", "must be a relative path"),
    ("file:///etc/hostname", "must be a relative path"),
    ("sub", "is a folder"),
    ("link.bin", "leads outside"),
    ("fifo.bin", "not a regular file"),
    ("short.bin", "declares"),
    ("missing.bin", "no such buffer 0 file"),
])
def test_buffer_uris_stay_inside_the_folder_and_are_regular_files(tmp_path, uri, problem):
    (tmp_path / "secret.bin").write_bytes(b"\0" * 100000)

    def edit(gl, folder):
        (folder / "sub").mkdir(exist_ok=True)
        (folder / "short.bin").write_bytes(b"\0" * 10)
        if not (folder / "link.bin").exists():
            (folder / "link.bin").symlink_to(tmp_path / "secret.bin")
            os.mkfifo(folder / "fifo.bin")
        gl.buffers[0].uri = uri
    with pytest.raises(AomitsubaError, match=problem) as e:
        _load(_edited(tmp_path, edit))
    assert "\n" not in str(e.value)


def _prim0(gl, **fields):
    """Set ``fields`` on every attribute accessor of mesh 0's primitive 0 (they share a count)."""
    for a in vars(gl.meshes[0].primitives[0].attributes).values():
        if a is not None:
            for k, v in fields.items():
                setattr(gl.accessors[a], k, v)


@pytest.mark.parametrize("edit, problem", [
    (lambda gl: _prim0(gl, count=10**9, bufferView=None), "without a bufferView declares"),
    (lambda gl: _prim0(gl, count=10**9), "need [0-9,]+ bytes; its bufferView has"),
    (lambda gl: _prim0(gl, count=-3), "not a non-negative integer"),
    (lambda gl: setattr(gl.accessors[1], "count", 7), "attributes disagree on the vertex count"),
    (lambda gl: setattr(gl.skins[0], "joints", []), "joints must be a non-empty list"),
    (lambda gl: setattr(gl.nodes[5], "skin", 4), "node 5's skin is 4"),
    (lambda gl: setattr(gl.accessors[0], "byteOffset", 10**6), "bytes; its bufferView has"),
    (lambda gl: setattr(gl.bufferViews[0], "byteLength", 10**9), "lies outside its buffer"),
    (lambda gl: setattr(gl.accessors[0], "bufferView", 999), "accessor 0.s bufferView is 999"),
    (lambda gl: setattr(gl.buffers[0], "byteLength", 10**15), "declares byteLength"),
    (lambda gl: gl.nodes[3].children.append(1), "two parents|cycle"),
    (lambda gl: setattr(gl.nodes[3], "children", [4, 0]) or setattr(gl.scenes[0], "nodes", [5]), "cycle|two parents"),
    (lambda gl: gl.nodes[2].children.append(2), "own child"),
    (lambda gl: gl.nodes[1].children.append(99), "has child 99"),
    (lambda gl: setattr(gl.scenes[0], "nodes", [0, 77]), "names node 77"),
])
def test_declared_sizes_and_node_graphs_are_checked(tmp_path, edit, problem):
    with pytest.raises(AomitsubaError, match=problem) as e:
        _load(_edited(tmp_path, lambda gl, f: edit(gl)))
    assert "\n" not in str(e.value)


def _times(values):
    def edit(gl, folder):
        blob = bytearray((folder / "data.bin").read_bytes())
        acc = gl.accessors[gl.animations[0].samplers[0].input]
        bv = gl.bufferViews[acc.bufferView]
        raw = np.asarray(values, np.float32).tobytes()
        blob[bv.byteOffset:bv.byteOffset + len(raw)] = raw
        (folder / "data.bin").write_bytes(bytes(blob))
    return edit


@pytest.mark.parametrize("times, problem", [([0.0, 1e6], "keyframe times"), ([0.0, np.nan], "NaN or infinite"),
                                            ([-1.0, 1.0], "keyframe times"), ([1.0, 0.0], "keyframe times")])
def test_animation_key_times_are_finite_and_bounded(tmp_path, times, problem):
    from aomitsuba.bake.scene import load_motion
    path = _edited(tmp_path, _times(times))
    with pytest.raises(AomitsubaError, match=problem) as e:
        load_motion(f"{path}:Bend")
    assert "\n" not in str(e.value)


def test_nan_positions_are_refused(tmp_path):
    def edit(gl, folder):
        blob = bytearray((folder / "data.bin").read_bytes())
        bv = gl.bufferViews[gl.accessors[gl.meshes[0].primitives[0].attributes.POSITION].bufferView]
        blob[bv.byteOffset:bv.byteOffset + 4] = np.float32(np.nan).tobytes()
        (folder / "data.bin").write_bytes(bytes(blob))
    with pytest.raises(AomitsubaError, match="accessor 0 holds NaN or infinite values"):
        _load(_edited(tmp_path, edit))


def _overwrite(accessor, row, values):
    """An edit writing float32 ``values`` over element ``row`` of accessor ``accessor(gl)``."""
    def edit(gl, folder):
        blob = bytearray((folder / "data.bin").read_bytes())
        acc = gl.accessors[accessor(gl)]
        bv = gl.bufferViews[acc.bufferView]
        width = {"VEC4": 4, "MAT4": 16}[acc.type]
        raw = np.asarray(values, np.float32).ravel().tobytes()
        at = bv.byteOffset + (acc.byteOffset or 0) + (bv.byteStride or 4 * width) * row
        blob[at:at + len(raw)] = raw
        (folder / "data.bin").write_bytes(bytes(blob))
    return edit


def _weights(gl):
    return gl.meshes[0].primitives[0].attributes.WEIGHTS_0


def _ibm(gl):
    return gl.skins[0].inverseBindMatrices


def _matrix(m):
    return np.asarray(m, np.float32).T   # glTF stores matrices column by column


@pytest.mark.parametrize("edit, problem", [
    (_overwrite(_weights, 0, [1.5, -0.5]), "WEIGHTS_0 holds 1 negative weights .down to -0.5.; glTF requires"),
    (_overwrite(_ibm, 1, _matrix(np.diag([1, 1, 0, 1]))), "inverse bind matrix of joint 1 .'Middle'. is singular"),
    (_overwrite(_ibm, 0, np.zeros(16)), "inverse bind matrix of joint 0 .'Base'. is not affine"),
    (_overwrite(_ibm, 0, _matrix(np.diag([1e-9, 1, 1, 1]))), "joint 0 .'Base'. is singular"),
    (_overwrite(_ibm, 1, [np.nan] * 16), "accessor [0-9]+ holds NaN or infinite values"),
])
def test_negative_weights_and_bad_inverse_bind_matrices_are_refused(tmp_path, edit, problem):
    with pytest.raises(AomitsubaError, match=problem) as e:
        _load(_edited(tmp_path, edit))
    assert str(e.value).startswith(str(tmp_path / "in" / "c.gltf")) and "\n" not in str(e.value)


def test_a_singular_inverse_bind_matrix_of_an_unweighted_joint_changes_nothing(tmp_path):
    good = _load(_edited(tmp_path, lambda gl, f: None))
    ch = _load(_edited(tmp_path, _overwrite(_ibm, 2, np.zeros(16))))   # joint 2 (Tip) carries no weight
    np.testing.assert_array_equal(ch.vertices, good.vertices)


def test_animation_values_and_targets_are_checked(tmp_path):
    from aomitsuba.bake.scene import load_motion

    def bad_node(gl, folder):
        gl.animations[0].channels[0].target.node = 50
    with pytest.raises(AomitsubaError, match="animates node 50"):
        load_motion(f"{_edited(tmp_path, bad_node)}:Bend")

    def short(gl, folder):
        gl.accessors[gl.animations[0].samplers[0].output].count = 1
    with pytest.raises(AomitsubaError, match="1 values of width 4 for 2 keys"):
        load_motion(f"{_edited(tmp_path, short)}:Bend")


def test_a_node_cycle_does_not_hang_the_cli(tmp_path):
    path = _edited(tmp_path, lambda gl, f: gl.nodes[3].children.append(0) or setattr(gl.scenes[0], "nodes", [5]))
    r = subprocess.run([sys.executable, "-c", "import sys; from aomitsuba.cli import main; sys.exit(main(sys.argv[1:]))",
                        "pose", "--character", str(path), "--out", str(tmp_path / "o.obj")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "node graph" in r.stderr, r.stderr


# -- flags ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("args, problem", [
    (["--spp", "2147483648"], "spp must be at most"),
    (["--spp", "8", "--chunk-frames", "1000000"], "chunk_frames must be an integer in"),
    (["--spp", "8", "--chunk-frames", "0"], "chunk_frames must be an integer in"),
    (["--spp", "8", "--seed", "-1"], "seed must be an integer in"),
    (["--spp", "8", "--seed", "4294967296"], "seed must be an integer in"),
    (["--spp", "8", "--replicates", "100000"], "replicates must be in"),
])
def test_bake_flags_are_range_checked_before_anything_is_written(tmp_path, capsys, args, problem):
    from aomitsuba.cli import main
    out = tmp_path / "ds.zarr"
    assert main(["bake", "--character", "procedural", "--motion", "synth:4", "--out", str(out), *args]) == 1
    err = capsys.readouterr().err
    assert problem in err and err.count("\n") == 1
    assert not out.exists() and list(tmp_path.iterdir()) == []

"""The cases of ``scripts/reliability_sweep.py``: corruptions of a copied input (file, text,
model, motion and dataset corruptions) and the command lines they are tried with.

``cases(w)`` lists them for the artefacts ``reliability_sweep.build_base`` made in ``w``: each
a dict ``name, argv, src`` (the input to corrupt, ``{IN}`` in argv), ``corrupt`` (a function
of the copied input's path) and ``out`` (the output path that must not appear).
"""

from __future__ import annotations

import io
import json
import os
import shutil
from pathlib import Path


def _bytes(f):
    def go(p: Path):
        p.write_bytes(f(p.read_bytes()))
    return go


FILE_CORRUPTIONS = {
    "empty": _bytes(lambda b: b""),
    "truncated": _bytes(lambda b: b[: len(b) // 2]),
    "garbage": _bytes(lambda b: bytes((i * 37) % 256 for i in range(len(b) or 64))),
    "flipped byte": _bytes(lambda b: b[:len(b) // 3] + bytes([b[len(b) // 3] ^ 0xFF]) + b[len(b) // 3 + 1:]),
    "text": _bytes(lambda b: b"hello\n"),
    "directory": lambda p: (p.unlink(), p.mkdir()),
}


def _zarr_attr(edit):
    def go(p: Path):
        meta = json.loads((p / "zarr.json").read_text())
        edit(meta["attributes"])
        (p / "zarr.json").write_text(json.dumps(meta))
    return go


def _zarr_change(name):
    def go(p: Path):
        import zarr
        g = zarr.open_group(str(p), mode="r+", zarr_format=3)
        a = g[name][2:3]
        g[name][2:3] = (a + 1).astype(a.dtype) if a.dtype.kind in "iu" else (a * 0.5).astype(a.dtype)
    return go


def _first_chunk(p: Path, array: str) -> Path:
    return next(c for c in sorted((p / array).rglob("*")) if c.is_file() and c.name != "zarr.json")


def _fifo(p: Path):
    p.unlink()
    os.mkfifo(p)


def _zip_members(edit):
    """Rewrite a zip (.npz, .aoz) with ``edit(name, bytes) -> bytes`` applied to each member."""
    def go(p: Path):
        import zipfile
        with zipfile.ZipFile(p) as z:
            members = [(i.filename, z.read(i)) for i in z.infolist()]
        with zipfile.ZipFile(p, "w", zipfile.ZIP_DEFLATED) as z:
            for name, data in members:
                z.writestr(name, edit(name, data))
    return go


def _huge_header(name, data):
    if not name.endswith(".npy") or "manifest" in name:
        return data
    import numpy as np
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f4", "fortran_order": False, "shape": (10**12,)})
    return buf.getvalue() + b"\0" * 64


def _zip_bomb(p: Path):
    """A member of 80 MiB of zeros packed into ~80 kB (1000:1; the reader allows 200:1 for
    members over 64 MiB): the shape of a zip bomb, small enough to build in a second."""
    import zipfile
    with zipfile.ZipFile(p, "a", zipfile.ZIP_DEFLATED) as z, z.open("bomb.npy", "w") as f:
        block = b"\0" * (1 << 24)
        for _ in range(5):
            f.write(block)


def _motion_edit(edit):
    """Rewrite a motion .npz with ``edit(arrays)`` (no check: as a foreign writer would)."""
    def go(p: Path):
        import numpy as np
        with np.load(p) as z:
            arrays = {k: z[k] for k in z.files}
        edit(arrays)
        with open(p, "wb") as f:
            np.savez(f, **arrays)
    return go


def _device(p: Path):
    p.unlink()
    p.symlink_to("/dev/null")


TEXT_CORRUPTIONS = {   # what every text input (TOML, JSON, OBJ) is refused for
    "fifo": _fifo, "device": _device, "garbage": FILE_CORRUPTIONS["garbage"], "directory": FILE_CORRUPTIONS["directory"],
}
NESTED = {".json": _bytes(lambda b: b"[" * 100000 + b"]" * 100000),
          ".toml": _bytes(lambda b: b"a = " + b"[" * 50000 + b"]" * 50000)}


MODEL_CORRUPTIONS = {**FILE_CORRUPTIONS, "fifo": _fifo, "npy header declares 1e12 floats": _zip_members(_huge_header)}
MOTION_CORRUPTIONS = {
    **MODEL_CORRUPTIONS,
    "rotations NaN": _motion_edit(lambda a: a["rotations"].__setitem__((0, 1), float("nan"))),
    "rotations x1000": _motion_edit(lambda a: a.update(rotations=a["rotations"] * 1000)),
    "rotations zero": _motion_edit(lambda a: a["rotations"].fill(0)),
    "fps 0": _motion_edit(lambda a: a.update(fps=a["fps"] * 0)),
    "fps inf": _motion_edit(lambda a: a.update(fps=a["fps"] * float("inf"))),
    "zero frames": _motion_edit(lambda a: a.update({k: a[k][:0] for k in ("rotations", "root_translation", "labels",
                                                                          "sequence", "frame_index")})),
    "translation 1e30": _motion_edit(lambda a: a.update(root_translation=a["root_translation"] + 1e30)),
    "duplicate joints": _motion_edit(lambda a: a["joints"].__setitem__(1, a["joints"][2])),
}


def _marker(p: Path, chunk: int) -> Path:
    return p / "done" / f"{chunk:08d}.json"


DATASET_CORRUPTIONS = {
    "ao chunk truncated": lambda p: _first_chunk(p, "ao").write_bytes(_first_chunk(p, "ao").read_bytes()[:10]),
    "ao chunk garbage": lambda p: _first_chunk(p, "ao").write_bytes(b"\x00garbage" * 10),
    "ao chunk deleted": lambda p: _first_chunk(p, "ao").unlink(),
    "labels chunk deleted": lambda p: _first_chunk(p, "labels").unlink(),
    "std_error chunk deleted": lambda p: _first_chunk(p, "std_error").unlink(),
    "ao value changed": _zarr_change("ao"),
    "features value changed": _zarr_change("features"),
    "ao zarr.json garbage": lambda p: (p / "ao" / "zarr.json").write_text("{garbage"),
    "features shape edited": lambda p: (p / "features" / "zarr.json").write_text(
        json.dumps({**json.loads((p / "features" / "zarr.json").read_text()),
                    "shape": [json.loads((p / "features" / "zarr.json").read_text())["shape"][0], 7]})),
    "n_frames wrong": _zarr_attr(lambda a: a.update(n_frames=a["n_frames"] + 50)),
    "n_frames missing": _zarr_attr(lambda a: a.pop("n_frames")),
    "n_frames text": _zarr_attr(lambda a: a.update(n_frames="forty")),
    "chunk_frames 0": _zarr_attr(lambda a: a.update(chunk_frames=0)),
    "classes empty": _zarr_attr(lambda a: a.update(classes=[])),
    "motions removed": _zarr_attr(lambda a: a.pop("motions")),
    "root zarr.json garbage": lambda p: (p / "zarr.json").write_text("not json"),
    "not a dataset dir": lambda p: (shutil.rmtree(p), p.mkdir(), (p / "x.txt").write_text("x")),
    # issue 34: edits that keep the store well-formed
    "classes swapped": _zarr_attr(lambda a: a.update(classes=list(reversed(a["classes"])))),
    "spp edited": _zarr_attr(lambda a: a.update(spp=1024)),
    "n_frames lowered": _zarr_attr(lambda a: a.update(n_frames=a["n_frames"] - 10)),
    "chunk_frames edited": _zarr_attr(lambda a: a.update(chunk_frames=5)),
    "marker deleted": lambda p: _marker(p, 1).unlink(),
    "done/ deleted": lambda p: (shutil.rmtree(p / "done"), (p / "done").mkdir()),
    "marker not an object": lambda p: _marker(p, 1).write_text("[]"),
    "marker moved": lambda p: shutil.copy(_marker(p, 0), _marker(p, 2)),
    "zarr.json 65 MB": lambda p: os.truncate(p / "zarr.json", 65 << 20),
}


def cases(w: Path) -> list[dict]:
    """Every case: {name, argv (with {IN} for the corrupted input), input (base file), corrupt, out}."""
    out = []

    def add(name, argv, src=None, corrupt=None, out_path=None):
        out.append({"name": name, "argv": argv, "src": src, "corrupt": corrupt, "out": out_path})

    ds_cmds = {"fit": ["fit", "{IN}", "--out", "o.npz"], "evaluate": ["evaluate", "m.npz", "{IN}"],
               "dataset info": ["dataset", "info", "{IN}"], "dataset export": ["dataset", "export", "{IN}", "--out", "o.npz"],
               "dataset verify": ["dataset", "verify", "{IN}"],
               "fit proxy": ["fit", "{IN}", "--method", "proxy", "--out", "o.npz"]}
    for cname, cor in DATASET_CORRUPTIONS.items():
        for cmd, argv in ds_cmds.items():
            add(f"{cmd}: dataset {cname}", argv, "base.zarr", cor, "o.npz" if "o.npz" in argv else None)
    model_cmds = {"evaluate": ["evaluate", "{IN}", "base.zarr"], "export": ["export", "{IN}", "--out", "o.aoz"],
                  "export glsl": ["export", "{IN}", "--out", "o.glsl", "--format", "glsl"]}
    for src in ("m.npz", "m.aoz"):
        for cname, cor in {**MODEL_CORRUPTIONS, "zip bomb member": _zip_bomb}.items():
            for cmd, argv in model_cmds.items():
                add(f"{cmd}: {src} {cname}", argv, src, cor, "o.aoz" if cmd == "export" else
                    ("o.glsl" if cmd == "export glsl" else None))
    bvh_cmds = {"motion info": ["motion", "info", "{IN}"], "motion import": ["motion", "import", "{IN}", "--out", "o.npz"]}
    bvh_edits = {**FILE_CORRUPTIONS, "fifo": _fifo,
                 "Frame Time 1e-300": _bytes(lambda b: b.replace(b"Frame Time: 0.016667", b"Frame Time: 1e-300", 1)),
                 "Frame Time 0": _bytes(lambda b: b.replace(b"Frame Time: 0.016667", b"Frame Time: 0", 1)),
                 "Frames: 0": _bytes(lambda b: b.replace(b"Frames: 1", b"Frames: 0")),
                 "value 1e9": _bytes(lambda b: b.rsplit(b"\n", 2)[0] + b"\n" + b" ".join([b"1e9"] * 400) + b"\n"),
                 "no MOTION": _bytes(lambda b: b.split(b"MOTION")[0]),
                 "CHANNELS 99": _bytes(lambda b: b.replace(b"CHANNELS 6", b"CHANNELS 99", 1))}
    for cname, cor in bvh_edits.items():
        for cmd, argv in bvh_cmds.items():
            add(f"{cmd}: bvh {cname}", argv, "t.bvh", cor, "o.npz" if "--out" in argv else None)
    for cname, cor in {**FILE_CORRUPTIONS, **TEXT_CORRUPTIONS, "nested 100000": NESTED[".json"],
                       "not a table": _bytes(lambda b: b"[1, 2]"),
                       "unknown target": _bytes(lambda b: b'{"CC_Base_Hip": "Tail"}'),
                       "two onto one": _bytes(lambda b: b'{"CC_Base_Hip": "Hips", "CC_Base_Pelvis": "Hips"}')}.items():
        add(f"motion import --joint-map: {cname}", ["motion", "import", "t.bvh", "--joint-map", "{IN}", "--out", "o.npz"],
            "map.json", cor, "o.npz")
    # text inputs: a character file and the files it names, thresholds, a scene
    for src in ("me.toml", "rig.json", "w.json", "c.obj"):
        for cname, cor in {**TEXT_CORRUPTIONS, **({"nested": NESTED[src[-5:]]} if src[-5:] in NESTED else {})}.items():
            add(f"pose --character: {src} {cname}", ["pose", "--character", "me.toml", "--out", "o.obj"], src, cor, "o.obj")
    for cname, cor in {**TEXT_CORRUPTIONS, "nested": NESTED[".toml"]}.items():
        add(f"validate --thresholds: {cname}", ["validate", "m.npz", "base.zarr", "--thresholds", "{IN}", "--out", "rep"],
            "limits.toml", cor, "rep")
        add(f"render --scene: {cname}", ["render", "--character", "procedural", "--motion", "synth:10", "--frame", "0", "--camera",
                                         "front", "--spp", "4", "--scene", "{IN}", "--out", "o.exr"], "s.toml", cor, "o.exr")
    for cname, cor in MOTION_CORRUPTIONS.items():
        add(f"bake --motion: motion.npz {cname}", ["bake", "--character", "procedural", "--motion", "{IN}", "--spp", "4",
                                                    "--out", "o.zarr"], "motion.npz", cor, "o.zarr")
    # missing inputs and outputs that would overwrite inputs
    for argv, o in ((["fit", "nosuch.zarr", "--out", "o.npz"], "o.npz"), (["evaluate", "nosuch.npz", "base.zarr"], None),
                    (["export", "nosuch.npz", "--out", "o.aoz"], "o.aoz"), (["motion", "info", "nosuch.bvh"], None),
                    (["dataset", "info", "nosuch.zarr"], None), (["validate", "m.npz", "nosuch.zarr", "--out", "rep"], "rep"),
                    (["bake", "--character", "nosuch", "--motion", "synth:10", "--spp", "4", "--out", "o.zarr"], "o.zarr"),
                    (["bake", "--character", "procedural", "--motion", "nosuch.npz", "--spp", "4", "--out", "o.zarr"], "o.zarr")):
        add(f"missing: {' '.join(argv[:2])}", argv, None, None, o)
    for argv in (["fit", "base.zarr", "--out", "base.zarr"], ["export", "m.npz", "--out", "m.npz"],
                 ["export", "m.aoz", "--out", "m.aoz"], ["export", "m.aoz", "--out", "m.glsl", "--format", "glsl"],
                 ["dataset", "export", "base.zarr", "--out", "base.zarr/zarr.json"],
                 ["motion", "import", "t.bvh", "--out", "t.bvh"],
                 ["motion", "import", "t.bvh", "--joint-map", "map.json", "--out", "map.json"],
                 ["fit", "base.zarr", "--out", "/proc/o.npz"], ["motion", "synth", "--frames", "10", "--out", "/proc/x.npz"],
                 ["view", "V/m.npz", "--motion", "V/motion.npz", "--out", "V"],
                 ["view", "V/m.npz", "--motion", "V/motion.npz", "--out", "."],
                 ["pose", "--character", "me.toml", "--out", "c.obj"],
                 ["pose", "--character", "me.toml", "--out", "me.toml"],
                 ["bake", "--character", "procedural", "--motion", "motion.npz", "--spp", "4", "--out", "motion.npz"],
                 ["fit", "base.zarr", "--out", ""]):
        add(f"output: {' '.join(argv)}", argv, None, None, None)
    # parameters
    for argv, o in ((["fit", "base.zarr", "--dims", "1000", "--out", "o.npz"], "o.npz"),
                    (["fit", "base.zarr", "--clusters", "0", "--out", "o.npz"], "o.npz"),
                    (["fit", "base.zarr", "--clusters", "-3", "--out", "o.npz"], "o.npz"),
                    (["fit", "base.zarr", "--auto", "--max-error", "0.1", "--folds", "0", "--out", "o.npz"], "o.npz"),
                    (["fit", "base.zarr", "--auto", "--out", "o.npz"], "o.npz"),
                    (["fit", "base.zarr", "--auto", "--max-error", "-1", "--out", "o.npz"], "o.npz"),
                    (["fit", "base.zarr", "--method", "magic", "--out", "o.npz"], "o.npz"),
                    (["fit", "base.zarr", "--auto", "--max-error", "0.1", "--grid-dims", "a,b", "--out", "o.npz"], "o.npz"),
                    (["motion", "synth", "--frames", "0", "--out", "o.npz"], "o.npz"),
                    (["motion", "synth", "--frames", "-5", "--out", "o.npz"], "o.npz"),
                    (["motion", "synth", "--frames", "999999999999", "--out", "o.npz"], "o.npz"),
                    (["bake", "--character", "procedural", "--motion", "synth:10", "--spp", "0", "--out", "o.zarr"], "o.zarr"),
                    (["bake", "--character", "procedural", "--motion", "synth:10", "--spp", "-4", "--out", "o.zarr"], "o.zarr"),
                    (["bake", "--character", "procedural", "--motion", "synth:10", "--spp", "4", "--frames", "a:b",
                      "--out", "o.zarr"], "o.zarr"),
                    (["bake", "--character", "procedural", "--motion", "synth:10", "--spp", "4", "--chunk-frames", "0",
                      "--out", "o.zarr"], "o.zarr"),
                    (["export", "m.npz", "--out", "o.aoz", "--quantize", "q9"], "o.aoz"),
                    (["export", "m.npz", "--out", "o.xyz", "--format", "xyz"], "o.xyz"),
                    (["export", "m.npz", "--out", "o.aoz", "--format", "gltf"], "o.aoz"),
                    (["export", "m.npz", "--out", "o.aoz", "--max-bytes", "10"], "o.aoz"),
                    (["export", "m.npz", "--out", "o.aoz", "--validate"], "o.aoz"),
                    (["export", "m.npz", "--out", "o.aoz", "--dataset", "nosuch.zarr"], "o.aoz"),
                    (["motion", "cmu", "--subjects", "99", "--out", "o.npz"], "o.npz"),
                    (["motion", "import", "t.bvh", "--tpose", "t.bvh:99", "--out", "o.npz"], "o.npz"),
                    (["validate", "m.npz", "base.zarr", "--out", "rep", "--hold-out", "nomatch*"], "rep"),
                    (["bake", "--character", "procedural", "--motion", "synth:10", "--spp", "2147483648",
                      "--out", "o.zarr"], "o.zarr"),
                    (["bake", "--character", "procedural", "--motion", "synth:10", "--spp", "4", "--chunk-frames",
                      "1000000", "--out", "o.zarr"], "o.zarr"),
                    (["bake", "--character", "procedural", "--motion", "synth:10", "--spp", "4", "--seed", "-1",
                      "--out", "o.zarr"], "o.zarr"),
                    (["bake", "--character", "procedural", "--motion", "synth:10", "--spp", "4", "--replicates",
                      "99999", "--out", "o.zarr"], "o.zarr")):
        add(f"parameter: {' '.join(argv)}", argv, None, None, o)
    return out

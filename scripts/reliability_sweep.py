#!/usr/bin/env python
"""Bad-input sweep: every CLI command against broken files, bad paths and bad parameters.

    python scripts/reliability_sweep.py [--out reports/reliability_sweep] [--work DIR] [--only SUBSTRING]

Builds small valid artefacts (a procedural bake, a model, its .aoz, a motion, a BVH, a joint
map, a character file), then runs ``aomitsuba`` in a subprocess for every case: a corrupted
copy of one input, a missing or wrong-kind path, an output that would overwrite an input, an
impossible parameter. Each case is classified:

- ``clean``: exit 1, one line on stderr, no traceback, nothing written at the output path;
- ``traceback`` / ``exit0`` (exit 0 on bad input) / ``hang`` (over the timeout) / ``wrote``
  (failed but left an output) / ``multiline`` (failed with more than one line).

Also two bakes extending one dataset at once (one must refuse: the store lock). Writes
OUT.md and OUT.json; exit 1 when any case is not clean.

Issue 34's classes are cases too: zip members and .npy headers declaring more than the file
holds, FIFOs as inputs, motions that are no motions (NaN, scaled or zero rotations, fps 0, no
frames, a BVH Frame Time of 1e-300), edited dataset attributes, swapped or lost chunk markers,
outputs whose folder holds the inputs (``view``) or that are a character's own file (``pose``),
and out-of-range flags.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TIMEOUT = 300
A = [sys.executable, "-m", "aomitsuba"]
ROOT = Path(__file__).resolve().parents[1]
# the checkout holding this script is the one swept (not whatever copy is installed)
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}


def run(argv, cwd, timeout=TIMEOUT):
    t0 = time.perf_counter()
    try:
        p = subprocess.run(A + argv, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=ENV)
    except subprocess.TimeoutExpired:
        return None, "", "", time.perf_counter() - t0
    return p.returncode, p.stdout, p.stderr, time.perf_counter() - t0


def classify(rc, err, out_path: Path | None, existed: bool) -> str:
    if rc is None:
        return "hang"
    if "Traceback" in err:
        return "traceback"
    if rc == 0:
        return "exit0"
    if out_path is not None and out_path.exists() and not existed:
        return "wrote"
    if len([ln for ln in err.strip().splitlines() if ln.strip()]) != 1:
        return "multiline"
    return "clean" if rc == 1 else f"rc{rc}"


def build_base(w: Path) -> None:
    steps = [
        ["bake", "--character", "procedural", "--motion", "synth:120:2", "--spp", "8", "--frames", "::4",
         "--chunk-frames", "10", "--out", "base.zarr"],
        ["fit", "base.zarr", "--clusters", "2", "--dims", "2", "--out", "m.npz"],
        ["export", "m.npz", "--out", "m.aoz", "--quantize", "u8"],
        ["motion", "synth", "--frames", "20", "--out", "motion.npz"],
    ]
    for s in steps:
        rc, _, err, _ = run(s, w)
        if rc != 0:
            raise SystemExit(f"reliability_sweep: setting up failed at {' '.join(s)}: {err.strip()}")
    from importlib import resources
    (w / "t.bvh").write_bytes(resources.files("aomitsuba.motion").joinpath("data/cc_base_tpose.bvh").read_bytes())
    (w / "map.json").write_text(json.dumps({"CC_Base_Hip": "Hips"}))
    (w / "V").mkdir()   # an earlier viewer folder holding the model and motion given to `view`
    shutil.copy2(w / "m.npz", w / "V" / "m.npz")
    shutil.copy2(w / "motion.npz", w / "V" / "motion.npz")
    rig = {"Hips": {"parent": "", "roll": 0.0, "head": {"default_position": [0, 0, 0]},
                    "tail": {"default_position": [0, 0, 0.5]}}}
    (w / "c.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 10 0\nv 1 10 0\ng body\nf 1 2 4 3\n")
    (w / "rig.json").write_text(json.dumps(rig))
    (w / "w.json").write_text(json.dumps({"weights": {"Hips": [[0, 1.0], [1, 1.0], [2, 1.0], [3, 1.0]]}}))
    (w / "me.toml").write_text('obj = "c.obj"\nrig = "rig.json"\nweights = "w.json"\n')


# -- corruptions of a copied input: name -> function(path) ---------------------------------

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
    for cname, cor in {**FILE_CORRUPTIONS, "not a table": _bytes(lambda b: b"[1, 2]"),
                       "unknown target": _bytes(lambda b: b'{"CC_Base_Hip": "Tail"}'),
                       "two onto one": _bytes(lambda b: b'{"CC_Base_Hip": "Hips", "CC_Base_Pelvis": "Hips"}')}.items():
        add(f"motion import --joint-map: {cname}", ["motion", "import", "t.bvh", "--joint-map", "{IN}", "--out", "o.npz"],
            "map.json", cor, "o.npz")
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


def run_case(case, w: Path) -> dict:
    d = Path(tempfile.mkdtemp(dir=w))
    try:
        for item in w.iterdir():
            if item.is_dir() and item.name.startswith("tmp"):
                continue
            (shutil.copytree if item.is_dir() else shutil.copy2)(item, d / item.name)
        argv = list(case["argv"])
        if case["src"]:
            case["corrupt"](d / case["src"])
            argv = [a.replace("{IN}", case["src"]) for a in argv]
        before = {p: (d / p).read_bytes() for p in ("m.npz", "m.aoz", "t.bvh", "motion.npz", "V/m.npz",
                                                     "V/motion.npz", "c.obj", "me.toml") if (d / p).is_file()}
        out_path = d / case["out"] if case["out"] else None
        existed = bool(out_path and out_path.exists())
        rc, _, err, secs = run(argv, d)
        kind = classify(rc, err, out_path, existed)
        changed = [p for p, b in before.items() if p != case["src"] and (not (d / p).is_file() or (d / p).read_bytes() != b)]
        if kind == "clean" and changed:
            kind = "changed input"
        return {"name": case["name"], "argv": argv, "rc": rc, "kind": kind, "seconds": round(secs, 2),
                "stderr": err.strip().splitlines()[-1][:300] if err.strip() else ""}
    finally:
        shutil.rmtree(d, ignore_errors=True)


def concurrent_extension(w: Path) -> dict:
    """Two bakes extending one dataset at once: one refuses (the store lock) or both serialize."""
    d = Path(tempfile.mkdtemp(dir=w))
    try:
        shutil.copytree(w / "base.zarr", d / "r.zarr")
        cmd = lambda seed: A + ["bake", "--character", "procedural", "--motion", "synth:120:2", "--motion",
                                f"synth:40:{seed}", "--spp", "8", "--frames", "::4", "--chunk-frames", "10",
                                "--out", "r.zarr"]
        p1 = subprocess.Popen(cmd(7), cwd=d, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
        p2 = subprocess.Popen(cmd(8), cwd=d, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
        r1, r2 = p1.communicate(timeout=TIMEOUT), p2.communicate(timeout=TIMEOUT)
        rcs = sorted([p1.returncode, p2.returncode])
        ok_refuse = rcs == [0, 1] and any("lock" in e[1].lower() or "another" in e[1].lower() for e in (r1, r2))
        verify = subprocess.run(A + ["dataset", "verify", "r.zarr"], cwd=d, capture_output=True, text=True, env=ENV)
        return {"exit_codes": [p1.returncode, p2.returncode], "one_refused": ok_refuse,
                "verify_rc": verify.returncode, "ok": (ok_refuse or rcs == [0, 0]) and verify.returncode == 0,
                "stderr": [r1[1].strip()[-200:], r2[1].strip()[-200:]]}
    finally:
        shutil.rmtree(d, ignore_errors=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--out", type=Path, default=Path("reports/reliability_sweep"))
    ap.add_argument("--work", type=Path, default=None)
    ap.add_argument("--only", default=None)
    args = ap.parse_args(argv)
    w = Path(tempfile.mkdtemp(prefix="sweep-")) if args.work is None else args.work
    w.mkdir(parents=True, exist_ok=True)
    build_base(w)
    todo = [c for c in cases(w) if args.only is None or args.only in c["name"]]
    results = []
    for i, c in enumerate(todo):
        r = run_case(c, w)
        results.append(r)
        if r["kind"] != "clean":
            print(f"[{i + 1}/{len(todo)}] {r['kind']}: {r['name']} -> {r['stderr']}", file=sys.stderr)
    conc = concurrent_extension(w) if args.only is None else None
    kinds = {}
    for r in results:
        kinds[r["kind"]] = kinds.get(r["kind"], 0) + 1
    res = {"cases": len(results), "kinds": kinds, "concurrent_extension": conc, "results": results,
           "command": " ".join(["python", "scripts/reliability_sweep.py"] + (sys.argv[1:] if argv is None else argv))}
    md = ["# Reliability sweep: bad input through every command", "",
          f"{len(results)} cases (`{res['command']}`): " + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items())) + ".",
          "", "A case is clean when it exits 1 with one line on stderr, no traceback, nothing written at "
          "its output path and no other input changed.", ""]
    if conc:
        md += [f"Two bakes extending one dataset at once: exit codes {conc['exit_codes']}, one refused by the "
               f"store lock: {conc['one_refused']}, the dataset verifies afterwards: {conc['verify_rc'] == 0}.", ""]
    bad = [r for r in results if r["kind"] != "clean"]
    md += ["## Not clean", ""] + ([f"- {r['kind']}: `{r['name']}`: {r['stderr']}" for r in bad] or ["(none)"])
    md += ["", "## Every case", "", "| case | exit | result | stderr |", "|---|---:|---|---|"]
    md += [f"| {r['name']} | {r['rc']} | {r['kind']} | {r['stderr'].replace('|', '/')[:160]} |" for r in results]
    if args.only is None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_name(args.out.name + ".json").write_text(json.dumps(res, indent=2))
        args.out.with_name(args.out.name + ".md").write_text("\n".join(md) + "\n")
    print(f"{len(results)} cases: {kinds}; concurrent extension ok: {conc and conc['ok']}")
    if args.work is None:
        shutil.rmtree(w, ignore_errors=True)
    return 0 if not bad and (conc is None or conc["ok"]) else 1


if __name__ == "__main__":
    sys.exit(main())

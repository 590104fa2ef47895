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

Also two bakes extending one dataset at once (one must refuse: the store lock), and a bake
whose lock file is deleted mid-bake while a second bake tries to extend the store (the second
is refused with the store unchanged, the first stops, and its rerun resumes). Writes OUT.md
and OUT.json; exit 1 when any case is not clean. The cases are in ``reliability_cases.py``.

Issue 34's classes are cases too: zip members and .npy headers declaring more than the file
holds, FIFOs as inputs, motions that are no motions (NaN, scaled or zero rotations, fps 0, no
frames, a BVH Frame Time of 1e-300), edited dataset attributes, swapped or lost chunk markers,
outputs whose folder holds the inputs (``view``) or that are a character's own file (``pose``),
out-of-range flags, and FIFOs, devices, garbage and deep nesting in every text input (joint
map, character TOML, rig, weights, OBJ, thresholds, scene).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from reliability_cases import cases  # beside this script (scripts/ is sys.path[0])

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
    (w / "limits.toml").write_text("")
    (w / "s.toml").write_bytes(resources.files("aomitsuba").joinpath("scenes/procedural.toml").read_bytes())


# -- corruptions of a copied input: name -> function(path) ---------------------------------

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
        before = {p: (d / p).read_bytes() for p in ("m.npz", "m.aoz", "t.bvh", "motion.npz", "V/m.npz", "V/motion.npz",
                                                     "c.obj", "me.toml", "rig.json", "w.json", "map.json",
                                                     "limits.toml", "s.toml") if (d / p).is_file()}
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


def lock_deleted(w: Path) -> dict:
    """A bake whose lock file is deleted mid-bake while a second bake tries to extend the store
    with another motion: the second is refused (one line, the store unchanged), the first stops
    with one line (or finishes), and a rerun of the first resumes to a store that verifies."""
    d = Path(tempfile.mkdtemp(dir=w))

    def cmd(*motions):
        return A + ["bake", "--character", "procedural", *[x for m in motions for x in ("--motion", m)],
                    "--spp", "64", "--chunk-frames", "10", "--out", "r.zarr"]

    def sub(argv):
        return subprocess.run(argv, cwd=d, capture_output=True, text=True, env=ENV, timeout=TIMEOUT)
    try:
        first = subprocess.Popen(cmd("synth:200:1"), cwd=d, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 text=True, env=ENV)
        deadline = time.monotonic() + TIMEOUT
        while first.poll() is None and time.monotonic() < deadline \
                and len(list((d / "r.zarr" / "done").glob("*.json"))) < 2:
            time.sleep(0.2)
        (d / ".r.zarr.lock").unlink(missing_ok=True)
        attrs = (d / "r.zarr" / "zarr.json").read_bytes()
        second = sub(cmd("synth:40:2"))
        unchanged = (d / "r.zarr" / "zarr.json").read_bytes() == attrs
        err1 = first.communicate(timeout=TIMEOUT)[1].strip().splitlines()[-1:] or [""]
        rerun, verify = sub(cmd("synth:200:1")), sub(A + ["dataset", "verify", "r.zarr"])
        stopped = first.returncode == 0 or (first.returncode == 1 and "removed or replaced" in err1[0])
        ok = (second.returncode == 1 and len(second.stderr.strip().splitlines()) == 1 and unchanged and stopped
              and rerun.returncode == 0 and verify.returncode == 0)
        return {"first_rc": first.returncode, "second_rc": second.returncode, "store_unchanged": unchanged,
                "rerun_rc": rerun.returncode, "verify_rc": verify.returncode, "ok": ok,
                "stderr": [e.replace(f"{d}/", "")[-200:] for e in (err1[0], second.stderr.strip())]}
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
    lost = lock_deleted(w) if args.only is None else None
    kinds = {}
    for r in results:
        kinds[r["kind"]] = kinds.get(r["kind"], 0) + 1
    res = {"cases": len(results), "kinds": kinds, "concurrent_extension": conc, "lock_deleted": lost, "results": results,
           "command": " ".join(["python", "scripts/reliability_sweep.py"] + (sys.argv[1:] if argv is None else argv))}
    md = ["# Reliability sweep: bad input through every command", "",
          f"{len(results)} cases (`{res['command']}`): " + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items())) + ".",
          "", "A case is clean when it exits 1 with one line on stderr, no traceback, nothing written at "
          "its output path and no other input changed.", ""]
    if conc:
        md += [f"Two bakes extending one dataset at once: exit codes {conc['exit_codes']}, one refused by the "
               f"store lock: {conc['one_refused']}, the dataset verifies afterwards: {conc['verify_rc'] == 0}.", ""]
    if lost:
        md += [f"A bake whose `.<store>.lock` is deleted mid-bake while a second bake tries to extend the store with "
               f"another motion: the second exits {lost['second_rc']} (store unchanged: {lost['store_unchanged']}), "
               f"the first exits {lost['first_rc']} (`{lost['stderr'][0]}`), its rerun exits {lost['rerun_rc']} and "
               f"the store verifies: {lost['verify_rc'] == 0}.", ""]
    bad = [r for r in results if r["kind"] != "clean"]
    md += ["## Not clean", ""] + ([f"- {r['kind']}: `{r['name']}`: {r['stderr']}" for r in bad] or ["(none)"])
    md += ["", "## Every case", "", "| case | exit | result | stderr |", "|---|---:|---|---|"]
    md += [f"| {r['name']} | {r['rc']} | {r['kind']} | {r['stderr'].replace('|', '/')[:160]} |" for r in results]
    if args.only is None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_name(args.out.name + ".json").write_text(json.dumps(res, indent=2))
        args.out.with_name(args.out.name + ".md").write_text("\n".join(md) + "\n")
    print(f"{len(results)} cases: {kinds}; concurrent extension ok: {conc and conc['ok']}; "
          f"lock deleted mid-bake ok: {lost and lost['ok']}")
    if args.work is None:
        shutil.rmtree(w, ignore_errors=True)
    return 0 if not bad and all(x is None or x["ok"] for x in (conc, lost)) else 1


if __name__ == "__main__":
    sys.exit(main())

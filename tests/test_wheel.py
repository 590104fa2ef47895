"""A non-editable install works: the wheel carries the package data (scenes, shaders, the CMU
library, the built-in T-pose, thresholds), and the CLI runs from it outside the repository."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_cli_runs_from_an_installed_wheel(tmp_path):
    wheels, target = tmp_path / "wheels", tmp_path / "site"
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(ROOT)],
                       capture_output=True, text=True, timeout=600)
    if p.returncode != 0 and "Could not find a version" in p.stderr:   # no package index for the build
        pytest.skip(f"cannot fetch the build backend: {p.stderr.strip().splitlines()[-1]}")
    assert p.returncode == 0, p.stderr[-2000:]
    wheel = next(wheels.glob("aomitsuba-*.whl"))
    p = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                        str(wheel)], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    env = {**os.environ, "PYTHONPATH": str(target)}
    work = tmp_path / "work"
    work.mkdir()

    def run(*args):
        return subprocess.run([sys.executable, *args], cwd=work, env=env, capture_output=True, text=True,
                              timeout=600)
    probe = run("-c", "import aomitsuba, aomitsuba.scene as s; print(aomitsuba.__file__); "
                      "print(s.load_scene('procedural').name, s.load_scene('makehuman').name)")
    assert probe.returncode == 0, probe.stderr[-2000:]
    assert probe.stdout.splitlines()[0].startswith(str(target))      # the wheel, not the repository
    assert probe.stdout.splitlines()[1] == "procedural makehuman"
    for args in (["motion", "cmu", "--subjects", "3", "--fps", "5", "--out", "m.npz"],
                 ["motion", "info", str(target / "aomitsuba" / "motion" / "data" / "cc_base_tpose.bvh")],
                 ["bake", "--character", "procedural", "--motion", "synth:8", "--spp", "4", "--out", "d.zarr"],
                 ["fit", "d.zarr", "--method", "static", "--out", "s.npz"],
                 ["export", "s.npz", "--out", "s.glsl", "--format", "glsl"]):
        r = run("-m", "aomitsuba", *args)
        assert r.returncode == 0, (args, r.stderr[-2000:])
    assert (work / "s.glsl").read_text().startswith("#version 330")

"""The wheel: what it ships (the package's modules and data: scenes, shaders, the viewer, the CMU
library, the built-in T-pose, thresholds; the MIT licence as an SPDX expression with its text) and
what it does not (tests, scripts, the experiments, reports, docs); and a non-editable install
works: the CLI runs from it outside the repository. The wheel is built once per module, from a
copy of the whole working tree (tests/, scripts/ and experiments/ included, so that their absence
from the wheel is a finding)."""

import fnmatch
import os
import re
import shutil
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

try:
    import tomllib
except ImportError:                          # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())

# Files a user's install cannot do without, named so that a glob that stops matching still fails.
REQUIRED = [
    "aomitsuba/__init__.py",
    "aomitsuba/cli/__init__.py",
    "aomitsuba/motion/data/cmu.npz",
    "aomitsuba/motion/data/cc_base_tpose.bvh",
    "aomitsuba/export/ao_vertex.glsl",
    "aomitsuba/export/ao_proxy_vertex.glsl",
    "aomitsuba/export/shaders/proxy_ao.glsl",
    "aomitsuba/export/shaders/clustered_ao.glsl",
    "aomitsuba/export/viewer/index.html",
    "aomitsuba/export/viewer/example.html",
    "aomitsuba/export/viewer/main.js",
    "aomitsuba/export/viewer/ao.js",
    "aomitsuba/validate/real_motion.toml",
    "aomitsuba/scenes/makehuman.toml",
    "aomitsuba/scenes/procedural.toml",
]
# Folders of the repository that must not ship: the top-level ones, and the research code, which
# lives in experiments/ at the root and was once a subpackage.
FORBIDDEN = [
    "tests/",
    "scripts/",
    "reports/",
    "docs/",
    "data/",
    "experiments/",
    "aomitsuba/experiments/",
]
# What the copy of the tree leaves out: never part of a build, and large (the venv, baked data).
_SKIP_TOP = {".git", ".venv", "data", "build", "site"}          # at the repository root only
_SKIP_ANY = shutil.ignore_patterns("*.egg-info", "__pycache__", "node_modules", ".pytest_cache")


def _not_copied(folder: str, names: list[str]) -> set[str]:
    top = _SKIP_TOP & set(names) if Path(folder) == ROOT else set()
    return top | _SKIP_ANY(folder, names)


def _setuptools_ok() -> bool:
    """This environment's setuptools can build the project without an isolated build env."""
    need = re.search(r"setuptools>=(\d+)", " ".join(PYPROJECT["build-system"]["requires"])).group(1)
    try:
        return int(metadata.version("setuptools").split(".")[0]) >= int(need)
    except metadata.PackageNotFoundError:
        return False


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("wheel")
    src, wheels = tmp / "src", tmp / "wheels"
    shutil.copytree(ROOT, src, ignore=_not_copied)
    assert (src / "tests").is_dir() and (src / "scripts").is_dir() and (src / "experiments").is_dir()
    # offline with the dev extras' setuptools; otherwise pip fetches the build backend
    no_iso = ["--no-build-isolation"] if _setuptools_ok() else []
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", *no_iso,
                        "-w", str(wheels), str(src)], capture_output=True, text=True, timeout=600)
    if p.returncode != 0 and "Could not find a version" in p.stderr:   # no package index for the build
        pytest.skip(f"cannot fetch the build backend: {p.stderr.strip().splitlines()[-1]}")
    assert p.returncode == 0, p.stderr[-2000:]
    return next(wheels.glob("aomitsuba-*.whl"))


def _package_data_in_tree() -> set[str]:
    """Every file of the source tree that pyproject's package-data globs select."""
    out = set()
    for pkg, globs in PYPROJECT["tool"]["setuptools"]["package-data"].items():
        base = ROOT / pkg.replace(".", "/")
        for g in globs:
            out |= {f"{pkg.replace('.', '/')}/{p.relative_to(base).as_posix()}" for p in base.glob(g) if p.is_file()}
    return out


def test_wheel_contents(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    files = set(names)
    dist_info = {n.split("/")[0] for n in names if n.split("/")[0].endswith(".dist-info")}
    assert len(dist_info) == 1, dist_info
    (dist_info,) = dist_info
    assert len(names) == len(files), "a file is in the wheel twice"

    missing = [f for f in REQUIRED if f not in files]
    assert not missing, f"the wheel lacks {missing}"
    data = _package_data_in_tree()
    assert set(REQUIRED) - {f for f in REQUIRED if f.endswith(".py")} <= data
    assert not data - files, f"package data not shipped: {sorted(data - files)}"
    modules = {p.relative_to(ROOT).as_posix() for p in (ROOT / "aomitsuba").rglob("*.py")
               if "__pycache__" not in p.parts}
    assert not modules - files, f"modules not shipped (a folder without __init__.py?): {sorted(modules - files)}"

    shipped = [n for n in names if not n.startswith(f"{dist_info}/")]
    assert all(n.startswith("aomitsuba/") for n in shipped), [n for n in shipped if not n.startswith("aomitsuba/")]
    for prefix in FORBIDDEN:
        hits = [n for n in names if n.startswith(prefix)]
        assert not hits, f"{prefix} ships in the wheel: {hits[:5]}"
    junk = [n for n in names if "__pycache__" in n or n.endswith((".pyc", ".orig", ".rej"))
            or fnmatch.fnmatch(n.rsplit("/", 1)[-1], ".*")]
    assert not junk, junk

    meta = zipfile.ZipFile(wheel).read(f"{dist_info}/METADATA").decode()
    assert "License-Expression: MIT" in meta.splitlines()
    assert not any(line.startswith("License: ") for line in meta.splitlines())     # the deprecated table form
    assert "License-File: LICENSE" in meta.splitlines()
    assert zipfile.ZipFile(wheel).read(f"{dist_info}/licenses/LICENSE") == (ROOT / "LICENSE").read_bytes()
    entry = zipfile.ZipFile(wheel).read(f"{dist_info}/entry_points.txt").decode()
    assert "aomitsuba = aomitsuba.cli:main" in entry


def test_cli_runs_from_an_installed_wheel(tmp_path, wheel):
    target = tmp_path / "site"
    p = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                        str(wheel)], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    env = {**os.environ, "PYTHONPATH": str(target)}
    work = tmp_path / "work"
    work.mkdir()

    def run(*args):
        return subprocess.run([sys.executable, *args], cwd=work, env=env, capture_output=True, text=True,
                              timeout=600)
    probe = run("-c", "import aomitsuba, aomitsuba.bake.scene as s; print(aomitsuba.__file__); "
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

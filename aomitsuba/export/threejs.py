"""three.js (npm ``three``) and the esbuild bundler, installed once into the cache with npm.

The web viewer (:mod:`.viewer`) is three.js code; ``esbuild`` bundles it with three.js into one
classic script, so the written viewer opens from ``file://`` (browsers refuse ES-module imports
of local files) and needs no network or server. Both versions are pinned; set-up installs them
(``scripts/setup.sh``), as it does the glTF validator (:mod:`.validator`).
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from ..cache import cache_dir
from ..errors import AomitsubaError
from .validator import npm_install

THREE_VERSION = "0.187.0"
ESBUILD_VERSION = "0.28.2"


def threejs_dir() -> Path:
    return cache_dir() / "node" / f"three-{THREE_VERSION}-esbuild-{ESBUILD_VERSION}"


def _esbuild(folder: Path) -> Path:
    return folder / "node_modules" / ".bin" / "esbuild"


def installed() -> bool:
    folder = threejs_dir()
    return (folder / "node_modules" / "three" / "package.json").is_file() and _esbuild(folder).is_file()


def ensure_threejs() -> Path:
    """Install ``three@THREE_VERSION`` and ``esbuild@ESBUILD_VERSION`` with npm into the cache
    (once); returns the folder holding their ``node_modules``."""
    folder = threejs_dir()
    if not installed():
        npm_install(folder, [f"three@{THREE_VERSION}", f"esbuild@{ESBUILD_VERSION}"],
                    "the web viewer (three.js)", installed)
    return folder


def bundle(entry: Path, out: Path, global_name: str | None = None) -> None:
    """Bundle the ES module ``entry`` (and what it imports: ``three``, ``three/addons/...``
    from the cached install, relative files beside it) into the classic script ``out``
    (an IIFE; ``global_name``: the global its exports go to)."""
    folder = ensure_threejs()
    args = [str(_esbuild(folder)), str(entry), "--bundle", "--format=iife", "--log-level=error",
            "--target=es2020", f"--outfile={out}"]
    if global_name:
        args.append(f"--global-name={global_name}")
    env = dict(os.environ, NODE_PATH=str(folder / "node_modules"))
    p = subprocess.run(args, capture_output=True, text=True, timeout=300, env=env)
    if p.returncode != 0:
        raise AomitsubaError(f"{entry}: esbuild failed: {(p.stderr.strip() or 'no output')[:400]}")

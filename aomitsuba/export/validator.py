"""The Khronos glTF validator (npm ``gltf-validator``), installed once into the cache, run by node."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

from ..cache import cache_dir
from ..errors import AomitsubaError, file_error

VERSION = "2.0.0-dev.3.10"
_SCRIPT = """
const fs = require('fs');
const validator = require('gltf-validator');
const data = new Uint8Array(fs.readFileSync(process.argv[1]));
validator.validateBytes(data, {maxIssues: 200})
  .then((r) => { process.stdout.write(JSON.stringify(r)); })
  .catch((e) => { process.stderr.write(String(e)); process.exit(2); });
"""


def validator_dir() -> Path:
    return cache_dir() / "node" / f"gltf-validator-{VERSION}"


def installed() -> bool:
    return (validator_dir() / "node_modules" / "gltf-validator" / "package.json").is_file()


def npm_install(folder: Path, packages: list[str], purpose: str, check) -> None:
    """``npm install packages`` into ``folder`` (the cache); ``check()`` says it worked.
    AomitsubaError (one line) without node/npm or when the install fails (e.g. no network)."""
    npm = shutil.which("npm")
    if npm is None or shutil.which("node") is None:
        raise AomitsubaError(f"{purpose} needs node and npm (apt-get install nodejs npm)")
    folder.mkdir(parents=True, exist_ok=True)
    p = subprocess.run([npm, "install", "--no-audit", "--no-fund", "--silent", "--prefix", str(folder), *packages],
                       capture_output=True, text=True, timeout=600)
    if p.returncode != 0 or not check():
        last = (p.stderr.strip().splitlines() or ["no output"])[-1]
        raise AomitsubaError(f"npm install {' '.join(packages)} failed: {last}")


def ensure_validator() -> Path:
    """Install ``gltf-validator@VERSION`` with npm into the cache (once); returns its folder."""
    folder = validator_dir()
    if not installed():
        npm_install(folder, [f"gltf-validator@{VERSION}"], "the glTF validator", installed)
    return folder


def validate_glb(path) -> dict:
    """Run the validator on ``path``; returns its JSON report (``report["issues"]["numErrors"]``)."""
    folder = ensure_validator()
    p = subprocess.run(["node", "-e", _SCRIPT, str(Path(path).resolve())], cwd=folder,
                       capture_output=True, text=True, timeout=300)
    if p.returncode != 0:
        raise file_error(path, f"glTF validator failed to run: {p.stderr.strip()[:300]}")
    return json.loads(p.stdout)


def summary(report: dict) -> str:
    """One line: error/warning/info counts and the first few error codes."""
    iss = report["issues"]
    codes = sorted({m["code"] for m in iss.get("messages", []) if m.get("severity") == 0})
    s = f"{iss['numErrors']} errors, {iss['numWarnings']} warnings, {iss['numInfos']} infos, {iss['numHints']} hints"
    return s + (f" (errors: {', '.join(codes[:5])})" if codes else "")

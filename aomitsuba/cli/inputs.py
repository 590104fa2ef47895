"""The files a command-line spec reads, so that commands can keep their outputs off them
(:func:`aomitsuba.atomic.refuse_overwrite`)."""

from __future__ import annotations

import json
from pathlib import Path

_CHARACTER_KEYS = ("obj", "rig", "weights", "tpose", "gltf")


def _gltf_files(path: Path) -> list[Path]:
    """A glTF file and, for a ``.gltf``, the external files its buffers and images name."""
    from ..bounded import read_text
    from ..errors import AomitsubaError
    files = [path]
    if path.suffix.lower() == ".gltf" and path.is_file():
        try:
            doc = json.loads(read_text(path, "glTF file"))
            uris = [x.get("uri") for key in ("buffers", "images") for x in doc.get(key) or []
                    if isinstance(x, dict)]
        except (AomitsubaError, OSError, ValueError, RecursionError, AttributeError, TypeError):
            return files  # the loader reports the broken file itself
        files += [path.parent / u for u in uris if isinstance(u, str) and not u.startswith("data:")]
    return files


def character_files(spec: str | None) -> list[Path]:
    """The files character ``spec`` is read from: a character ``.toml`` and the files it names
    (``obj``, ``rig``, ``weights``, ``tpose``, ``gltf``), a glTF file (and a ``.gltf``'s
    buffers), or nothing for a built-in name. A TOML that cannot be read yields only itself
    (the loader then reports it)."""
    if not spec:
        return []
    from ..character.gltf_file import is_gltf, split_spec
    if spec.endswith(".toml"):
        path = Path(spec)
        files = [path]
        from ..tomlfile import read_toml
        try:
            table = read_toml(path)
        except Exception:  # noqa: BLE001 - reported by the loader, with its own message
            return files
        for key in _CHARACTER_KEYS:
            value = table.get(key)
            if isinstance(value, str):
                p = path.parent / split_spec(value)[0]
                files += _gltf_files(p) if key == "gltf" else [p]
        return files
    if is_gltf(spec):
        return _gltf_files(split_spec(spec)[0])
    return []


def motion_files(spec: str | None) -> list[Path]:
    """The files motion ``spec`` (``--motion``) is read from: a path (``.npz``, ``.bvh``), a glTF
    file with optional ``:ANIM,...``; nothing for ``synth``/``cmu`` specs."""
    if not spec or spec.split(":", 1)[0] in ("synth", "cmu"):
        return []
    text = str(spec)
    for ext in (".glb", ".gltf"):
        i = text.lower().find(ext + ":")
        if i >= 0:
            return _gltf_files(Path(text[:i + len(ext)]))
    return _gltf_files(Path(text)) if Path(text).suffix.lower() in (".glb", ".gltf") else [Path(text)]

"""Reading TOML and JSON input files with one-line errors (scene files, character files, rig,
weight and pose JSON, thresholds). Both read through :func:`aomitsuba.bounded.read_text`:
regular files only (a FIFO or device is refused, never read), bounded in size."""

from __future__ import annotations

import json
import re
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from .bounded import read_text
from .errors import file_error


def read_toml(path: Path, text: str | None = None, what: str = "TOML file") -> dict:
    """Parse a TOML file (or its ``text``, already read); syntax errors name the file and line."""
    if text is None:
        text = read_text(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        line = re.search(r"line (\d+)", str(e))
        raise file_error(path, f"invalid TOML: {e}", int(line.group(1)) if line else None) from None
    except RecursionError:
        raise file_error(path, "invalid TOML: nested too deeply") from None


def read_json(path: Path, what: str = "JSON file"):
    """Parse a JSON file; syntax errors name the file and line, deep nesting the file."""
    text = read_text(path, what)
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise file_error(path, f"invalid JSON: {e.msg}", e.lineno) from None
    except RecursionError:
        raise file_error(path, "invalid JSON: nested too deeply") from None

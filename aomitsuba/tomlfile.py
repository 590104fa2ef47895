"""Reading TOML files with one-line errors (scene files, character files, thresholds)."""

from __future__ import annotations

import re
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from .errors import file_error


def read_toml(path: Path, text: str | None = None) -> dict:
    """Parse a TOML file; syntax errors name the file and line."""
    try:
        return tomllib.loads(Path(path).read_text() if text is None else text)
    except tomllib.TOMLDecodeError as e:
        line = re.search(r"line (\d+)", str(e))
        raise file_error(path, f"invalid TOML: {e}", int(line.group(1)) if line else None) from None
    except OSError as e:
        raise file_error(path, f"cannot read ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise file_error(path, f"not UTF-8 text (byte {e.start})") from None
    except RecursionError:
        raise file_error(path, "invalid TOML: nested too deeply") from None

"""Experiments behind the committed reports: library code that ``scripts/`` wrap with argparse."""

from __future__ import annotations

from pathlib import Path


def write_report(out, result: dict, page: str, indent: int = 1) -> Path:
    """Write ``OUT.md`` (``page``) and ``OUT.json`` (``result``) for ``out`` (a path without
    suffix), each atomically (a failed write keeps the old file), making the folder; returns
    the page's path."""
    from ..atomic import write_json, write_text
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    page_path = out.with_name(out.name + ".md")
    write_text(page_path, page)
    write_json(out.with_name(out.name + ".json"), result, indent=indent)
    return page_path

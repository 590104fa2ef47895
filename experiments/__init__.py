"""Experiments behind the committed reports: library code that ``scripts/`` wrap with argparse."""

from __future__ import annotations

import re
from pathlib import Path

from aomitsuba.atomic import write_json, write_text


def write_report(out, result: dict, page: str, indent: int = 1) -> Path:
    """Write ``OUT.md`` (``page``) and ``OUT.json`` (``result``) for ``out`` (a path without
    suffix), each atomically (a failed write keeps the old file), making the folder; returns
    the page's path."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    page_path = out.with_name(out.name + ".md")
    write_text(page_path, page)
    write_json(out.with_name(out.name + ".json"), result, indent=indent)
    return page_path


def protocol_markdown(doc: str, end: str | None = None) -> str:
    """A module docstring's protocol as Markdown: from "Protocol" up to ``end`` (else the first
    blank line), reST roles and double backticks as code, lines joined except list items."""
    text = "Protocol" + doc.split("Protocol", 1)[1]
    text = text.split(end, 1)[0] if end else text.split("\n\n", 1)[0]
    text = re.sub(r":\w+:`~?\.?([^`]+)`", r"`\1`", text).replace("``", "`")
    out: list[str] = []
    for line in (ln.strip() for ln in text.strip().splitlines()):
        if not line:
            continue
        if line.startswith("- ") or not out:
            out.append(line)
        else:
            out[-1] += " " + line
    return "\n".join(out)

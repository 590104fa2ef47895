"""A minimal HTML builder for the self-contained report folder (relative links only)."""

from __future__ import annotations

import html as _html
import math
import os
from pathlib import Path

from .. import atomic

_CSS = """
body { font-family: system-ui, sans-serif; margin: 24px auto; max-width: 1240px; color: #222; }
h1 { font-size: 22px; } h2 { font-size: 18px; margin-top: 34px; border-bottom: 1px solid #ccc; }
h3 { font-size: 15px; margin-top: 20px; }
table { border-collapse: collapse; font-size: 12px; margin: 8px 0; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: right; }
th { background: #f2f2f2; } td.l, th.l { text-align: left; }
.pass { color: #176b2c; font-weight: 600; } .fail { color: #b00020; font-weight: 600; }
.banner { padding: 10px 14px; border-radius: 4px; font-size: 16px; margin: 12px 0; }
.banner.pass { background: #e3f4e7; } .banner.fail { background: #fbe4e7; }
figure { display: inline-block; margin: 6px 10px 10px 0; vertical-align: top; }
figcaption { font-size: 11px; color: #555; max-width: 640px; }
p.note { font-size: 13px; color: #444; max-width: 1000px; }
code { background: #f4f4f4; padding: 0 3px; }
nav a { margin-right: 12px; font-size: 13px; }
"""


def fmt(x, digits: int = 4) -> str:
    """Numbers for tables: floats to ``digits`` significant-ish places, inf/NaN spelled out."""
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int,)) and not isinstance(x, bool):
        return f"{x:,}"
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if math.isnan(v):
        return "n/a"
    if math.isinf(v):
        return "inf"
    if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e5):
        return f"{v:.{max(digits - 1, 1)}e}"
    return f"{v:.{digits}f}".rstrip("0").rstrip(".") if "." in f"{v:.{digits}f}" else f"{v:.{digits}f}"


class Html:
    """Accumulates a page; :meth:`write` saves it atomically."""

    def __init__(self, title: str):
        self.title = title
        self.parts: list[str] = []
        self.toc: list[tuple[str, str]] = []

    def h2(self, text: str, anchor: str) -> None:
        self.toc.append((anchor, text))
        self.parts.append(f'<h2 id="{_html.escape(anchor)}">{_html.escape(text)}</h2>')

    def h3(self, text: str) -> None:
        self.parts.append(f"<h3>{_html.escape(text)}</h3>")

    def p(self, text: str, cls: str = "note") -> None:
        """A paragraph; ``text`` is escaped except for ``<code>``/``<b>`` written as markup below."""
        esc = _html.escape(text).replace("&lt;code&gt;", "<code>").replace("&lt;/code&gt;", "</code>")
        esc = esc.replace("&lt;b&gt;", "<b>").replace("&lt;/b&gt;", "</b>")
        self.parts.append(f'<p class="{cls}">{esc}</p>')

    def banner(self, ok: bool, text: str) -> None:
        c = "pass" if ok else "fail"
        self.parts.append(f'<div class="banner {c}">{_html.escape(text)}</div>')

    def table(self, header: list[str], rows: list[list], left_cols: int = 1, classes: list | None = None) -> None:
        """Rows of cells (numbers formatted with :func:`fmt`); the first ``left_cols`` left-aligned.
        ``classes``: optional per-row dict {column index: css class} (e.g. pass/fail)."""
        out = ["<table><tr>"]
        out += [f'<th class="{"l" if i < left_cols else ""}">{_html.escape(h)}</th>' for i, h in enumerate(header)]
        out.append("</tr>")
        for r, row in enumerate(rows):
            out.append("<tr>")
            for i, cell in enumerate(row):
                cls = ["l"] if i < left_cols else []
                if classes and classes[r] and i in classes[r]:
                    cls.append(classes[r][i])
                text = cell if isinstance(cell, str) else fmt(cell)
                out.append(f'<td class="{" ".join(cls)}">{_html.escape(text)}</td>')
            out.append("</tr>")
        out.append("</table>")
        self.parts.append("".join(out))

    def figure(self, src: str, caption: str = "", width: int | None = None) -> None:
        """An image by relative path (the report folder stays self-contained)."""
        if os.path.isabs(src) or "://" in src:
            raise ValueError(f"report images must be relative paths, got {src}")
        w = f' width="{int(width)}"' if width else ""
        cap = f"<figcaption>{_html.escape(caption)}</figcaption>" if caption else ""
        self.parts.append(f'<figure><img src="{_html.escape(src)}" alt="{_html.escape(caption or src)}"{w}>{cap}</figure>')

    def raw(self, markup: str) -> None:
        self.parts.append(markup)

    def render(self) -> str:
        nav = "".join(f'<a href="#{_html.escape(a)}">{_html.escape(t)}</a>' for a, t in self.toc)
        return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
                f"<title>{_html.escape(self.title)}</title><style>{_CSS}</style></head><body>"
                f"<h1>{_html.escape(self.title)}</h1><nav>{nav}</nav>\n" + "\n".join(self.parts)
                + "\n</body></html>\n")

    def write(self, path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic.write_text(path, self.render())
        return path

"""The generated parts of the documentation site (mkdocs.yml names this file under `hooks:`).

At every `mkdocs build` it adds to the site, without copying anything into docs/:
- `cli.md`: the CLI reference, the `--help` of every command of the typer app, rendered by click
  itself (never hand-copied, so it cannot drift from the code);
- `reports/...`: every committed report under reports/ (its Markdown as pages, images, JSON and
  HTML as files), so that the docs link reports by their repository paths and `--strict`
  fails on a link to a report that does not exist;
- `results/reports.md`: the catalogue of every report, with its title and the command that
  regenerates it, read from the report itself;
- `architecture.md`: ARCHITECTURE.md as it is in the repository root.

`python scripts/docs_site.py` prints the CLI reference.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:          # document this tree's CLI, whatever is installed
    sys.path.insert(0, str(ROOT))
REPORTS = ROOT / "reports"
# reports/ paths that are outputs of local runs, not committed (see .gitignore)
_LOCAL = (re.compile(r"^demo(/|$)"), re.compile(r"(^|/)_work(/|$)"))
_DOCUMENTS = (".md", ".html")
# code a report quotes: `spans`, the first line of ``` blocks, HTML <code>
_CODE = re.compile(r"`([^`\n]+)`|^```[^\n]*\n([^\n]+)|<code>([^<]+)</code>", re.M)
_MARKER = re.compile(r"^(?:Command|Regenerate[^:\n]*):", re.M)
WIDTH = 100


def _commands(chain: tuple, path: tuple[str, ...]):
    """(path, chain of commands from the root) for a command and every command below it, in the
    app's order. Duck-typed: typer 0.29 ships its own copy of click."""
    yield path, chain
    group = chain[-1]
    if hasattr(group, "list_commands"):
        ctx = group.context_class(group, info_name=path[-1])
        for name in group.list_commands(ctx):
            cmd = group.get_command(ctx, name)
            if cmd is not None and not cmd.hidden:
                yield from _commands(chain + (cmd,), path + (name,))


def _help(chain: tuple, path: tuple[str, ...]) -> str:
    ctx = None
    for cmd, name in zip(chain, path):                  # the parents' contexts make the usage line
        ctx = cmd.context_class(cmd, info_name=name, parent=ctx, terminal_width=WIDTH, max_content_width=WIDTH)
    return chain[-1].get_help(ctx)


def cli_reference() -> str:
    """Markdown: every command's `--help`, the top-level one first."""
    import typer

    from aomitsuba.cli import app
    root = typer.main.get_command(app)
    out = ["# CLI reference", "",
           "Every command's `--help`, generated from the typer app (`aomitsuba.cli.app`) when the site "
           "is built. `aomitsuba COMMAND --help` prints the same.", ""]
    for path, chain in _commands((root,), ("aomitsuba",)):
        out += [f"## `{' '.join(path)}`", "", "```text", _help(chain, path).rstrip(), "```", ""]
    return "\n".join(out)


def report_files(root: Path = ROOT) -> list[Path]:
    """Every committed file under reports/ (local outputs left out), sorted."""
    base = root / "reports"
    return sorted(p for p in base.rglob("*") if p.is_file()
                  and not any(r.search(p.relative_to(base).as_posix()) for r in _LOCAL))


def regenerating_command(text: str) -> str | None:
    """The command a report says regenerates it: the first code after its `Command:` or
    `Regenerate...:` line, else the first script it quotes (`python scripts/...`, `bash
    scripts/...`), else the first `aomitsuba ... --out ...` command; None when it quotes none."""
    code = [(m.start(), next(g for g in m.groups() if g is not None).strip()) for m in _CODE.finditer(text)]
    runnable = [(at, c) for at, c in code if c.startswith(("python scripts/", "bash scripts/", "aomitsuba "))]
    marker = _MARKER.search(text)
    after = [c for at, c in runnable if marker and at >= marker.end()]
    scripts = [c for _, c in runnable if not c.startswith("aomitsuba ")]
    commands = [c for _, c in runnable if " --out " in c]
    return (after or scripts or commands or [None])[0]


def _title(path: Path) -> str:
    text = path.read_text(errors="replace")
    m = re.search(r"^# (.+)$", text, re.M) if path.suffix == ".md" else re.search(r"<title>(.*?)</title>", text, re.S)
    return m.group(1).strip() if m else path.stem


def report_catalogue(root: Path = ROOT) -> str:
    """Markdown: one row per report document (Markdown or HTML) under reports/, linked from
    results/reports.md, with its title and the first regenerating command it quotes."""
    rows = []
    for p in report_files(root):
        if p.suffix not in _DOCUMENTS:
            continue
        rel = p.relative_to(root).as_posix()
        command = regenerating_command(p.read_text(errors="replace"))
        cmd = f"`{command}`" if command else "in the report"
        title = _title(p).replace("|", "\\|")
        extra = " (+ `.json`)" if p.with_suffix(".json").is_file() else ""
        rows.append(f"| [{rel.removeprefix('reports/')}](../{rel}){extra} | {title} | {cmd.replace('|', '&#124;')} |")
    return "\n".join([
        "# Every report", "",
        "Every committed report under `reports/`, listed when the site is built: its title and the command "
        "that regenerates it (quoted from the report; the datasets they read are made by "
        "`bash scripts/bake_cmu_data.sh` and `scripts/bake_reports_data.sh`). The measured-results pages "
        "say what each one shows.", "",
        "| report | title | regenerate |", "|---|---|---|", *rows, ""])


def on_files(files, config):
    from mkdocs.structure.files import File
    for p in report_files():
        files.append(File.generated(config, p.relative_to(ROOT).as_posix(), abs_src_path=str(p)))
    files.append(File.generated(config, "cli.md", content=cli_reference()))
    files.append(File.generated(config, "results/reports.md", content=report_catalogue()))
    files.append(File.generated(config, "architecture.md", content=(ROOT / "ARCHITECTURE.md").read_text()))
    return files


if __name__ == "__main__":
    print(cli_reference())

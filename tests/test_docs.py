"""The documentation: the README stays a short front page whose links and report paths resolve; the
docs site's generated parts (scripts/docs_site.py) cover every command of the CLI and every
committed report; every docs/ page is in the site's nav; the API reference's example runs as
written. `make test` builds the site itself with `mkdocs build --strict` (broken links fail it)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from _scripts import load_script

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
README_MAX_LINES = 250


def _site():
    return load_script("docs_site")


def _links(text: str) -> list[str]:
    """Relative targets of Markdown links and images (no URLs, no in-page anchors)."""
    out = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if not re.match(r"[a-z]+:", target) and not target.startswith("#"):
            out.append(target.split("#")[0])
    return out


def test_readme_is_a_short_front_page():
    text = README.read_text()
    assert len(text.splitlines()) <= README_MAX_LINES
    for must in ("make demo", "make test", "aomitsuba character info", "--into", "mkdocs", "ARCHITECTURE.md",
                 "reports/accuracy_cmu.md"):
        assert must in text, must
    assert re.search(r"!\[[^\]]*\]\(reports/[^)]+\.png\)", text), "the README shows a picture from reports/"
    missing = [t for t in _links(text) if not (ROOT / t).exists()]
    assert not missing, f"README links to missing files: {missing}"
    assert not re.search(r"\[\[[^\]]*\]\([^)]*\)\]\(", text), "a link nested in a link"


def _named_report_paths(text: str) -> set[str]:
    return {m.rstrip(".,;:") for m in re.findall(r"reports/[A-Za-z0-9_./-]+", text)}


def test_report_paths_named_in_the_docs_exist():
    """Every reports/ path the README or a docs page names exists: as a file or folder, or as a
    report's --out prefix (reports/table1_cmu -> .md); reports/demo/ is what `make demo` writes."""
    bad = []
    for f in [README, ROOT / "ARCHITECTURE.md", *DOCS.rglob("*.md")]:
        for p in _named_report_paths(f.read_text()):
            p = p.rstrip("/")
            if p.startswith("reports/demo") or p.startswith("reports/**"):
                continue
            if not ((ROOT / p).exists() or (ROOT / f"{p}.md").exists()):
                bad.append(f"{f.relative_to(ROOT)}: {p}")
    assert not bad, bad


def test_cli_reference_has_every_command_and_option():
    import typer

    from aomitsuba.cli import app
    site = _site()
    text = site.cli_reference()
    root = typer.main.get_command(app)
    paths = [p for p, _ in site._commands((root,), ("aomitsuba",))]
    assert len(paths) > 20 and ("aomitsuba", "motion", "import") in paths and ("aomitsuba", "dataset", "verify") in paths
    for path, chain in site._commands((root,), ("aomitsuba",)):
        section = text.split(f"## `{' '.join(path)}`\n", 1)[1].split("\n## `", 1)[0]
        assert f"Usage: {' '.join(path)} " in section, path
        for param in getattr(chain[-1], "params", []):
            for opt in param.opts:
                if opt.startswith("-"):
                    assert opt in section, (path, opt)


def test_report_catalogue_lists_every_report():
    site = _site()
    text = site.report_catalogue()
    docs = [p for p in site.report_files() if p.suffix in (".md", ".html")]
    assert len(docs) >= 40                 # 40 on main at 5c79e89
    for p in docs:
        rel = p.relative_to(ROOT).as_posix()
        assert f"](../{rel})" in text, rel
    # the title and regenerating command come from the report itself
    rows = {re.search(r"\]\(\.\./(reports/[^)]+)\)", line).group(1): line
            for line in text.splitlines() if line.startswith("| [")}
    assert len(rows) == len(docs)
    assert "Accuracy on real motion" in rows["reports/accuracy_cmu.md"]
    expected = {"reports/accuracy_cmu.md": "`python scripts/accuracy_cmu.py --train",    # a `Regenerate:` span
                "reports/export.md": "`python scripts/bench_export.py --model-dataset",  # a ``` block
                "reports/bench/bench.md": "`aomitsuba bench --out reports/bench",       # a CLI command
                "reports/validate-makehuman/report.html": "`aomitsuba validate data/validate-makehuman-model.npz",
                "reports/proxy_synthetic_cmu.md": "`python scripts/proxy_synthetic_cmu.py"}   # not its data command
    for report, command in expected.items():
        assert command in rows[report], (report, rows[report])
    unknown = [r for r, line in rows.items() if line.endswith("| in the report |")]
    assert not unknown, f"reports that quote no regenerating command: {unknown}"
    assert not any(r.startswith("reports/demo/") for r in rows)          # `make demo`'s output, not committed


def test_every_docs_page_is_in_the_nav():
    yaml = pytest.importorskip("yaml")
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text())

    def pages(node):
        if isinstance(node, str):
            yield node
        elif isinstance(node, list):
            for x in node:
                yield from pages(x)
        elif isinstance(node, dict):
            for x in node.values():
                yield from pages(x)
    nav = set(pages(config["nav"]))
    generated = {"cli.md", "results/reports.md", "architecture.md"}
    on_disk = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")}
    assert not on_disk - nav, f"docs pages missing from mkdocs.yml's nav: {sorted(on_disk - nav)}"
    assert not nav - on_disk - generated, f"nav entries with no page: {sorted(nav - on_disk - generated)}"
    assert config["strict"] is True and config["validation"]["links"]["not_found"] == "warn"


def test_api_reference_example_runs_as_written(tmp_path):
    text = (DOCS / "api" / "index.md").read_text()
    (code,) = re.findall(r"```python\n(.*?)```", text, re.S)
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert p.returncode == 0, p.stderr[-2000:]
    errors = dict(line.split() for line in p.stdout.splitlines())
    assert set(errors) == {"ClusteredAO", "StaticAO", "ProxyAO"}
    assert float(errors["ClusteredAO"]) < float(errors["StaticAO"])
    assert float(errors["ProxyAO"]) < float(errors["StaticAO"])

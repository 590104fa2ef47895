"""CLI commands of the whole pipeline: ``aomitsuba demo`` and ``aomitsuba bench``."""

from pathlib import Path
from typing import Optional

import typer


def demo(out: Path = typer.Option(Path("reports/demo"), help="report folder"),
         character: Optional[str] = typer.Option(None, help="makehuman|procedural (default: MakeHuman "
                                                            "if its assets can be fetched)"),
         data: Path = typer.Option(Path("data/demo"), help="where the baked dataset goes"),
         browser: bool = typer.Option(True, help="check the report in headless Chromium")) -> None:
    """The whole pipeline on the embedded default: synthesize, bake, fit, export, validate."""
    from ..demo import run_demo
    run_demo(out, character, data=data, browser=browser)


def register(app: typer.Typer) -> None:
    """Add this stage's commands to the main app."""
    app.command("demo")(demo)

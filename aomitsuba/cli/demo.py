"""CLI commands of the whole pipeline: ``aomitsuba demo`` and ``aomitsuba bench``."""

from pathlib import Path
from typing import Optional

import typer


def demo(out: Path = typer.Option(Path("reports/demo"), help="report folder"),
         character: Optional[str] = typer.Option(None, help="makehuman|procedural (default: MakeHuman "
                                                            "if its assets can be fetched), a character "
                                                            "TOML, or your skinned glTF humanoid "
                                                            "model.glb (its rig is recognised)"),
         motion: Optional[str] = typer.Option(None, help="default: the shipped CMU library, retargeted "
                                                         "(validated on a subject it never saw); or the "
                                                         "character's own animations, model.glb (validated "
                                                         "on animations it never saw)"),
         data: Path = typer.Option(Path("data/demo"), help="where the baked dataset goes"),
         browser: bool = typer.Option(True, help="check the report in headless Chromium")) -> None:
    """The whole pipeline on real motion: bake, fit, export, validate (and, for your glTF
    character, the AO written into a copy of your file plus a viewer folder)."""
    from ..demo import run_demo
    run_demo(out, character, data=data, browser=browser, motion=motion)


def bench(out: Path = typer.Option(Path("reports/bench"), help="writes OUT/bench.json and OUT/bench.md"),
          character: str = typer.Option("makehuman", help="makehuman|procedural"),
          dataset: Optional[Path] = typer.Option(None, help="baked dataset to time the fit on (e.g. the "
                                                            "4130-frame training bake); default: a small "
                                                            "bake made here"),
          quick: bool = typer.Option(False, help="seconds, not minutes (small sizes; for tests)")) -> None:
    """Every headline figure in one run: bake vs embreex, GT noise, fit, evaluation, size, Dask."""
    from ..bench import run_bench
    command = f"aomitsuba bench --out {out} --character {character}" \
        + (f" --dataset {dataset}" if dataset else "") + (" --quick" if quick else "")
    run_bench(out, character, dataset=dataset, quick=quick, command=command)


def register(app: typer.Typer) -> None:
    """Add this stage's commands to the main app."""
    app.command("demo")(demo)
    app.command("bench")(bench)

"""CLI commands of the validate stage: ``aomitsuba validate``."""

from __future__ import annotations

import shlex
from pathlib import Path
from typing import Optional

import typer

from ..errors import AomitsubaError


def _ints(text: str, what: str) -> tuple[int, ...]:
    try:
        vals = tuple(int(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise AomitsubaError(f"{what} must be comma-separated integers, got {text!r}") from None
    if not vals:
        raise AomitsubaError(f"{what} is empty")
    return vals


def _patterns(text: str | None) -> tuple[str, ...]:
    """``--hold-out`` PATTERNS: comma-separated label globs (None: no explicit hold-out)."""
    if text is None:
        return ()
    pats = tuple(p.strip() for p in text.split(",") if p.strip())
    if not pats:
        raise AomitsubaError(f"--hold-out: no label pattern in {text!r}")
    return pats


def _command_line(params: dict) -> str:
    """The command that regenerates the report: positional arguments and non-default options."""
    import inspect
    sig = inspect.signature(validate)
    parts = ["aomitsuba", "validate", str(params["model"]), str(params["ds"])]
    for name, p in sig.parameters.items():
        if name in ("model", "ds"):
            continue
        v, default = params[name], p.default.default
        if v == default:
            continue
        flag = "--" + name.replace("_", "-")
        if isinstance(v, bool):
            parts.append(flag if v else "--no-" + name.replace("_", "-"))
        else:
            parts += [flag, str(v)]
    return " ".join(shlex.quote(x) for x in parts)


def validate(
        model: Path = typer.Argument(..., metavar="MODEL", help="model file (.npz from `aomitsuba fit`, or .aoz)"),
        ds: Path = typer.Argument(..., metavar="DS", help="baked dataset (zarr from `aomitsuba bake`)"),
        out: Path = typer.Option(..., "--out", help="report folder (report.html, metrics.json, img/)"),
        scene: Optional[str] = typer.Option(None, help="scene for the cameras (default: the dataset's character)"),
        thresholds: Optional[Path] = typer.Option(None, help="TOML/JSON {name = limit} overriding the defaults"),
        test_fraction: float = typer.Option(0.25, help="share of each class's sequences held out for testing"),
        hold_out: Optional[str] = typer.Option(None, "--hold-out", metavar="PATTERNS",
                                               help="comma-separated label globs (e.g. '*:s3'): exactly the "
                                                    "frames whose label matches are the test set, all others "
                                                    "train (instead of --test-fraction)"),
        image_frames: int = typer.Option(3, help="test frames rendered for image comparisons"),
        image_spp: int = typer.Option(256, help="Mitsuba per-pixel reference samples"),
        image_scale: float = typer.Option(1.0, help="scale of the scene cameras' resolution"),
        cameras: Optional[str] = typer.Option(None, help="comma-separated scene cameras to use (default all)"),
        ref_spp: int = typer.Option(4096, help="samples per vertex of the reference bake of test frames"),
        ref_frames: int = typer.Option(24, help="test frames in the reference bake"),
        bake_spps: str = typer.Option("16,64,256,1024", help="GT bake points on the speed-accuracy chart"),
        noise_spps: str = typer.Option("64,256,1024", help="training spp of the noisy-GT study"),
        noise_frames: int = typer.Option(240, help="training frames re-baked per noise level"),
        grid_clusters: str = typer.Option("2,5,10,15", help="clusters of the sensitivity grid"),
        grid_dims: str = typer.Option("2,5,10,15", help="dims of the sensitivity grid"),
        tiny_multiples: str = typer.Option("1,2,4,8", help="clusters per motion class, tiny-cluster study"),
        timing_repeats: int = typer.Option(3, help="repeats of each timing (best is kept)"),
        browser: bool = typer.Option(True, help="open the report in headless Chromium: check images, screenshot"),
        work: Optional[Path] = typer.Option(None, help="cache of extra bakes and renders (default OUT/_work); "
                                                       "reports of other models on the same dataset can share it"),
) -> None:
    """Validate a model against a dataset: HTML report, metrics.json; exit 1 when a threshold fails."""
    from ..atomic import refuse_overwrite
    from ..validate.inputs import load_inputs
    from ..validate.report import Settings, run_validation
    from ..validate.thresholds import load_thresholds
    refuse_overwrite([out] + ([work] if work else []), [model, ds, thresholds])
    limits = load_thresholds(thresholds)
    settings = Settings(test_fraction=test_fraction, image_frames=image_frames, image_spp=image_spp,
                        image_scale=image_scale, ref_spp=ref_spp, ref_frames=ref_frames,
                        bake_spps=_ints(bake_spps, "--bake-spps"), noise_spps=_ints(noise_spps, "--noise-spps"),
                        noise_frames=noise_frames, grid_clusters=_ints(grid_clusters, "--grid-clusters"),
                        grid_dims=_ints(grid_dims, "--grid-dims"),
                        tiny_multiples=_ints(tiny_multiples, "--tiny-multiples"),
                        timing_repeats=timing_repeats, browser=browser,
                        cameras=tuple(c.strip() for c in cameras.split(",") if c.strip()) if cameras else (),
                        hold_out=_patterns(hold_out))
    settings.check()
    inputs = load_inputs(model, ds, scene, work=work or out / "_work")
    command = _command_line(locals())
    metrics = run_validation(inputs, out, settings, limits, command=command)
    failed = [n for n, v in metrics["thresholds"].items() if v["passed"] is False]
    status = "PASS" if metrics["passed"] else f"FAIL ({', '.join(failed)})"
    skipped = [n for n, v in metrics["thresholds"].items() if "skipped" in v]
    if skipped:
        status += f"; skipped, no training split: {', '.join(skipped)}"
    print(f"{out / 'report.html'}: {status}")
    if not metrics["passed"]:
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    """Add this stage's commands to the main app."""
    app.command("validate")(validate)

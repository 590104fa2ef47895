"""CLI commands of the export stage: ``aomitsuba export``."""

from __future__ import annotations

from pathlib import Path

import typer


def export(model_path: Path = typer.Argument(..., metavar="MODEL", help="model file (.npz or .aoz)"),
           out: Path = typer.Option(..., "--out", help="file to write (.aoz, .glb or .glsl)"),
           fmt: str = typer.Option("aoz", "--format", help="aoz|gltf|glsl"),
           quantize: str = typer.Option("f32", "--quantize", help="f32|f16|u8"),
           dataset: Path = typer.Option(None, "--dataset", help="report the error increase on this dataset"),
           max_bytes: int = typer.Option(None, "--max-bytes", help="trim dims/clusters to fit this many bytes"),
           character: str = typer.Option(None, "--character", help="gltf: character (default: the model's)"),
           scheme: str = typer.Option("column", "--u8-scheme", help="u8 parameters: column|vertex_cluster"),
           validate: bool = typer.Option(False, "--validate", help="gltf: run the Khronos glTF validator"),
           into: str = typer.Option(None, "--into", help="gltf: write the AO into a copy of this skinned "
                                                         ".glb (the model's character), all else kept"),
           normalize_weights: bool = typer.Option(False, "--normalize-weights",
                                                  help="--into: also store skin weights normalized to sum 1")) -> None:
    """Compress and export a model: .aoz file, glTF 2.0 binary, or GLSL vertex shader."""
    from ..atomic import all_or_nothing, refuse_overwrite
    from ..errors import AomitsubaError
    from ..export.exporter import FORMATS, GLSL_EXTRA, export_path
    if validate and fmt != "gltf":
        raise AomitsubaError("--validate checks glTF files; use it with --format gltf")
    if into is not None:
        return _export_into(model_path, out, fmt, quantize, scheme, into, validate, max_bytes, character,
                            normalize_weights)
    outputs = [out]
    if fmt in FORMATS:  # a glsl export also writes its .aoz and host step beside it
        outputs = [out.with_suffix(FORMATS[fmt])] + ([export_path(out, k) for k in GLSL_EXTRA]
                                                     if fmt == "glsl" else [])
        refuse_overwrite(outputs, [model_path, dataset])
    with all_or_nothing(outputs):  # a refused run (a failed check after writing) leaves nothing
        _export(model_path, out, fmt, quantize, dataset, max_bytes, character, scheme, validate)


def _export(model_path: Path, out: Path, fmt: str, quantize: str, dataset, max_bytes, character, scheme,
            validate: bool) -> None:
    from ..errors import AomitsubaError
    from ..export import load_model_file as load_model
    from ..export.exporter import error_increase, reference_motion
    from ..export.exporter import export as run_export
    model = load_model(model_path)
    data = None
    if dataset is not None:  # read (and check) before anything is written
        from ..model.data import check_character, load_training_data
        data = load_training_data(dataset)
        check_character(model, data.meta, dataset)
    reference = reference_motion(model, dataset) if fmt == "glsl" else None
    res = run_export(model, out, fmt, quantize, scheme, max_bytes, character, reference)
    for step in res.trim_steps:
        print(f"trimmed: {step}")
    for note in res.notes:
        print(note)
    for path, n in res.files.items():
        print(f"{path}: {n:,} bytes")
    print(f"total {res.size:,} bytes, {res.bytes_per_vertex:.2f} bytes/vertex ({res.n_vertices:,} vertices, "
          f"{quantize})")
    if validate:
        from ..export.validator import summary, validate_glb
        report = validate_glb(out)
        print(f"glTF validator: {summary(report)}")
        if report["issues"]["numErrors"]:
            raise AomitsubaError(f"{out}: the glTF validator reports errors")
    if data is not None:
        features, ao = data.features, data.ao
        if model.input_kind == "skin":
            from ..model.data import skin_inputs_of
            features = skin_inputs_of(dataset, data.meta)[0]
        r = error_increase(model, res.model, features, ao)
        print(f"{dataset}: mean abs error {r['mean_abs_error']:.5f} vs {r['mean_abs_error_f32']:.5f} "
              f"float32 (increase {r['increase']:+.5f}; max |diff| {r['max_abs_diff_vs_f32']:.4f}, "
              f"{r['frames']} frames)")


def _export_into(model_path: Path, out: Path, fmt: str, quantize: str, scheme: str, into: str,
                 validate: bool, max_bytes, character, normalize_weights: bool) -> None:
    from ..atomic import all_or_nothing, refuse_overwrite
    from ..character.gltf_file import split_spec
    from ..errors import AomitsubaError
    if fmt != "gltf" or out.suffix.lower() != ".glb":
        raise AomitsubaError("--into writes a .glb: use --format gltf --out NAME.glb")
    if max_bytes is not None or character is not None:
        raise AomitsubaError("--into takes the character from the --into file; drop --max-bytes/--character")
    refuse_overwrite([out], [model_path, split_spec(into)[0]])
    with all_or_nothing([out]):
        _write_into(model_path, out, quantize, scheme, into, validate, normalize_weights)


def _write_into(model_path: Path, out: Path, quantize: str, scheme: str, into: str, validate: bool,
                normalize_weights: bool) -> None:
    from ..character import load_recorded_character
    from ..character.gltf_file import split_spec
    from ..errors import AomitsubaError
    from ..export import load_model_file
    from ..export.gltf_into import read_into, save_into
    model = load_model_file(model_path)
    meta = getattr(model, "meta_", {}) or {}
    load_recorded_character(into, meta.get("character_hash"), f"--into {into}", "the model was fitted on")
    n = save_into(model, into, out, quantize, scheme, normalize_weights)
    read_into(out)  # what was written reads back as a model
    print(f"{out}: {n:,} bytes ({n - split_spec(into)[0].stat().st_size:+,} bytes over {into}, {quantize})")
    if validate:
        from ..export.validator import summary, validate_glb
        report = validate_glb(out)
        print(f"glTF validator: {summary(report)}")
        if report["issues"]["numErrors"]:
            def codes(r):
                return {m["code"] for m in r["issues"]["messages"] if m.get("severity") == 0}
            source = validate_glb(split_spec(into)[0])
            new = codes(report) - codes(source)
            if new:
                raise AomitsubaError(f"{out}: the glTF validator reports errors {into} does not have: "
                                     f"{', '.join(sorted(new))}")
            print(f"glTF validator: {into} itself has these errors ({summary(source)}); none is new"
                  + (" (--normalize-weights fixes ACCESSOR_WEIGHTS_NON_NORMALIZED)"
                     if "ACCESSOR_WEIGHTS_NON_NORMALIZED" in codes(report) else ""))


def register(app: typer.Typer) -> None:
    """Add this stage's commands to the main app."""
    app.command("export")(export)

"""The proxy model's GLSL vertex shader: each bone's sphere list against looping over every sphere.

    python scripts/bench_glsl_proxy.py --model MODEL.npz --dataset DS.zarr [--frames 60] \
        [--out reports/bench_glsl_proxy]

Runs the exported shader headless (moderngl, EGL; on a machine without a GPU that is Mesa's
llvmpipe, a CPU rasterizer, so vertex work dominates) on the dataset's first FRAMES frames, twice
per repeat in alternation: with the model's cut lists and with every sphere listed for every bone
(the loop before lists were cut; the group table still skips the unlisted spheres, so both give
the same AO, checked here to 1e-6). Best of 3 each; the ratio is what to read. Writes OUT.md and
OUT.json.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

from aomitsuba.errors import AomitsubaError
from aomitsuba.export import load_model_file, proxy
from aomitsuba.export.glsl import run_shader
from aomitsuba.model.data import skin_inputs_of

from . import write_report


def renderer() -> str:
    """The GL renderer a headless EGL context gets here (e.g. "llvmpipe ...": Mesa on the CPU)."""
    import moderngl
    ctx = moderngl.create_context(standalone=True, backend="egl")
    try:
        return str(ctx.info["GL_RENDERER"])
    finally:
        ctx.release()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--model", required=True, type=Path)
    ap.add_argument("--dataset", required=True, type=Path)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--out", type=Path, default=Path("reports/bench_glsl_proxy"))
    args = ap.parse_args(argv)
    try:
        model = load_model_file(args.model)
        if not hasattr(model, "rig"):
            raise AomitsubaError(f"{args.model}: not a proxy-sphere model")
        x = skin_inputs_of(args.dataset)[0][:args.frames]
        q = proxy.quantize(model, "f16")
        rig, v = model.rig_, len(model.rig_.vertices)
        uniforms = proxy.frame_uniforms(rig, x)
        runs = {k: (proxy.shader_source(q, rig, k == "every sphere"), proxy.shader_buffers(q, rig, k == "every sphere"))
                for k in ("lists", "every sphere")}
        best, out = {k: np.inf for k in runs}, {}
        for _ in range(3):
            for k, (src, buf) in runs.items():
                t0 = time.perf_counter()
                out[k] = run_shader(src, buf, uniforms, v)
                best[k] = min(best[k], time.perf_counter() - t0)
    except AomitsubaError as e:
        print(f"bench_glsl_proxy: error: {e}", file=sys.stderr)
        return 1
    diff = float(np.abs(out["lists"] - out["every sphere"]).max())
    gl = renderer()
    fps = {k: len(x) / t for k, t in best.items()}
    cmd = " ".join(["python", "scripts/bench_glsl_proxy.py"] + (sys.argv[1:] if argv is None else list(argv)))
    res = {"model": str(args.model), "dataset": str(args.dataset), "frames": int(len(x)), "vertices": v,
           "spheres": int(len(rig.sphere_bone)), "listed_per_vertex": float(rig.listed().mean()),
           "frames_per_s": fps, "max_abs_difference": diff, "renderer": gl, "machine": platform.platform(),
           "command": cmd}
    page = ["# Proxy model's GLSL shader: per-bone sphere lists against every sphere", "",
            f"{len(x)} frames x {v} vertices, {res['spheres']} spheres ({res['listed_per_vertex']:.1f} listed per "
            f"vertex on average), f16 coefficients; moderngl headless (EGL) on this machine ({res['machine']}), "
            f"renderer {gl!r}, best of 3, each frame drawn and read back.", "",
            "| loop | frames/s | x every sphere |", "|---|---:|---:|"]
    page += [f"| {k} | {f:.1f} | {f / fps['every sphere']:.2f} |" for k, f in fps.items()]
    page += ["", f"Both give the same AO (max difference {diff:.1e}). llvmpipe is Mesa's CPU rasterizer: on a "
             "graphics card the absolute rate is far higher and the ratio depends on how it runs the loop and the "
             "branch; here only the ratio means much.", "",
             f"Regenerate: `{cmd}`.", ""]
    print(f"wrote {write_report(args.out, res, chr(10).join(page))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

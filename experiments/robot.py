"""A user's own glTF character end to end: RobotExpressive.glb over its own 14 animations.

Protocol (fixed before any score was seen):

- character: the file as :func:`aomitsuba.character.gltf.read_gltf` loads it (14 meshes merged
  and welded, rigid parts skinned to their joints, weights normalized);
- motion: all of its animations as native motions (:mod:`aomitsuba.motion.gltf`) at ``fps``;
- bake: ``spp`` samples per vertex, seed 0 (the dataset's standard errors give its noise);
- split by animation: the test set is every frame of :data:`TEST_ANIMATIONS` (three clips the
  models never see), the training set the other eleven;
- models fitted on the training frames (``groups`` = one sequence per animation): static AO,
  global linear, the clustered model with the library defaults (K = 5, D = 5) and (added in
  session 15, after the first three had been scored; the split unchanged) the proxy-sphere model
  with its defaults, the body parts from the rig's recognised names (``aomitsuba fit``'s default;
  the one exported and validated);
- scored by mean absolute per-vertex error on the test frames against the bake, then validated
  (:func:`aomitsuba.validate.report.run_validation`, hold-out = the test animations, reference
  bake and Mitsuba images of the test frames), and exported into a copy of the file
  (:mod:`aomitsuba.export.gltf_into`), which the Khronos validator checks.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pygltflib

from aomitsuba.bake.bake import bake
from aomitsuba.bake.dataset import Dataset
from aomitsuba.character import load_character
from aomitsuba.character.gltf import read_gltf
from aomitsuba.export.gltf_into import read_into, save_into
from aomitsuba.export.validator import installed, summary, validate_glb
from aomitsuba.model import ClusteredAO, ProxyAO
from aomitsuba.model.baselines import GlobalLinearAO, StaticAO
from aomitsuba.model.data import training_meta
from aomitsuba.model.io import model_bytes, save_model
from aomitsuba.model.spheres import ProxyRig, skin_inputs
from aomitsuba.motion.gltf import gltf_motion
from aomitsuba.validate.inputs import load_inputs
from aomitsuba.validate.report import Settings, run_validation
from aomitsuba.validate.stability import label_holdout
from aomitsuba.validate.thresholds import load_thresholds

TEST_ANIMATIONS = ("Walking", "Wave", "Yes")
DEFAULT = "proxy (the default)"


def run(robot: Path, out: Path, work: Path, spp: int = 256, fps: float = 30.0,
        validate: bool = True, browser: bool = False) -> dict:
    """Bake (resumable, under ``work``), fit, score, validate and export; returns the figures."""
    work.mkdir(parents=True, exist_ok=True)
    character, layout = read_gltf(str(robot))
    motion = gltf_motion(str(robot), None, fps)
    ds_path = work / f"robot_{fps:g}fps_{spp}spp.zarr"
    t0 = time.perf_counter()
    summary_bake = bake(character, [motion], ds_path, spp)
    ds = Dataset.open(ds_path)
    x, ao, se, labels, seq = ds.features, ds.ao, ds.std_error, ds.labels, ds.sequence
    test = label_holdout(labels, TEST_ANIMATIONS)
    train = ~test
    split = f"test = animations {', '.join(TEST_ANIMATIONS)}; train = the other {len(set(labels[train]))}"
    loaded = load_character(str(robot))     # as every command loads it (its recognised rig)
    skin = skin_inputs(loaded, ds.motions())
    models = {"static": StaticAO(), "global linear": GlobalLinearAO(),
              "clustered K=5 D=5": ClusteredAO(n_clusters=5, n_dims=5),
              DEFAULT: ProxyAO(ProxyRig.of(loaded))}
    scores = {}
    for name, m in models.items():
        inputs = skin if name == DEFAULT else x
        t = time.perf_counter()
        m.fit(inputs[train], ao[train], groups=seq[train])
        seconds = time.perf_counter() - t
        m.meta_ = training_meta(ds_path, ds.attrs, ds.attrs["n_vertices"], int(train.sum()), seconds, split)
        scores[name] = {"test_mae": float(np.abs(m.predict(inputs[test]) - ao[test]).mean()),
                        "train_mae": float(np.abs(m.predict(inputs[train]) - ao[train]).mean()),
                        "model_bytes": int(model_bytes(m)), "fit_seconds": round(seconds, 2)}
    scores[DEFAULT]["summary"] = models[DEFAULT].summary()
    model = models[DEFAULT]
    x = skin
    model_path = work / "robot_proxy.npz"
    save_model(model, model_path)
    exports = {}
    for quant, norm in (("u8", False), ("f16", True)):
        path = work / f"RobotExpressive_ao_{quant}.glb"
        n = save_into(model, str(robot), path, quant, normalize_weights=norm)
        back = read_into(path)
        gl = pygltflib.GLTF2().load(str(path))
        entry = {"bytes": n, "added_bytes": n - robot.stat().st_size, "normalize_weights": norm,
                 "max_abs_diff_vs_f32_on_test": float(np.abs(back.predict(x[test]) - model.predict(x[test])).max()),
                 "kept": {k: len(getattr(gl, k)) for k in ("meshes", "materials", "skins", "animations", "nodes")},
                 "morph_targets": sum(len(p.targets or []) for m in gl.meshes for p in m.primitives)}
        if installed():
            entry["validator"] = summary(validate_glb(path))
        exports[quant] = entry
    figures = {
        "file": str(robot), "file_bytes": robot.stat().st_size,
        "source_vertices": int(len(layout.welded)), "vertices": character.n_vertices,
        "triangles": int(len(character.faces)), "joints": len(character.skeleton),
        "primitives": len(layout.primitives),
        "animations": {str(a): int((labels == a).sum()) for a in dict.fromkeys(labels)},
        "frames": int(len(ao)), "fps": fps, "spp": spp, "features": int(x.shape[1]),
        "bake_seconds": round(summary_bake.seconds, 1), "frames_baked_this_run": summary_bake.frames_baked,
        "gt_noise_mean_std_error": float(se.mean()),
        "test_frames": int(test.sum()), "train_frames": int(train.sum()), "split": split,
        "models": scores, "exports": exports, "seconds": round(time.perf_counter() - t0, 1)}
    if validate:
        figures["validation"] = _validate(model_path, ds_path, out, work, browser)
    return figures


def _validate(model_path: Path, ds_path: Path, out: Path, work: Path, browser: bool) -> dict:
    settings = Settings(hold_out=TEST_ANIMATIONS, image_frames=2, ref_frames=12, ref_spp=4096,
                        bake_spps=(16, 64, 256), noise_spps=(64, 256), noise_frames=120,
                        grid_clusters=(2, 5, 10), grid_dims=(2, 5, 10), tiny_multiples=(1, 2),
                        timing_repeats=2, browser=browser)
    inputs = load_inputs(model_path, ds_path, None, work=work / "validate_work")
    metrics = run_validation(inputs, out / "validate", settings, load_thresholds(None),
                             command="python scripts/robot_report.py")
    keep = ("passed", "protocol", "skipped")
    return {**{k: metrics.get(k) for k in keep},
            "thresholds": {n: {"value": v.get("value"), "limit": v.get("limit"), "passed": v.get("passed")}
                           for n, v in metrics["thresholds"].items()}}

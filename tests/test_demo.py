"""The main job runs end to end on a user's glTF humanoid (small: the procedural character written
as a Mixamo-named glb, a few CMU frames, low spp): rig recognition, bake, --auto selection among
the regional family and the proxy model, the three exports, validation on the held-out subject,
the AO written into a copy of the user's file and a viewer folder. `make demo` is the full-size run
(README) on the built-in MakeHuman."""

import json

import pytest
from _scripts import load_script

from aomitsuba.demo import DemoPlan, held_out_animations, run_demo
from aomitsuba.errors import AomitsubaError
from aomitsuba.export.gltf_into import read_into


def _variant(path, naming="mixamo"):
    rv = load_script("rig_variants")
    from aomitsuba.character.procedural import build_procedural
    path.write_bytes(rv.variant_glb(build_procedural(), naming))
    return path


def test_demo_runs_end_to_end_on_a_users_glb(tmp_path):
    glb = _variant(tmp_path / "hero.glb")
    plan = DemoPlan(train_fps=0.5, test_fps=1.0, spp=8, grid_clusters=(2,), grid_dims=(2,))
    report = run_demo(tmp_path / "out", character=str(glb), plan=plan, data=tmp_path / "data", browser=False)
    assert report.is_file()
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["protocol"]["kind"] == "hold_out" and m["protocol"]["hold_out"] == ["*:s3"]
    assert m["model"]["estimator"] in ("ProxyAO", "RegionalAO")
    assert {p.suffix for p in (tmp_path / "out").iterdir()} >= {".aoz", ".glb", ".glsl", ".npz", ".html"}
    assert isinstance(m["passed"], bool)
    run = json.loads((tmp_path / "out" / "demo.json").read_text())
    assert run["passed"] == m["passed"] and list(run["stage_start_s"]) == [
        "character and motion", "bake ground truth", "fit", "export .aoz, .glb, .glsl", "validate", "done"]
    assert 0 < run["stage_start_s"]["done"] <= run["total_s"]
    into = tmp_path / "out" / "hero-ao.glb"
    assert into.is_file() and type(read_into(into)).__name__ == m["model"]["estimator"]
    from aomitsuba.export.threejs import installed
    if installed():
        assert (tmp_path / "out" / "viewer" / "index.html").is_file()


def test_held_out_animations_are_spread_and_fixed():
    names = [f"a{i}" for i in range(14)]
    held = held_out_animations(names + names[:3])           # frames repeat their labels
    assert held == ("a2", "a7", "a11") and held_out_animations(["x", "y"]) == ("y",)
    with pytest.raises(AomitsubaError, match="at least 2"):
        held_out_animations(["only"])


def test_demo_refuses_a_rig_the_library_cannot_drive(tmp_path):
    from _gltf_builder import build
    build(tmp_path / "tube.glb")
    with pytest.raises(AomitsubaError, match="not a recognised humanoid rig"):
        run_demo(tmp_path / "out", character=str(tmp_path / "tube.glb"), data=tmp_path / "data", browser=False)
    assert not (tmp_path / "data").exists() and not (tmp_path / "out").exists()


def test_own_animations_train_and_hold_out_by_animation(tmp_path):
    from _gltf_builder import add_turn_animations
    from rich.console import Console

    from aomitsuba.character import load_character
    from aomitsuba.demo import _motions
    glb = _variant(tmp_path / "hero.glb")
    add_turn_animations(glb, tmp_path / "anim.glb", [
        ("Wave", "mixamorig:LeftArm", (1, 0, 0), 60), ("Kick", "mixamorig:RightUpLeg", (1, 0, 0), 45),
        ("Nod", "mixamorig:Head", (1, 0, 0), 20)])
    ch = load_character(str(tmp_path / "anim.glb"))
    motions, hold_out, what = _motions(Console(quiet=True), ch, str(tmp_path / "anim.glb"), DemoPlan())
    assert len(motions) == 1 and motions[0].native and set(motions[0].labels) == {"Wave", "Kick", "Nod"}
    assert hold_out == ("Kick",) and what == "anim-own"

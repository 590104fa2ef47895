"""The mirror-frame choice (experiments.proxy_mirror): its rule and its page."""

from aomitsuba.character.regions import BODY_REGIONS
from experiments import proxy_mirror as pm


def _rows(a, b):
    part = {p: 0.02 for p in BODY_REGIONS}
    return {c: {"inner": e, "walk": e, "hands": 2 * e, "per_subject": {"1": e, "3": e}, "per_part": part}
            for c, e in zip(pm.CANDIDATES, (a, b))}


def test_mirror_frames_are_chosen_only_beyond_the_tie():
    assert pm.choose(_rows(0.0285, 0.0271)) == "with mirror frames"
    assert pm.choose(_rows(0.0285, 0.02845)) == "as baked"
    assert pm.choose(_rows(0.0271, 0.0285)) == "as baked"


def test_markdown_states_the_protocol_the_scores_and_the_choice():
    rows = _rows(0.0285, 0.0271)
    res = {"train": {"frames": 100, "spp": 128}, "vertices": 10, "spheres": 3, "rows": rows,
           "mirror": {"axis": 0, "posed_gap": 5e-5, "bone_pairs": 12}, "chosen": pm.choose(rows)}
    page = pm.markdown(res, "python scripts/proxy_mirror_cmu.py --train t.zarr")
    assert "Protocol" in page and "axis x, 12 bone pairs" in page
    assert "| **with mirror frames** | **0.0271** | -4.9 % |" in page and "**Chosen: with mirror frames.**" in page
    assert "Regenerate: `python scripts/proxy_mirror_cmu.py --train t.zarr`." in page

"""Where the retargeted skin passes through itself: which body part each inside vertex is in.

Issue 14's error analysis counts skin vertices inside the posed skin (a ray-parity inside
test, :func:`aomitsuba.character.inside.inside_skin`). This attributes them: for
an inside vertex of part p (:data:`aomitsuba.character.regions.BODY_REGIONS`), the part of the
nearest vertex among the *other* parts is the one it has entered (a
hand in a thigh, an upper arm in the torso). The rest pose is measured the same way, so what
the motions add is told apart from the mesh's own overlaps (eyelids, toes).

:func:`run` returns per part: inside vertices per frame, in the rest pose, and the parts they
are inside (vertices per frame); per clip: inside vertices per frame and the share that are
arm or hand vertices inside the torso or a thigh -- the case a retargeting option that keeps
the arms out of the body would address.
"""

from __future__ import annotations

import numpy as np

from aomitsuba.bake.dataset import Dataset
from aomitsuba.character import load_character
from aomitsuba.character.inside import NUDGE, entered_part, inside_skin
from aomitsuba.character.regions import BODY_REGIONS, body_regions
from aomitsuba.character.skinning import vertex_normals
from aomitsuba.motion.retarget import skin

ARMS = ("left upper arm", "right upper arm", "left forearm", "right forearm", "left hand", "right hand")
BODY = ("torso", "left thigh", "right thigh")


def _attribute(vertices, normals, faces, regions, n_parts):
    """inside [V] bool and counts [n_parts, n_parts]: (part of the vertex, part it is in)."""
    inside = inside_skin(vertices, normals, faces)
    counts = np.zeros((n_parts, n_parts), np.int64)
    for p in np.unique(regions[inside]):
        sel = np.flatnonzero(inside & (regions == p))
        into = entered_part(vertices, regions, vertices[sel] + NUDGE * normals[sel], int(p))
        counts[p] += np.bincount(into, minlength=n_parts)
    return inside, counts


def run(dataset_path, log=print) -> dict:
    """Attribute the inside vertices of every finished frame of the dataset (module docstring)."""
    ds = Dataset.open(dataset_path)
    character = load_character(ds.attrs["character"])
    names = list(BODY_REGIONS)
    regions = body_regions(character)
    n = len(names)
    faces = character.faces
    rest_inside, rest_counts = _attribute(character.vertices, vertex_normals(character.vertices, faces),
                                          faces, regions, n)
    total = np.zeros((n, n))
    per_clip, frames = {}, 0
    arm_ids = [names.index(a) for a in ARMS]
    body_ids = [names.index(b) for b in BODY]
    for m in ds.motions():
        verts, normals = skin(character, m)
        for f in range(len(verts)):
            inside, counts = _attribute(verts[f], normals[f], faces, regions, n)
            total += counts
            frames += 1
            clip = str(m.labels[f]) + "#" + str(int(m.sequence[f]))
            c = per_clip.setdefault(clip, {"frames": 0, "inside": 0, "arms_in_body": 0})
            c["frames"] += 1
            c["inside"] += int(inside.sum())
            c["arms_in_body"] += int(counts[np.ix_(arm_ids, body_ids)].sum())
        log(f"{m.source}: {frames} frames so far")
    per_part = {}
    for p, name in enumerate(names):
        into = {names[q]: round(float(total[p, q] / frames), 2) for q in np.argsort(-total[p]) if total[p, q] > 0}
        per_part[name] = {"inside_per_frame": round(float(total[p].sum() / frames), 2),
                          "inside_rest_pose": int(rest_counts[p].sum()), "inside_of": into}
    clips = {k: {"frames": v["frames"], "inside_per_frame": round(v["inside"] / v["frames"], 1),
                 "arms_in_body_per_frame": round(v["arms_in_body"] / v["frames"], 1)} for k, v in per_clip.items()}
    arms_in_body = float(total[np.ix_(arm_ids, body_ids)].sum() / frames)
    return {"dataset": str(dataset_path), "frames": frames, "vertices": int(character.n_vertices),
            "inside_per_frame": round(float(total.sum() / frames), 1), "inside_rest_pose": int(rest_inside.sum()),
            "arms_in_body_per_frame": round(arms_in_body, 1), "per_part": per_part, "per_clip": clips}


def markdown(r: dict, command: str) -> str:
    """The report page of :func:`run`'s result."""
    L = ["# Interpenetration of the retargeted skin: which part each inside vertex is in", "",
         f"Command: `{command}`  ",
         f"Dataset: `{r['dataset']}`, {r['frames']} frames, {r['vertices']} vertices. Inside test: ray parity "
         "on the posed skin with the vertex nudged 1 mm along its normal; the part entered is that of "
         "the nearest vertex of another part.", "",
         f"**{r['inside_per_frame']} vertices per frame are inside the skin** (rest pose: "
         f"{r['inside_rest_pose']}, the mesh's own overlaps). Arm and hand vertices inside the torso or a "
         f"thigh: **{r['arms_in_body_per_frame']} per frame**.", "",
         "| part | inside per frame | in the rest pose | inside which parts (vertices per frame) |",
         "|---|---:|---:|---|"]
    for name, p in r["per_part"].items():
        into = ", ".join(f"{k} {v}" for k, v in list(p["inside_of"].items())[:4])
        L.append(f"| {name} | {p['inside_per_frame']} | {p['inside_rest_pose']} | {into} |")
    L += ["", "| clip | frames | inside per frame | arms/hands in torso or thighs per frame |", "|---|---:|---:|---:|"]
    for k, c in r["per_clip"].items():
        L.append(f"| {k} | {c['frames']} | {c['inside_per_frame']} | {c['arms_in_body_per_frame']} |")
    return "\n".join(L) + "\n"

"""BVH motion capture files: reader and writer (conversion to a Motion: :mod:`.transfer`).

A BVH holds a joint hierarchy (``ROOT``/``JOINT``/``End Site`` with ``OFFSET`` and
``CHANNELS``) and a ``MOTION`` block (``Frames:``, ``Frame Time:``, one line of channel
values per frame). Rotation channels are in degrees and compose in the order listed,
each in the frame left by the previous ones: ``R = R_c1 @ R_c2 @ R_c3``. A joint's
transform is ``T(offset + position channels) @ R``; its global rotation is
``B_j = B_parent @ R_j``, so a frame of zeros puts every joint in the file's rest pose
(for CMU-style files a T-pose: Y up, facing +Z, the actor's left at +X).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..bounded import read_text
from ..errors import AomitsubaError, file_error
from .rotation import axis_rotation

CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_LOOKUP = {c.lower(): c for c in CHANNEL_NAMES}

# BVH (Y up, facing +Z) -> aomitsuba (Z up, facing -Y): (x, y, z) -> (x, -z, y).
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


@dataclass(eq=False)
class Bvh:
    """A BVH file's content.

    Attributes:
        names: J joint names, depth-first (every parent before its children).
        parents: [J] int, parent index, -1 for the root.
        offsets: [J,3] float64 joint offsets from the parent, in the file's units and axes.
        channels: per joint, its channel names in file order (subset of :data:`CHANNEL_NAMES`).
        frames: [F,C] float64 channel values, columns in joint order then channel order.
        frame_time: seconds per frame.
        end_sites: {joint index: [3] offset} for joints that end in an ``End Site``.
        path: where it was read from (used in messages).
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    frames: np.ndarray
    frame_time: float
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)
    path: str = "<bvh>"

    def __post_init__(self):
        self.names = tuple(self.names)
        self.channels = tuple(tuple(c) for c in self.channels)
        self.parents = np.asarray(self.parents, np.int64)
        self.offsets = np.asarray(self.offsets, np.float64).reshape(len(self.names), 3)
        self.frames = np.asarray(self.frames, np.float64).reshape(-1, self.n_channels)

    @property
    def n_channels(self) -> int:
        return sum(len(c) for c in self.channels)

    @property
    def n_frames(self) -> int:
        return len(self.frames)

    def channel_columns(self) -> list[slice]:
        """Per joint, the slice of :attr:`frames` columns holding its channels."""
        out, start = [], 0
        for c in self.channels:
            out.append(slice(start, start + len(c)))
            start += len(c)
        return out

    def local_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-frame local rotations [F,J,3,3] and translations [F,J,3] (offset + position channels)."""
        f, j = self.n_frames, len(self.names)
        rot = np.broadcast_to(np.eye(3), (f, j, 3, 3)).copy()
        trans = np.broadcast_to(self.offsets, (f, j, 3)).copy()
        for b, (cols, chans) in enumerate(zip(self.channel_columns(), self.channels)):
            values = self.frames[:, cols]
            for k, ch in enumerate(chans):
                axis = ch[0]
                if ch.endswith("rotation"):
                    rot[:, b] = rot[:, b] @ axis_rotation(axis, np.radians(values[:, k]))
                else:
                    trans[:, b, "XYZ".index(axis)] += values[:, k]
        return rot, trans

    def global_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-frame global rotations [F,J,3,3] and joint positions [F,J,3], file axes and units."""
        rot, trans = self.local_transforms()
        g_rot, g_pos = np.empty_like(rot), np.empty_like(trans)
        for b, p in enumerate(self.parents):
            if p < 0:
                g_rot[:, b], g_pos[:, b] = rot[:, b], trans[:, b]
            else:
                g_rot[:, b] = g_rot[:, p] @ rot[:, b]
                g_pos[:, b] = g_pos[:, p] + np.einsum("fij,fj->fi", g_rot[:, p], trans[:, b])
        return g_rot, g_pos

    def rest_points(self) -> np.ndarray:
        """[J+E,3] positions of all joints and end sites in the all-zero pose (file axes)."""
        pos = np.zeros((len(self.names), 3))
        for b, p in enumerate(self.parents):
            pos[b] = self.offsets[b] + (pos[p] if p >= 0 else 0.0)
        ends = [pos[b] + off for b, off in self.end_sites.items()]
        return np.concatenate([pos, np.reshape(ends, (-1, 3))])


# ---------------------------------------------------------------------------------- reading

class _Tokens:
    """Whitespace tokens of the hierarchy block with their line numbers."""

    def __init__(self, path, lines):
        self.path, self.items, self.i = path, [], 0
        for n, line in enumerate(lines, 1):
            self.items.extend((tok, n) for tok in line.split())

    def peek(self):
        return self.items[self.i] if self.i < len(self.items) else (None, self.last_line)

    @property
    def last_line(self):
        return self.items[-1][1] if self.items else 1

    def next(self, what: str):
        if self.i >= len(self.items):
            raise file_error(self.path, f"file ends early: expected {what}", self.last_line)
        tok = self.items[self.i]
        self.i += 1
        return tok

    def expect(self, word: str):
        tok, line = self.next(repr(word))
        if tok != word:
            raise file_error(self.path, f"expected {word!r}, found {tok!r}", line)
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise file_error(self.path, f"{what}: {tok!r} is not a number", line) from None
        if not np.isfinite(value):
            raise file_error(self.path, f"{what}: {tok!r} is not finite", line)
        if abs(value) > MAX_VALUE:
            raise file_error(self.path, f"{what}: {tok!r} is beyond +-{MAX_VALUE:g}", line)
        return value


MAX_DEPTH = 256        # joints nested deeper than any skeleton (CMU files: ~12)
MAX_VALUE = 1e6        # |channel value| beyond this is no pose (degrees, or file units)
MIN_FRAME_TIME, MAX_FRAME_TIME = 1e-4, 10.0   # seconds per frame: 10 kHz to 0.1 Hz


def _parse_joint(tk: _Tokens, name: str, parent: int, out: dict, depth: int = 0) -> None:
    if depth > MAX_DEPTH:
        _, line = tk.peek()
        raise file_error(tk.path, f"joints nested more than {MAX_DEPTH} deep (at {name!r})", line)
    index = len(out["names"])
    out["names"].append(name)
    out["parents"].append(parent)
    tk.expect("{")
    tk.expect("OFFSET")
    out["offsets"].append([tk.number(f"OFFSET of {name}") for _ in range(3)])
    channels: list[str] = []
    tok, line = tk.peek()
    if tok == "CHANNELS":
        tk.next("CHANNELS")
        count = tk.number(f"CHANNELS count of {name}")
        if count != int(count) or not 0 <= count <= 6:
            raise file_error(tk.path, f"joint {name!r}: channel count {count:g} is not 0..6", line)
        for k in range(int(count)):
            tok, line = tk.next(f"channel {k + 1} of {int(count)} for {name!r}")
            canon = _CHANNEL_LOOKUP.get(tok.lower())
            if canon is None:
                raise file_error(tk.path, f"joint {name!r}: CHANNELS {int(count)} lists {k} channel"
                                          f"{'s' if k != 1 else ''}, then {tok!r} (expected a "
                                          f"channel name like Zrotation)", line)
            if canon in channels:
                raise file_error(tk.path, f"joint {name!r}: channel {canon} listed twice", line)
            channels.append(canon)
    out["channels"].append(tuple(channels))
    while True:
        tok, line = tk.next(f"'}}' closing joint {name!r}")
        if tok == "}":
            return
        if tok == "JOINT":
            child, _ = tk.next("joint name")
            _parse_joint(tk, child, index, out, depth + 1)
        elif tok == "End":
            tk.expect("Site")
            tk.expect("{")
            tk.expect("OFFSET")
            if index in out["end_sites"]:
                raise file_error(tk.path, f"joint {name!r} has two End Sites", line)
            out["end_sites"][index] = np.array([tk.number(f"End Site OFFSET of {name}")
                                                for _ in range(3)])
            tk.expect("}")
        else:
            raise file_error(tk.path, f"unknown keyword {tok!r} in joint {name!r}", line)


def read_bvh(path) -> Bvh:
    """Read a BVH file. Malformed input raises AomitsubaError naming the file and line."""
    path = Path(path)
    # not a FIFO or device, bounded; a leading BOM is fine
    lines = read_text(path, "BVH file", encoding="utf-8-sig").splitlines()
    motion_at = next((n for n, line in enumerate(lines) if line.strip() == "MOTION"), None)
    if motion_at is None:
        raise file_error(path, "no MOTION section (file truncated?)", max(len(lines), 1))
    tk = _Tokens(path, lines[:motion_at])
    tok, line = tk.next("HIERARCHY")
    if tok != "HIERARCHY":
        raise file_error(path, f"expected 'HIERARCHY', found {tok!r}", line)
    tk.expect("ROOT")
    root, _ = tk.next("root joint name")
    h = {"names": [], "parents": [], "offsets": [], "channels": [], "end_sites": {}}
    _parse_joint(tk, root, -1, h)
    tok, line = tk.peek()
    if tok is not None:
        raise file_error(path, f"unexpected {tok!r} after the hierarchy (only one ROOT is supported)",
                         line)
    if len(set(h["names"])) != len(h["names"]):
        dup = sorted({n for n in h["names"] if h["names"].count(n) > 1})
        raise file_error(path, f"duplicate joint names: {', '.join(dup)}")

    n_frames, frame_time, first = _parse_motion_header(path, lines, motion_at)
    n_channels = sum(len(c) for c in h["channels"])
    frames = _parse_frames(path, lines, first, n_frames, n_channels)
    return Bvh(tuple(h["names"]), np.array(h["parents"]), np.array(h["offsets"]), h["channels"],
               frames, frame_time, h["end_sites"], str(path))


def _parse_motion_header(path, lines, motion_at):
    """(frames, frame_time, index of the first frame line) from the lines after MOTION."""
    header = []
    n = motion_at + 1
    while len(header) < 2:
        if n >= len(lines):
            raise file_error(path, "file ends early: expected 'Frames:' and 'Frame Time:'", len(lines))
        if lines[n].strip():
            header.append((n, lines[n].strip()))
        n += 1
    (n1, l1), (n2, l2) = header
    n_frames = _header_value(path, n1, l1, "Frames:", "N", int, "frame count", "an integer")
    if n_frames < 0:
        raise file_error(path, f"negative frame count {n_frames}", n1 + 1)
    frame_time = _header_value(path, n2, l2, "Frame Time:", "seconds", float, "frame time", "a number")
    if not MIN_FRAME_TIME <= frame_time <= MAX_FRAME_TIME:   # also NaN and inf
        raise file_error(path, f"frame time must be in [{MIN_FRAME_TIME:g}, {MAX_FRAME_TIME:g}] seconds, "
                               f"got {frame_time}", n2 + 1)
    return n_frames, frame_time, n


def _header_value(path, n: int, line: str, key: str, unit: str, cast, what: str, kind: str):
    """The value after ``key`` on MOTION header line ``n`` (0-based), or a file:line error."""
    if not line.startswith(key):
        raise file_error(path, f"expected '{key} {unit}', found {line!r}", n + 1)
    try:
        return cast(line[len(key):])
    except ValueError:
        raise file_error(path, f"{what} {line[len(key):].strip()!r} is not {kind}", n + 1) from None


def _parse_frames(path, lines, first, n_frames, n_channels) -> np.ndarray:
    rows, numbers = [], []
    for n in range(first, len(lines)):
        parts = lines[n].split()
        if not parts:
            continue
        if len(rows) == n_frames:
            raise file_error(path, f"more frame lines than 'Frames: {n_frames}'", n + 1)
        if len(parts) != n_channels:
            raise file_error(path, f"frame {len(rows)} has {len(parts)} values, the hierarchy "
                                   f"declares {n_channels} channels", n + 1)
        rows.append(parts)
        numbers.append(n + 1)
    if len(rows) < n_frames:
        raise file_error(path, f"file ends after {len(rows)} of {n_frames} frames (truncated?)",
                         max(len(lines), 1))
    try:
        frames = np.array(rows, dtype=np.float64).reshape(n_frames, n_channels)
    except ValueError:  # find the offending line for the message
        for parts, n in zip(rows, numbers):
            for tok in parts:
                try:
                    float(tok)
                except ValueError:
                    raise file_error(path, f"{tok!r} is not a number", n) from None
        raise
    bad = ~(np.abs(frames) <= MAX_VALUE)   # also NaN
    if bad.any():
        r, c = np.argwhere(bad)[0]
        what = "non-finite value" if not np.isfinite(frames[r, c]) else f"value beyond +-{MAX_VALUE:g}"
        raise file_error(path, f"{what} {rows[r][c]!r}", numbers[r])
    return frames


# ---------------------------------------------------------------------------------- writing

def write_bvh(bvh: Bvh, path) -> None:
    """Write ``bvh`` to ``path`` atomically; floats use repr precision, so reading it back is exact."""
    path = Path(path)
    out = ["HIERARCHY"]
    children = {j: [k for k, p in enumerate(bvh.parents) if p == j] for j in range(len(bvh.names))}

    def num(v) -> str:
        return repr(float(v))

    def joint(j: int, depth: int) -> None:
        pad = "\t" * depth
        kind = "ROOT" if bvh.parents[j] < 0 else "JOINT"
        out.append(f"{pad}{kind} {bvh.names[j]}")
        out.append(pad + "{")
        out.append(f"{pad}\tOFFSET {' '.join(num(v) for v in bvh.offsets[j])}")
        if bvh.channels[j]:
            out.append(f"{pad}\tCHANNELS {len(bvh.channels[j])} {' '.join(bvh.channels[j])}")
        for k in children[j]:
            joint(k, depth + 1)
        if j in bvh.end_sites:
            out.extend([f"{pad}\tEnd Site", f"{pad}\t{{",
                        f"{pad}\t\tOFFSET {' '.join(num(v) for v in bvh.end_sites[j])}", f"{pad}\t}}"])
        out.append(pad + "}")

    roots = [j for j, p in enumerate(bvh.parents) if p < 0]
    if len(roots) != 1:
        raise AomitsubaError(f"{path}: a BVH needs exactly one root joint, got {len(roots)}")
    joint(roots[0], 0)
    out += ["MOTION", f"Frames: {bvh.n_frames}", f"Frame Time: {num(bvh.frame_time)}"]
    out += [" ".join(map(repr, row)) for row in bvh.frames.tolist()]
    with atomic_path(path) as tmp, open(tmp, "w") as fh:
        fh.write("\n".join(out) + "\n")

"""Chunk markers and checksums of a bake dataset (:class:`ChunkMarkers`, a part of
:class:`~aomitsuba.bake.dataset.Dataset`): which frames are finished, and whether they are intact.

Atomicity: zarr writes every chunk file by temp file + rename. A bake chunk writes all its
arrays, then its marker ``done/<chunk>.json`` (temp + rename, last); a chunk without a marker,
or whose marker covers other frames (the dataset grew into it), is baked again. Readers see
only frames of marked chunks, so a ``kill -9`` never exposes or corrupts a finished frame.

Integrity: a chunk's marker ``done/<chunk>.json`` records ``start``, ``stop``, the bake stats
(``frames``, ``rays``, ``seconds``) and a sha256 of every per-frame array it wrote (``arrays``;
markers written before per-array sums hold one ``sha256`` of AO and std_error).
:meth:`~ChunkMarkers.verify` re-hashes the finished chunks; :meth:`~ChunkMarkers.require_intact`
is the one-line error every reader raises on a failing one; :meth:`~ChunkMarkers.forget_chunks`
unmarks chunks so a bake bakes them again (see ``docs/reliability.md``).

Trust (issue 34): the store's attributes carry ``attrs_sha256``, a sha256 over all the others
(:func:`attrs_digest`; every attribute write goes through :meth:`ChunkMarkers._update_attrs`),
so edited classes, motions, settings, ``n_frames`` or ``chunk_frames`` are refused at open.
Each marker records its chunk's ``identity`` (:meth:`~ChunkMarkers.chunk_identity`: its
index and frames, the bake settings and character, and the motion entries it covers by content
hash and place), so a chunk moved within the store or copied from another bake fails
:meth:`~ChunkMarkers.verify`; so does a marker that covers other frames than its place's
(moved or edited) or is not a marker. :meth:`~ChunkMarkers.lost_markers` finds chunks whose
arrays are all written but whose marker is gone (a deleted marker or ``done/``).
Stores written before these keys verify as before (no attribute checksum, no identity).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..bounded import read_text
from ..errors import AomitsubaError, file_error

DIGEST_KEY = "attrs_sha256"
#: attributes that change as a store grows or is upgraded: not part of a chunk's identity
VOLATILE = (DIGEST_KEY, "motions", "classes", "n_frames", "versions", "feature_version", "feature_dim")


def _canonical(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True).encode()


def attrs_digest(attrs: dict) -> str:
    """sha256 over every attribute but ``attrs_sha256`` itself, as JSON stores them."""
    plain = json.loads(_canonical({k: v for k, v in attrs.items() if k != DIGEST_KEY}))
    return hashlib.sha256(_canonical(plain)).hexdigest()


def _write_json_atomic(path: Path, data) -> None:
    with atomic_path(path) as tmp, open(tmp, "w") as f:
        json.dump(data, f)
        f.flush()
        os.fsync(f.fileno())


class ChunkMarkers:
    """The chunk markers of a :class:`~aomitsuba.bake.dataset.Dataset` (a mixin: the dataset
    provides ``path``, ``_group``, ``arrays``, ``n_frames``, ``n_chunks``, ``chunk_range`` and
    ``_need_writable``)."""

    def _marker(self, chunk: int) -> Path:
        return self.path / "done" / f"{chunk:08d}.json"

    def _update_attrs(self, changes: dict) -> None:
        """Write ``changes`` to the store's attributes together with their new checksum."""
        merged = {**dict(self._group.attrs), **changes}
        self._group.attrs.update({**changes, DIGEST_KEY: attrs_digest(merged)})

    def check_attrs(self) -> None:
        """AomitsubaError naming the store when its attributes fail their checksum (edited)."""
        a = dict(self._group.attrs)
        if DIGEST_KEY in a and a[DIGEST_KEY] != attrs_digest(a):
            raise file_error(self.path, "attributes fail their checksum (zarr.json edited after the bake: "
                                        "classes, motions, settings or frame counts cannot be trusted); "
                                        "restore it or bake again")

    def chunk_identity(self, chunk: int, attrs: dict | None = None) -> str:
        """sha256 of what chunk ``chunk`` is: its index and frames, the store's settings and
        character (attributes but ``VOLATILE``), and each motion entry it covers (content
        hash, offset, count)."""
        a = dict(self._group.attrs) if attrs is None else attrs
        start, stop = self.chunk_range(chunk)
        fixed = {k: v for k, v in a.items() if k not in VOLATILE}
        covers = [[e.get("hash"), e.get("offset"), e.get("count")] for e in a.get("motions") or []
                  if isinstance(e, dict) and isinstance(e.get("offset"), int) and isinstance(e.get("count"), int)
                  and e["offset"] < stop and e["offset"] + e["count"] > start]
        return hashlib.sha256(_canonical({"chunk": chunk, "start": start, "stop": stop, "settings": fixed,
                                          "motions": covers})).hexdigest()

    def _marker_problem(self, chunk: int) -> str | None:
        """Why the marker file of an unfinished chunk is not trustworthy, or None (no marker,
        or one a grown store left: same start, fewer frames, re-baked by the next bake)."""
        path = self._marker(chunk)
        if not path.exists():
            return None
        try:
            m = json.loads(read_text(path, "chunk marker"))   # a FIFO is refused, never read
        except (AomitsubaError, ValueError, RecursionError):
            return "its marker is not valid JSON"
        start, stop = self.chunk_range(chunk)
        if not isinstance(m, dict):
            return "its marker is not a JSON object"
        if m.get("chunk", chunk) != chunk or m.get("start") != start or not (
                isinstance(m.get("stop"), int) and start < m["stop"] < stop):
            return f"its marker is chunk {m.get('chunk')!r}'s, frames [{m.get('start')!r}, {m.get('stop')!r}) (moved or edited)"
        return None

    def lost_markers(self) -> list[int]:
        """Unfinished chunks (no marker) whose every array is fully written: their marker was
        deleted (or a bake was killed in the instant between its last array and its marker)."""
        lost = []
        last = self.arrays[-1]   # write_chunk writes the arrays in this order, then the marker
        arr = self._group[last]
        for c in range(self.n_chunks):
            if self._marker(c).exists():
                continue
            a, b = self.chunk_range(c)
            try:
                data = np.asarray(arr[a:b])
            except Exception:   # an undecodable chunk file: not a finished chunk
                continue
            fill = arr.fill_value
            unwritten = np.isnan(data) if data.dtype.kind == "f" else data == fill
            if len(data) and not unwritten.any():
                lost.append(c)
        return lost

    def _finished_marker(self, chunk: int) -> dict | None:
        """The chunk's marker if it exists, parses and covers the chunk's current frames."""
        try:
            m = json.loads(read_text(self._marker(chunk), "chunk marker"))
        except (AomitsubaError, ValueError, RecursionError):
            return None
        if not isinstance(m, dict):   # valid JSON, but not a marker
            return None
        return m if [m.get("start"), m.get("stop")] == list(self.chunk_range(chunk)) else None

    def chunk_done(self, chunk: int) -> bool:
        """The chunk's marker exists and covers the chunk's current frames."""
        return self._finished_marker(chunk) is not None

    def chunk_stats(self, chunk: int) -> dict:
        """The stats a finished chunk's marker records (frames, rays, seconds; {} if none)."""
        m = self._finished_marker(chunk) or {}
        return {k: m[k] for k in ("frames", "rays", "seconds") if k in m}

    def pending_chunks(self) -> list[int]:
        return [c for c in range(self.n_chunks) if not self.chunk_done(c)]

    def done_mask(self) -> np.ndarray:
        """[F] bool: frames of finished chunks."""
        mask = np.zeros(self.n_frames, bool)
        for c in range(self.n_chunks):
            if self.chunk_done(c):
                a, b = self.chunk_range(c)
                mask[a:b] = True
        return mask

    def write_chunk(self, chunk: int, arrays: dict[str, np.ndarray], stats: dict | None = None) -> None:
        """Write every per-frame array of ``chunk``, then its marker (last, atomically)."""
        self._need_writable()
        a, b = self.chunk_range(chunk)
        missing = [k for k in self.arrays if k not in arrays]
        if missing:
            raise AomitsubaError(f"chunk {chunk}: missing arrays {', '.join(missing)}")
        marker = self._marker(chunk)
        marker.unlink(missing_ok=True)  # rewriting a grown chunk: unfinished until the new marker
        digest = hashlib.sha256()
        sums = {}
        for name in self.arrays:
            arr = self._group[name]
            data = np.asarray(arrays[name]).astype(arr.dtype)
            if data.shape != (b - a, *arr.shape[1:]):
                raise AomitsubaError(f"chunk {chunk}: {name} has shape {data.shape}, expected "
                                     f"{(b - a, *arr.shape[1:])}")
            arr[a:b] = data
            sums[name] = hashlib.sha256(np.ascontiguousarray(data).tobytes()).hexdigest()
            if name in ("ao", "std_error"):
                digest.update(np.ascontiguousarray(data).tobytes())
        _write_json_atomic(marker, {"chunk": chunk, "start": a, "stop": b, "identity": self.chunk_identity(chunk),
                                    "sha256": digest.hexdigest(), "arrays": sums, **(stats or {})})

    def verify(self) -> list[int]:
        """Finished chunks whose stored arrays no longer match their marker's checksums (every
        per-frame array; markers written before per-array sums: AO and std_error), or that
        cannot be read at all (truncated or garbage chunk files), whose identity is another
        chunk's or another bake's, and chunks whose marker is not theirs (moved, edited)."""
        return sorted(self.verify_arrays())

    def verify_arrays(self) -> dict[int, list[str]]:
        """{chunk: the arrays of it that fail} for every bad finished chunk (see :meth:`verify`)."""
        bad = {}
        attrs = dict(self._group.attrs)
        for c in range(self.n_chunks):
            m = self._finished_marker(c)   # read once: unfinished chunks have nothing to check
            if m is None:
                problem = self._marker_problem(c)
                if problem:
                    bad[c] = [problem]
                continue
            if "identity" in m and m["identity"] != self.chunk_identity(c, attrs):
                bad[c] = ["identity: a chunk of another place or another bake"]
                continue
            a, b = self.chunk_range(c)
            sums = m.get("arrays")
            names = self.arrays if isinstance(sums, dict) else ("ao", "std_error")
            data = {}
            for n in names:
                try:
                    data[n] = np.ascontiguousarray(self._group[n][a:b]).tobytes()
                except Exception:  # an undecodable chunk file is as bad as a wrong one
                    data[n] = None
            if isinstance(sums, dict):
                wrong = [n for n in names if data[n] is None
                         or hashlib.sha256(data[n]).hexdigest() != sums.get(n)]
            elif any(v is None for v in data.values()):
                wrong = [n for n, v in data.items() if v is None]
            else:
                ok = hashlib.sha256(data["ao"] + data["std_error"]).hexdigest() == m.get("sha256")
                wrong = [] if ok else ["ao or std_error"]
            if wrong:
                bad[c] = wrong
        return bad

    def forget_chunks(self, chunks) -> None:
        """Mark ``chunks`` unfinished (their markers removed), so a bake re-bakes them."""
        self._need_writable()
        for c in chunks:
            self._marker(c).unlink(missing_ok=True)

    def require_intact(self) -> None:
        """AomitsubaError naming the dataset if any finished chunk fails its checksums or its
        identity, or has a marker that is not its own (:meth:`verify`), or lost its marker
        (:meth:`lost_markers`): a reader never uses corrupt frames, nor drops finished ones,
        silently."""
        bad = self.verify_arrays()
        lost = [] if bad else self.lost_markers()
        if lost:
            shown = ", ".join(map(str, lost[:12])) + (", ..." if len(lost) > 12 else "")
            raise file_error(self.path, f"chunk(s) {shown} hold all their arrays but no marker in done/ "
                                        "(deleted?): their frames would be dropped; rerun the bake to "
                                        "re-bake them")
        if bad:
            shown = "; ".join(f"chunk {c} ({', '.join(v)})" for c, v in list(bad.items())[:6]) \
                + ("; ..." if len(bad) > 6 else "")
            raise file_error(self.path, f"{len(bad)} chunk(s) fail their checksums (corrupt or missing "
                                        f"chunk files: {shown}); rerun the bake to re-bake them")

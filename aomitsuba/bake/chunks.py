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
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..errors import AomitsubaError, file_error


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

    def _finished_marker(self, chunk: int) -> dict | None:
        """The chunk's marker if it exists, parses and covers the chunk's current frames."""
        try:
            with open(self._marker(chunk)) as f:
                m = json.load(f)
        except (OSError, ValueError, RecursionError):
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
        _write_json_atomic(marker, {"chunk": chunk, "start": a, "stop": b,
                                    "sha256": digest.hexdigest(), "arrays": sums, **(stats or {})})

    def verify(self) -> list[int]:
        """Finished chunks whose stored arrays no longer match their marker's checksums (every
        per-frame array; markers written before per-array sums: AO and std_error), or that
        cannot be read at all (truncated or garbage chunk files)."""
        return sorted(self.verify_arrays())

    def verify_arrays(self) -> dict[int, list[str]]:
        """{chunk: the arrays of it that fail} for every bad finished chunk (see :meth:`verify`)."""
        bad = {}
        for c in range(self.n_chunks):
            m = self._finished_marker(c)   # read once: unfinished chunks have nothing to check
            if m is None:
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
        """AomitsubaError naming the dataset if any finished chunk fails its checksums
        (:meth:`verify`): a reader never uses corrupt frames silently."""
        bad = self.verify_arrays()
        if bad:
            shown = "; ".join(f"chunk {c} ({', '.join(v)})" for c, v in list(bad.items())[:6]) \
                + ("; ..." if len(bad) > 6 else "")
            raise file_error(self.path, f"{len(bad)} chunk(s) fail their checksums (corrupt or missing "
                                        f"chunk files: {shown}); rerun the bake to re-bake them")

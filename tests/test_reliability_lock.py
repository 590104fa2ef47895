"""Issue 34, item 1: deleting ``.<store>.lock`` while a bake runs cannot lead to two writers, nor
to a plan the first bake cannot resume. The holder checks before each chunk that the lock file
is still the one it locked (and stops with one line when not); taking the lock checks it after
``flock``; and a bake that would have to bake chunks of motions it was not given is refused
before the store changes."""

import fcntl
import os

import pytest

from aomitsuba.bake import lock as lock_mod
from aomitsuba.bake.bake import bake
from aomitsuba.bake.dataset import Dataset
from aomitsuba.bake.lock import lock_path, store_lock
from aomitsuba.character import load_character
from aomitsuba.errors import AomitsubaError
from aomitsuba.motion.synth import synthesize


@pytest.fixture(scope="module")
def character():
    return load_character("procedural")


def _state(out):
    """What a refused bake must not change: the store's attributes and its markers."""
    return (out / "zarr.json").read_bytes(), sorted(p.name for p in (out / "done").iterdir())


def test_the_lock_checks_that_its_file_is_still_the_one_it_holds(tmp_path):
    out = tmp_path / "ds.zarr"
    with store_lock(out) as lock:
        lock.check()
        lock_path(out).unlink()
        with pytest.raises(AomitsubaError, match="lock file of .* was removed or replaced"):
            lock.check()
        with store_lock(out):   # a second bake can lock the new file...
            with pytest.raises(AomitsubaError, match="removed or replaced") as e:
                lock.check()      # ...so the first one, checking, stops
    assert str(e.value).startswith(f"{lock_path(out)}: ") and "\n" not in str(e.value)


def test_a_lock_file_removed_between_open_and_flock_is_not_trusted(tmp_path, monkeypatch):
    out = tmp_path / "ds.zarr"
    real, calls = fcntl.flock, []

    def flock_after_removal(fd, op):
        if not calls:   # someone removes the file just after this process opened it
            lock_path(out).unlink()
        calls.append(op)
        return real(fd, op)
    monkeypatch.setattr(lock_mod.fcntl, "flock", flock_after_removal)
    with store_lock(out) as lock:
        lock.check()                 # holds the file now at the path
        monkeypatch.setattr(lock_mod.fcntl, "flock", real)
        with pytest.raises(AomitsubaError, match="another bake is writing"):
            with store_lock(out):
                pass
    assert len(calls) == 2


class Stop(Exception):
    pass


def test_a_bake_whose_lock_file_is_deleted_stops_and_a_second_bake_cannot_change_its_plan(tmp_path, character):
    out = tmp_path / "ds.zarr"
    first, other = synthesize(frames=30, seed=1), synthesize(frames=10, seed=2)
    seen = []

    def meanwhile(p):   # after the first chunk: the lock file is deleted, a second bake starts
        if p.frames_this_run and not seen:
            before = _state(out)
            lock_path(out).unlink()
            with pytest.raises(AomitsubaError, match="motions not given: .*nothing was changed") as e:
                bake(character, [other], out, spp=4, chunk_frames=10)
            seen.append(str(e.value))
            assert _state(out) == before
    with pytest.raises(AomitsubaError, match="removed or replaced while this bake ran"):
        bake(character, [first], out, spp=4, chunk_frames=10, progress=meanwhile)
    assert seen and Dataset.open(out).pending_chunks() == [1, 2]
    assert bake(character, [first], out, spp=4, chunk_frames=10).chunks_baked == 2   # the first resumes
    assert bake(character, [other], out, spp=4, chunk_frames=10).chunks_baked == 1   # then the second extends
    ds = Dataset.open(out)
    assert ds.n_frames == 40 and ds.pending_chunks() == [] and ds.verify() == []


def test_extending_without_the_motions_of_unfinished_chunks_is_refused_before_any_change(tmp_path, character):
    out = tmp_path / "ds.zarr"
    first, other = synthesize(frames=25, seed=1), synthesize(frames=10, seed=2)

    def killed(p):
        if p.frames_this_run:
            raise Stop
    with pytest.raises(Stop):
        bake(character, [first], out, spp=4, chunk_frames=10, progress=killed)
    before = _state(out)
    with pytest.raises(AomitsubaError, match=r"motions not given: '.*' \(frames :, in chunk 1\)"):
        bake(character, [other], out, spp=4, chunk_frames=10)
    assert _state(out) == before
    bake(character, [first], out, spp=4, chunk_frames=10)    # finished, but its last chunk is partial
    before = _state(out)
    with pytest.raises(AomitsubaError, match=r"the partial last one .* \(frames :, in chunk 2\)"):
        bake(character, [other], out, spp=4, chunk_frames=10)   # would grow chunk 2, which needs `first`
    assert _state(out) == before
    s = bake(character, [first, other], out, spp=4, chunk_frames=10)
    assert s.frames_total == 35 and Dataset.open(out).verify() == []
    assert os.path.exists(lock_path(out))

"""Issue 34, item 3: one line for every failure. Bad input: exit 1, one line naming the file;
anything unexpected: exit 2, one ``aomitsuba: internal error:`` line (traceback only with
AOMITSUBA_DEBUG=1, else in a log file the line names); Ctrl-C: one line, exit 130; warnings:
one ``aomitsuba: warning:`` line each."""

import os
import re
import signal
import time
import warnings
from contextlib import contextmanager

import numpy as np
import pytest

from aomitsuba.cli import app, main
from aomitsuba.errors import AomitsubaError, Note


@contextmanager
def _command(fn):
    """``fn`` as the temporary command ``probe``."""
    app.command("probe")(fn)
    try:
        yield
    finally:
        app.registered_commands.pop()


def _lines(err: str) -> list[str]:
    return [x for x in err.split("\n") if x]


def test_an_unexpected_exception_is_one_line_and_a_log(capsys, monkeypatch):
    monkeypatch.delenv("AOMITSUBA_DEBUG", raising=False)

    def probe():
        {}["missing key"]
    with _command(probe):
        assert main(["probe"]) == 2
    err = capsys.readouterr().err
    assert len(_lines(err)) == 1 and err.startswith("aomitsuba: internal error: KeyError: 'missing key'")
    log = re.search(r"traceback in (\S+);", err).group(1)
    text = open(log).read()
    os.unlink(log)
    assert "Traceback (most recent call last)" in text and "in probe" in text


def test_debug_prints_the_traceback(capsys, monkeypatch):
    monkeypatch.setenv("AOMITSUBA_DEBUG", "1")

    def probe():
        raise TypeError("boom")
    with _command(probe):
        assert main(["probe"]) == 2
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and _lines(err)[-1] == "aomitsuba: internal error: TypeError: boom"


def test_ctrl_c_is_one_line_and_exit_130(capsys):
    def probe():
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)
        raise AssertionError("not interrupted")
    before = signal.getsignal(signal.SIGINT)
    with _command(probe):
        assert main(["probe"]) == 130
    assert capsys.readouterr().err == "aomitsuba: interrupted\n"
    assert signal.getsignal(signal.SIGINT) is before


def test_warnings_are_one_line_each(capsys):
    def probe():
        with np.errstate(divide="warn"):
            np.log(np.zeros(3))
        warnings.warn("two\nlines", UserWarning)
        warnings.warn("weights normalized", Note)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        with _command(probe):
            assert main(["probe"]) == 0
    lines = _lines(capsys.readouterr().err)
    assert lines == ["aomitsuba: warning: RuntimeWarning: divide by zero encountered in log",
                     "aomitsuba: warning: UserWarning: two lines", "aomitsuba: note: weights normalized"]


def test_memory_and_recursion_errors_without_a_file_are_one_line(capsys):
    for exc, words in ((MemoryError, "out of memory"), (RecursionError, "nested too deeply")):
        def probe():
            raise exc()
        with _command(probe):
            assert main(["probe"]) == 1
        err = capsys.readouterr().err
        assert len(_lines(err)) == 1 and words in err


def test_multi_line_messages_become_one_line(capsys):
    def probe():
        raise AomitsubaError("x.toml: first\nsecond")
    with _command(probe):
        assert main(["probe"]) == 1
    assert capsys.readouterr().err == "aomitsuba: error: x.toml: first second\n"


@pytest.mark.parametrize("text", ["a = " + "[" * 50000 + "]" * 50000, "a = " + "{b = " * 50000 + "}" * 50000])
def test_deeply_nested_toml_names_the_file(tmp_path, capsys, text):
    toml = tmp_path / "deep.toml"
    toml.write_text(text)
    assert main(["pose", "--character", str(toml), "--out", str(tmp_path / "o.obj")]) == 1
    err = capsys.readouterr().err
    assert len(_lines(err)) == 1 and f"{toml}" in err and "Traceback" not in err
    assert not (tmp_path / "o.obj").exists()


def test_deeply_nested_json_names_the_file(tmp_path):
    from aomitsuba.motion.deepmimic import read_deepmimic
    p = tmp_path / "clip.txt"
    p.write_text("[" * 100000 + "]" * 100000)
    with pytest.raises(AomitsubaError, match=f"{p}: invalid JSON: nested too deeply"):
        read_deepmimic(p)

"""Fixtures of the browser tests (``pytest_plugins = ["_browser"]``): headless Chromium with
three.js installed, one browser per test module, and a check that fails a test on any console
error or uncaught exception of the page."""

import shutil

import pytest


@pytest.fixture(scope="module")
def chromium():
    from aomitsuba.validate.browser import find_chromium
    path = find_chromium()
    if path is None:
        pytest.skip("chromium not installed (Debian: apt-get install chromium)")
    if shutil.which("node") is None or shutil.which("npm") is None:
        pytest.skip("node/npm not installed: cannot install three.js")
    from aomitsuba.errors import AomitsubaError
    from aomitsuba.export.threejs import ensure_threejs
    try:
        ensure_threejs()
    except AomitsubaError as e:  # e.g. no network on first install (as the validator's tests)
        pytest.skip(f"three.js unavailable: {e}")
    return path


@pytest.fixture(scope="module")
def browser(chromium):
    from aomitsuba.export.cdp import Browser
    with Browser(chromium, 640, 720) as b:
        yield b


@pytest.fixture(autouse=True)
def _no_console_errors(request):
    """Every test that used the browser fails on a console error or uncaught exception."""
    if "browser" not in request.fixturenames:
        yield
        return
    b = request.getfixturevalue("browser")
    start = len(b.messages)
    yield
    errors = [m for m in b.messages[start:] if m["level"] == "error"]
    assert not errors, errors



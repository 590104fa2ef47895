"""Open an HTML report in headless Chromium: check that every image loads, take a screenshot.

The check runs on a temporary copy of the page in the same folder (so relative links resolve)
with a small script appended that, once the page has loaded, marks each ``<img>`` with
``data-loaded="1"`` when ``img.complete && img.naturalWidth > 0``; Chromium's ``--dump-dom``
prints the resulting DOM. Chromium runs with a fresh profile and no network services.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

from ..atomic import atomic_path
from ..errors import AomitsubaError

CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--no-first-run", "--disable-sync", "--hide-scrollbars",
         "--mute-audio", "--disable-dev-shm-usage")

_MARK = """
<script>
window.addEventListener('load', function () {
  var imgs = document.getElementsByTagName('img');
  for (var i = 0; i < imgs.length; i++) {
    imgs[i].setAttribute('data-loaded', (imgs[i].complete && imgs[i].naturalWidth > 0) ? '1' : '0');
  }
  document.body.setAttribute('data-checked', String(imgs.length));
  document.body.setAttribute('data-height', String(document.documentElement.scrollHeight));
});
</script>
"""


def find_chromium() -> str | None:
    """Path of a Chromium executable, or None."""
    for c in CHROMIUM_CANDIDATES:
        p = shutil.which(c)
        if p:
            return p
    return None


def _run(chromium: str, args: list[str], timeout: float) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory(prefix="aomitsuba-chromium-") as profile:
        cmd = [chromium, *FLAGS, f"--user-data-dir={profile}", *args]
        env = dict(os.environ, HOME=profile)
        try:
            return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
        except subprocess.TimeoutExpired:
            raise AomitsubaError(f"chromium did not finish within {timeout:.0f} s") from None
        except OSError as e:
            raise AomitsubaError(f"{chromium}: cannot run chromium ({e.strerror or e})") from None


def check_report(html: Path, screenshot: Path | None = None, width: int = 1280, max_height: int = 30000,
                 timeout: float = 120.0, chromium: str | None = None) -> dict:
    """Load ``html`` in headless Chromium.

    The screenshot is ``width`` wide and as tall as the page (at most ``max_height``).

    Returns:
        {"images": n, "loaded": n_ok, "broken": [src, ...], "screenshot": path or None}
    Raises:
        AomitsubaError if Chromium is missing or the page could not be checked.
    """
    html = Path(html).resolve()
    chromium = chromium or find_chromium()
    if chromium is None:
        raise AomitsubaError("chromium not found (Debian: apt-get install chromium)")
    if not html.exists():
        raise AomitsubaError(f"{html}: no such report")
    text = html.read_text(encoding="utf-8")
    probe = html.with_name(f".browser-check-{os.getpid()}.html")
    probe.write_text(text.replace("</body>", _MARK + "</body>") if "</body>" in text else text + _MARK,
                     encoding="utf-8")
    try:
        p = _run(chromium, [f"--window-size={width},1000", "--virtual-time-budget=10000", "--dump-dom",
                        probe.as_uri()], timeout)
    finally:
        probe.unlink(missing_ok=True)
    dom = p.stdout
    if "data-checked" not in dom:
        tail = (p.stderr.strip().splitlines() or ["no output"])[-1]
        raise AomitsubaError(f"{html}: chromium did not run the page's load check ({tail})")
    tags = re.findall(r"<img\b[^>]*>", dom)
    broken = [(re.search(r'src="([^"]*)"', t) or re.search(r"()", t)).group(1)
              for t in tags if 'data-loaded="1"' not in t]
    m = re.search(r'data-height="(\d+)"', dom)
    height = min(max_height, max(200, int(m.group(1)) if m else 2000))
    shot = None
    if screenshot is not None:
        screenshot = Path(screenshot).resolve()
        with atomic_path(screenshot) as tmp:
            _run(chromium, [f"--screenshot={tmp}", f"--window-size={width},{height}",
                            "--virtual-time-budget=10000", html.as_uri()], timeout)
            if not tmp.exists():
                raise AomitsubaError(f"{html}: chromium wrote no screenshot")
        shot = str(screenshot)
    return {"images": len(tags), "loaded": len(tags) - len(broken), "broken": broken, "screenshot": shot}

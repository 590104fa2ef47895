"""A small headless-Chromium driver over the DevTools protocol (``--remote-debugging-pipe``).

Used to check and time the web viewer (:mod:`.viewer`): open a page, wait until a JavaScript
condition holds, evaluate expressions, and collect every console message, uncaught exception
and browser log entry the page caused (so a check can fail on any console error). No
dependency beyond the standard library: Chromium reads protocol messages from fd 3 and writes
them to fd 4, each a JSON object terminated by a NUL byte.

WebGL here runs on SwiftShader (Chromium's CPU implementation; ``--enable-unsafe-swiftshader``
allows it without a GPU), so timings measure a CPU rasterizer, not a graphics card.
"""

from __future__ import annotations

import base64
import functools
import http.server
import json
import os
import queue
import subprocess
import tempfile
import threading
import time
from contextlib import contextmanager

from ..atomic import write_bytes
from ..errors import AomitsubaError

FLAGS = ("--headless", "--no-sandbox", "--disable-background-networking", "--disable-component-update",
         "--no-first-run", "--disable-sync", "--hide-scrollbars", "--mute-audio", "--disable-dev-shm-usage",
         "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
         "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
         "--remote-debugging-pipe")


class Browser:
    """One headless Chromium with one page (a context manager).

    ``messages``: every console call, exception and log entry so far, as
    ``{"level": "error"|"warning"|"info"|..., "text": str}``.
    """

    def __init__(self, chromium: str, width: int = 640, height: int = 480, timeout: float = 60.0):
        self.timeout = timeout
        self.messages: list[dict] = []
        self._profile = tempfile.TemporaryDirectory(prefix="aomitsuba-cdp-")
        to_child, self._w = os.pipe()
        self._r, from_child = os.pipe()

        def fds():  # in the child: fd 3 = commands in, fd 4 = replies out (inheritable)
            a, b = os.dup(to_child), os.dup(from_child)  # above 4: the pipes may sit on 3 or 4
            os.dup2(a, 3)
            os.dup2(b, 4)

        env = dict(os.environ, HOME=self._profile.name)
        try:
            self._proc = subprocess.Popen([chromium, *FLAGS, f"--user-data-dir={self._profile.name}",
                                           f"--window-size={width},{height}", "about:blank"],
                                          stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL, preexec_fn=fds, close_fds=False, env=env)
        except OSError as e:
            raise AomitsubaError(f"{chromium}: cannot run chromium ({e.strerror or e})") from None
        finally:
            os.close(to_child)
            os.close(from_child)
        self._id = 0
        self._replies: dict[int, dict] = {}
        self._events: queue.Queue = queue.Queue()
        self._lock = threading.Condition()
        self._closed = False
        threading.Thread(target=self._read, daemon=True).start()
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self._session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Runtime", "Log", "Page"):
            self.call(f"{domain}.enable", session=True)
        self.call("Emulation.setDeviceMetricsOverride", {"width": width, "height": height,
                                                         "deviceScaleFactor": 1, "mobile": False}, session=True)

    # protocol -----------------------------------------------------------------------------
    def _read(self) -> None:
        buf = b""
        while True:
            try:
                chunk = os.read(self._r, 1 << 16)
            except OSError:
                chunk = b""
            if not chunk:
                with self._lock:
                    self._closed = True
                    self._lock.notify_all()
                return
            buf += chunk
            *msgs, buf = buf.split(b"\0")
            for raw in msgs:
                m = json.loads(raw)
                if "id" in m:
                    with self._lock:
                        self._replies[m["id"]] = m
                        self._lock.notify_all()
                else:
                    self._event(m)

    def _event(self, m: dict) -> None:
        p = m.get("params", {})
        if m.get("method") == "Runtime.consoleAPICalled":
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", []))
            self.messages.append({"level": {"warning": "warning", "error": "error", "assert": "error"}
                                  .get(p.get("type"), p.get("type", "log")), "text": text})
        elif m.get("method") == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            text = d.get("exception", {}).get("description") or d.get("text", "exception")
            self.messages.append({"level": "error", "text": text})
        elif m.get("method") == "Log.entryAdded":
            e = p.get("entry", {})
            text = e.get("text", "") + (f" ({e['url']})" if e.get("url") else "")
            self.messages.append({"level": e.get("level", "info"), "text": text})

    def call(self, method: str, params: dict | None = None, session: bool = False, timeout: float | None = None):
        """Send one command; returns its ``result`` (raises AomitsubaError on a protocol error)."""
        with self._lock:
            self._id += 1
            i = self._id
        msg = {"id": i, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = self._session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        end = time.monotonic() + (timeout or self.timeout)
        with self._lock:
            while i not in self._replies:
                left = end - time.monotonic()
                if left <= 0 or self._closed:
                    raise AomitsubaError(f"chromium did not answer {method} within {timeout or self.timeout:.0f} s")
                self._lock.wait(left)
            reply = self._replies.pop(i)
        if "error" in reply:
            raise AomitsubaError(f"chromium: {method}: {reply['error'].get('message')}")
        return reply.get("result", {})

    # page ---------------------------------------------------------------------------------
    def open(self, url: str) -> None:
        """Navigate the page to ``url``; returns once the new document is the page's (so a
        following :meth:`wait_for` cannot see the previous page)."""
        r = self.call("Page.navigate", {"url": url}, session=True)
        if r.get("errorText"):
            raise AomitsubaError(f"{url}: {r['errorText']}")
        self.wait_for(f"location.href === {json.dumps(url)}")

    def evaluate(self, expression: str, timeout: float | None = None):
        """The value of a JavaScript expression (promises are awaited)."""
        r = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True, "awaitPromise": True},
                      session=True, timeout=timeout)
        if "exceptionDetails" in r:
            d = r["exceptionDetails"]
            raise AomitsubaError(f"page: {d.get('exception', {}).get('description') or d.get('text')}")
        return r.get("result", {}).get("value")

    def wait_for(self, expression: str, timeout: float | None = None, poll: float = 0.1):
        """Poll ``expression`` until it is truthy; returns its value. Raises AomitsubaError on
        timeout, naming the page's errors so far."""
        end = time.monotonic() + (timeout or self.timeout)
        while True:
            try:
                v = self.evaluate(expression)
            except AomitsubaError as e:  # the page is between documents: ask again
                if "context" not in str(e).lower():
                    raise
                v = None
            if v:
                return v
            if time.monotonic() > end:
                errs = "; ".join(m["text"] for m in self.errors()[:3]) or "no console errors"
                raise AomitsubaError(f"page: {expression!r} not true within {timeout or self.timeout:.0f} s ({errs})")
            time.sleep(poll)

    def screenshot(self, path) -> None:
        """Write a PNG of the page as it is now (``Page.captureScreenshot``)."""
        write_bytes(path, base64.b64decode(self.call("Page.captureScreenshot", {"format": "png"}, session=True)["data"]))

    def errors(self) -> list[dict]:
        """The console errors (and uncaught exceptions) so far."""
        return [m for m in self.messages if m["level"] == "error"]

    def close(self) -> None:
        try:
            self.call("Browser.close", timeout=10)
        except AomitsubaError:
            pass
        try:
            self._proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        for fd in (self._w, self._r):
            try:
                os.close(fd)
            except OSError:
                pass
        self._profile.cleanup()

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@contextmanager
def serve(folder):
    """A quiet static HTTP server of ``folder`` on 127.0.0.1 (ES modules and a user's web
    server need one; ``file://`` pages cannot import modules); yields its URL."""
    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *a):
            pass
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Quiet, directory=str(folder)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()

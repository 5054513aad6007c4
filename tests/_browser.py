"""Headless Chromium driven over the DevTools protocol, with the standard library only.

``--remote-debugging-pipe`` makes Chromium read protocol commands from its file descriptor 3 and write
replies and events to descriptor 4, each message one JSON object ending in a NUL byte: no websocket, no
selenium. ``Browser.open(url)`` opens a tab and attaches to it (a flat session), after which ``call``
sends a command to that tab and ``evaluate`` runs an expression in the page.

    with Browser() as b:
        b.open("file:///tmp/page.html")
        b.evaluate("document.title")
"""
from __future__ import annotations

import json
import os
import select
import shutil
import subprocess
import tempfile
import time

__all__ = ["Browser", "chromium_path"]


def chromium_path() -> str | None:
    """The Chromium executable (Debian's ``chromium`` package), or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


class Browser:
    def __init__(self, *, width: int = 1400, height: int = 1000, timeout_s: float = 30.0):
        exe = chromium_path()
        if exe is None:
            raise FileNotFoundError("no chromium executable on PATH")
        self.timeout_s = timeout_s
        self._profile = tempfile.mkdtemp(prefix="miccheck-chromium-")
        to_child, self._w = os.pipe()  # we write commands, Chromium reads them as fd 3
        self._r, from_child = os.pipe()  # Chromium writes to fd 4, we read

        def fds():  # runs in the child before exec; pass_fds keeps 3 and 4 open
            os.dup2(to_child, 3)
            os.dup2(from_child, 4)

        self._log = tempfile.TemporaryFile()  # Chromium's stderr (a pipe could fill and stall it)
        self.proc = subprocess.Popen(
            [exe, "--headless=new", "--no-sandbox", "--disable-gpu", "--remote-debugging-pipe",
             "--disable-audio-output", "--autoplay-policy=no-user-gesture-required", "--no-first-run",
             "--disable-extensions", "--mute-audio", f"--user-data-dir={self._profile}",
             f"--window-size={width},{height}", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=self._log,
            preexec_fn=fds, pass_fds=(3, 4))
        os.close(to_child)
        os.close(from_child)
        self._buf = b""
        self._next_id = 0
        self.events: list[dict] = []  # every protocol event received so far
        self.session: str | None = None
        self.size = (width, height)

    # ----------------------------------------------------------- protocol
    def _read_message(self, deadline: float) -> dict:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._r], [], [], left)[0]:
                raise TimeoutError("no reply from chromium")
            chunk = os.read(self._r, 1 << 20)
            if not chunk:
                raise ConnectionError("chromium closed the pipe: " + self.log()[-2000:])
            self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method: str, params: dict | None = None, *, browser: bool = False) -> dict:
        """Send one command (to the attached tab unless ``browser``) and return its result."""
        self._next_id += 1
        msg = {"id": self._next_id, "method": method, "params": params or {}}
        if self.session and not browser:
            msg["sessionId"] = self.session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + self.timeout_s
        while True:
            reply = self._read_message(deadline)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def open(self, url: str) -> None:
        """Open ``url`` in a new tab of the window's size and attach to it (page events enabled)."""
        target = self.call("Target.createTarget", {"url": "about:blank"}, browser=True)["targetId"]
        self.session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True},
                                 browser=True)["sessionId"]
        self.call("Page.enable")
        self.call("Emulation.setDeviceMetricsOverride",
                  {"width": self.size[0], "height": self.size[1], "deviceScaleFactor": 1, "mobile": False})
        self.call("Page.navigate", {"url": url})

    def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page (JSON-serialisable values)."""
        r = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True, "awaitPromise": True})
        if "exceptionDetails" in r:
            raise RuntimeError(f"{expression}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def wait_for(self, expression: str, timeout_s: float = 20.0):
        """Poll ``expression`` until it is truthy; returns its value."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                value = self.evaluate(expression)
            except RuntimeError:
                value = None
            if value:
                return value
            if time.monotonic() > deadline:
                raise TimeoutError(f"{expression} stayed falsy for {timeout_s} s")
            time.sleep(0.1)

    def click(self, x: float, y: float) -> None:
        """A real left click (press and release) at page coordinates (CSS pixels)."""
        for kind in ("mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", {"type": kind, "x": x, "y": y, "button": "left", "clickCount": 1})

    def screenshot(self, path, *, full_page: bool = False) -> None:
        import base64

        r = self.call("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": full_page})
        with open(path, "wb") as f:
            f.write(base64.b64decode(r["data"]))

    def log(self) -> str:
        """What Chromium wrote to stderr so far."""
        self._log.seek(0)
        return self._log.read().decode(errors="replace")

    # ----------------------------------------------------------- lifetime
    def close(self) -> None:
        try:
            if self.proc.poll() is None:
                try:
                    self.call("Browser.close", browser=True)
                except Exception:
                    pass
                try:
                    self.proc.wait(5)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait(5)
        finally:
            os.close(self._w)
            os.close(self._r)
            self._log.close()
            shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

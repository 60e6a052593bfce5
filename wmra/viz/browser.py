"""Headless Chromium driven over the DevTools protocol: load a page, wait, screenshot.

Used to test the meshcat page in a real browser and to render viewer images for the docs.
A one-shot ``chromium --screenshot`` cannot wait for a websocket-fed scene to arrive
(a large scene, e.g. a long animation, arrives after the shot is taken); here the caller
waits for a JavaScript condition first.

Needs a Chromium binary (Debian's ``chromium``); WebGL runs on SwiftShader, no GPU.

>>> from wmra.viz.browser import HeadlessChromium  # doctest: +SKIP
>>> with HeadlessChromium(640, 480) as browser:  # doctest: +SKIP
...     browser.open(url)
...     browser.wait_for("typeof viewer !== 'undefined'")
...     image = browser.screenshot()  # (480, 640, 3) uint8
"""

from __future__ import annotations

import asyncio
import base64
import collections
import io
import json
import logging
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
import urllib.request
from typing import Any

import numpy as np

from ..errors import InvalidValueError, ViewerError

__all__ = ["CHROMIUM_FLAGS", "HeadlessChromium", "find_chromium", "remove_profile"]

logger = logging.getLogger(__name__)

#: Flags for a headless, offline, sandbox-free Chromium with software WebGL.
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--hide-scrollbars",
    "--mute-audio",
)

_CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_chromium() -> str | None:
    """Path of a Chromium binary (``$WMRA_CHROMIUM`` first), or None."""
    env = os.environ.get("WMRA_CHROMIUM")
    if env:
        return env if shutil.which(env) else None
    for name in _CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


def remove_profile(path: str, attempts: int = 40, wait: float = 0.05) -> bool:
    """Remove a browser profile directory; True once it is gone.

    A process that is still ending can add files while the tree is removed ("Directory
    not empty"), so the removal is retried for ``attempts × wait`` [s]; what is then left
    is logged and left (a stray temporary directory, never an error for the caller).
    """
    for _ in range(attempts):
        try:
            shutil.rmtree(path)
            return True
        except FileNotFoundError:
            return True
        except OSError:
            time.sleep(wait)
    logger.warning("could not remove the browser profile %s; left behind", path)
    return False


class HeadlessChromium:
    """One headless Chromium with one page, controlled over the DevTools protocol.

    Args:
        width: Viewport width [px].
        height: Viewport height [px].
        binary: Chromium executable; default :func:`find_chromium`.
        timeout: Start-up and per-call timeout [s].

    Raises:
        ViewerError: No Chromium, or it did not start.
    """

    def __init__(
        self, width: int = 800, height: int = 600, *, binary: str | None = None, timeout: float = 30
    ) -> None:
        if not (16 <= int(width) <= 8192 and 16 <= int(height) <= 8192):
            raise InvalidValueError(f"viewport {width}x{height} px outside 16..8192 px")
        if not timeout > 0:
            raise InvalidValueError(f"timeout must be > 0 s, got {timeout}")
        binary = binary or find_chromium()
        if binary is None:
            raise ViewerError(
                f"no Chromium found (looked for {', '.join(_CANDIDATES)} and $WMRA_CHROMIUM); "
                "on Debian: apt-get install chromium"
            )
        self.width, self.height, self.timeout = int(width), int(height), float(timeout)
        self._profile = tempfile.mkdtemp(prefix="wmra-chromium-")
        cmd = [
            binary,
            *CHROMIUM_FLAGS,
            f"--window-size={self.width},{self.height}",
            "--remote-debugging-port=0",
            f"--user-data-dir={self._profile}",
            "about:blank",
        ]
        # its own process group: close() ends Chromium's helper processes too, which
        # otherwise go on writing into the profile while it is being removed
        self._proc = subprocess.Popen(
            cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            start_new_session=True,
        )  # fmt: skip
        self._stderr: collections.deque[str] = collections.deque(maxlen=200)
        self._devtools: str | None = None
        self._ready = threading.Event()
        threading.Thread(target=self._drain, daemon=True).start()
        self._loop = asyncio.new_event_loop()
        self._ws: Any = None
        self._next_id = 0
        try:
            if not self._ready.wait(self.timeout) or self._devtools is None:
                raise ViewerError(
                    f"Chromium did not start within {self.timeout:g} s: "
                    + " | ".join(list(self._stderr)[-3:])
                )
            self._connect()
        except BaseException:
            self.close()
            raise

    # -- process and connection -----------------------------------------------------------
    def _drain(self) -> None:
        assert self._proc.stderr is not None
        for raw in self._proc.stderr:
            line = raw.decode("utf-8", "replace").rstrip()
            self._stderr.append(line)
            if self._devtools is None and "DevTools listening on ws://" in line:
                self._devtools = line.split("DevTools listening on ", 1)[1].strip()
                self._ready.set()
        self._ready.set()  # the process ended

    def _connect(self) -> None:
        from tornado.websocket import websocket_connect

        assert self._devtools is not None
        http = "http://" + self._devtools.split("//", 1)[1].split("/", 1)[0]
        deadline = time.monotonic() + self.timeout
        page = None
        while page is None:
            with urllib.request.urlopen(f"{http}/json/list", timeout=self.timeout) as resp:
                targets = json.loads(resp.read().decode("utf-8"))
            page = next((t for t in targets if t.get("type") == "page"), None)
            if page is None:
                if time.monotonic() > deadline:
                    raise ViewerError("Chromium opened no page target")
                time.sleep(0.05)

        async def connect() -> Any:
            return await websocket_connect(page["webSocketDebuggerUrl"], max_message_size=1 << 30)

        self._ws = self._run(connect())
        self.call(
            "Emulation.setDeviceMetricsOverride",
            width=self.width,
            height=self.height,
            deviceScaleFactor=1,
            mobile=False,
        )

    def _run(self, awaitable: Any) -> Any:
        return self._loop.run_until_complete(asyncio.wait_for(awaitable, self.timeout))

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        """Send one DevTools command and return its result.

        Raises:
            ViewerError: The browser answered with an error, or the link closed.
        """
        if self._ws is None:
            raise ViewerError("the browser is closed")
        self._next_id += 1
        msg_id = self._next_id
        text = json.dumps({"id": msg_id, "method": method, "params": params})

        async def send() -> None:
            await self._ws.write_message(text)

        async def receive() -> Any:
            return await self._ws.read_message()

        self._run(send())
        while True:
            raw = self._run(receive())
            if raw is None:
                raise ViewerError(f"the browser closed the DevTools link during {method}")
            msg = json.loads(raw)
            if msg.get("id") == msg_id:
                if "error" in msg:
                    raise ViewerError(f"{method}: {msg['error'].get('message', msg['error'])}")
                return msg.get("result", {})

    # -- page ------------------------------------------------------------------------
    def open(self, url: str) -> None:
        """Load ``url`` and wait until the document has loaded."""
        if not url.startswith(("http://", "https://", "file://", "about:")):
            raise InvalidValueError(f"not a URL: {url!r}")
        result = self.call("Page.navigate", url=url)
        if result.get("errorText"):
            raise ViewerError(f"cannot load {url}: {result['errorText']}")
        self.wait_for("document.readyState === 'complete'")

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression in the page (a promise is awaited).

        Raises:
            ViewerError: The expression threw.
        """
        result = self.call(
            "Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True
        )
        if "exceptionDetails" in result:
            details = result["exceptionDetails"]
            text = details.get("exception", {}).get("description") or details.get("text")
            raise ViewerError(f"JavaScript error in {expression!r}: {text}")
        return result.get("result", {}).get("value")

    def wait_for(self, expression: str, timeout: float | None = None, poll: float = 0.1) -> Any:
        """Poll a JavaScript expression until it is truthy; return its value.

        Raises:
            ViewerError: Still falsy after ``timeout`` [s] (default: the browser's).
        """
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        last: Any = None
        while True:
            try:
                last = self.evaluate(expression)
            except ViewerError as exc:  # e.g. a global not defined yet
                last = str(exc)
            else:
                if last:
                    return last
            if time.monotonic() > deadline:
                raise ViewerError(f"timed out waiting for {expression!r} (last: {last!r})")
            time.sleep(poll)

    def screenshot(self) -> np.ndarray:
        """The viewport as an (height, width, 3) uint8 RGB image."""
        from PIL import Image

        data = self.call("Page.captureScreenshot", format="png")["data"]
        with Image.open(io.BytesIO(base64.b64decode(data))) as img:
            return np.asarray(img.convert("RGB")).copy()

    # -- life cycle --------------------------------------------------------------------
    def close(self) -> None:
        """Close the page and end the browser process."""
        if self._ws is not None:
            try:
                self._ws.close()
            except Exception:  # already gone
                pass
            self._ws = None
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        try:  # the helper processes (renderer, GPU, crash handler) of its group
            os.killpg(self._proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        if not self._loop.is_closed():
            self._loop.close()
        remove_profile(self._profile)

    def __enter__(self) -> HeadlessChromium:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        proc = getattr(self, "_proc", None)
        if proc is not None and proc.poll() is None:
            proc.kill()

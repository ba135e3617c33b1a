"""A headless Chromium (Debian's package, installed by tools/setup.sh) driven over its DevTools
protocol, for the console's system test: load a page, evaluate JavaScript, click, screenshot.
Nothing is downloaded: the protocol is a websocket (websocket-client) to the browser we start."""

from __future__ import annotations

import base64
import contextlib
import itertools
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import websocket


def chromium() -> str | None:
    return shutil.which('chromium') or shutil.which('chromium-browser')


class Browser:
    """One headless browser with one page; always close() it (a context manager)."""

    def __init__(self, width: int = 1200, height: int = 760, timeout_s: float = 30.0):
        self._profile = Path(tempfile.mkdtemp(prefix='console-browser-'))
        self._log = open(self._profile.parent / f'{self._profile.name}.log', 'w')  # noqa: SIM115
        # root in a container: no sandbox; no GPU here
        self.proc = subprocess.Popen(
            [chromium(), '--headless', '--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage',
             '--no-first-run', '--remote-debugging-port=0', f'--user-data-dir={self._profile}',
             f'--window-size={width},{height}', 'about:blank'],
            stdout=subprocess.DEVNULL, stderr=self._log, start_new_session=True)
        self._ids = itertools.count(1)
        self.ws = None
        try:
            port_file = self._profile / 'DevToolsActivePort'
            deadline = time.monotonic() + timeout_s
            while not (port_file.exists() and len(port_file.read_text().split()) >= 2):
                if time.monotonic() > deadline or self.proc.poll() is not None:
                    raise RuntimeError(f'chromium did not start: {self.log()}')
                time.sleep(0.1)
            port = int(port_file.read_text().split()[0])
            with urllib.request.urlopen(f'http://127.0.0.1:{port}/json/list', timeout=10) as answer:
                page = next(t for t in json.load(answer) if t['type'] == 'page')
            self.ws = websocket.create_connection(page['webSocketDebuggerUrl'], timeout=timeout_s,
                                                  suppress_origin=True)
        except Exception:
            self.close()
            raise

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def log(self) -> str:
        self._log.flush()
        return Path(self._log.name).read_text(errors='replace')[-2000:]

    def call(self, method: str, **params) -> dict:
        """One DevTools command; its result (events in between are skipped)."""
        msg_id = next(self._ids)
        self.ws.send(json.dumps({'id': msg_id, 'method': method, 'params': params}))
        while True:
            answer = json.loads(self.ws.recv())
            if answer.get('id') == msg_id:
                if 'error' in answer:
                    raise RuntimeError(f'{method}: {answer["error"]}')
                return answer['result']

    def goto(self, url: str, timeout_s: float = 20.0) -> None:
        self.call('Page.navigate', url=url)
        self.wait_for("document.readyState === 'complete'", timeout_s, f'{url} to load')

    def eval(self, expression: str):
        """The value of a JavaScript expression in the page (promises awaited)."""
        result = self.call('Runtime.evaluate', expression=expression, returnByValue=True, awaitPromise=True)
        if 'exceptionDetails' in result:
            raise RuntimeError(f'{expression}: {result["exceptionDetails"].get("exception", {})}')
        return result['result'].get('value')

    def wait_for(self, expression: str, timeout_s: float, what: str):
        deadline = time.monotonic() + timeout_s
        while True:
            value = self.eval(expression)
            if value:
                return value
            if time.monotonic() > deadline:
                raise TimeoutError(f'{what}: not within {timeout_s:g} s')
            time.sleep(0.1)

    def click(self, x: float, y: float) -> None:
        """A left click at page coordinates (CSS px)."""
        for kind in ('mouseMoved', 'mousePressed', 'mouseReleased'):
            self.call('Input.dispatchMouseEvent', type=kind, x=x, y=y, button='left',
                      clickCount=0 if kind == 'mouseMoved' else 1)

    def screenshot(self, path: Path) -> Path:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(base64.b64decode(self.call('Page.captureScreenshot', format='png')['data']))
        return path

    def close(self) -> None:
        if self.ws is not None:
            try:
                self.ws.close()
            except OSError:
                pass
            self.ws = None
        for sig in (signal.SIGTERM, signal.SIGKILL):  # the browser and its renderers: one process group
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, sig)
            try:
                self.proc.wait(timeout=5.0)
                break
            except subprocess.TimeoutExpired:
                continue
        self._log.close()
        shutil.rmtree(self._profile, ignore_errors=True)

"""The operator console's web side (aiohttp): one page, a websocket of frames and state, and
two actions. No ROS here: it reads a ConsoleState and calls the node's `Actions`.

    GET  /               the page (console/index.html: plain HTML and JavaScript, no build step)
    GET  /ws             websocket: JSON state, then the camera frame as JPEG bytes, at most max_fps a second
    GET  /api/state      the same state, once (JSON)
    GET  /api/frame.jpg  the latest camera frame
    GET  /api/mask.png   the tracker's self-mask, as a tinted transparent overlay
    POST /api/align      {"u": px, "v": px, "stop_rule": "noise-aware" | "paper", "insert": true}
    POST /api/cancel     cancel the running alignment

Every refusal is JSON {"error": reason} with a 4xx/5xx status; the page shows the reason.
Requests from another web site are refused (403): an `Origin` other than this page's, or a
`Host` that is not the console's own address (DNS rebinding); POSTs must be application/json,
which a browser cannot send cross-site without asking first.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np
from aiohttp import WSMsgType, web

from peg_align_bringup.console_state import AlignRequest, BadRequest, ConsoleState, parse_align_request

MASK_RGBA = (255, 170, 0, 90)  # the overlay's colour on the peg's pixels
MAX_BODY_BYTES = 4096  # a goal request is a few dozen bytes
JPEG_QUALITY = 85  # frames to the page: ~10 kB at 256x242


class Actions(Protocol):
    """What the node does for the page (blocking calls: they run in worker threads)."""

    def start(self, request: AlignRequest) -> tuple[bool, str]: ...  # (accepted, reason if not)

    def cancel(self) -> tuple[bool, str]: ...


def _error(status: int, reason: str) -> web.Response:
    return web.json_response({'error': reason}, status=status)


class FrameCache:
    """One JPEG per camera frame, however many tabs watch."""

    def __init__(self, state: ConsoleState):
        self._state, self._lock = state, threading.Lock()
        self._seq, self._jpeg = -1, b''
        self._mask_seq, self._png = -1, b''

    def jpeg(self) -> bytes:
        with self._lock:
            frame, seq = self._state.latest_frame()
            if frame is not None and seq != self._seq:
                jpeg = cv2.imencode('.jpg', frame, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])[1]
                self._seq, self._jpeg = seq, jpeg.tobytes()
            return self._jpeg

    def mask_png(self) -> bytes:
        with self._lock:
            mask, seq = self._state.mask, self._state.mask_seq
            if mask is None:
                return b''
            if seq != self._mask_seq:
                rgba = np.zeros((*mask.shape, 4), np.uint8)
                rgba[mask > 0] = MASK_RGBA[2::-1] + MASK_RGBA[3:]  # OpenCV writes BGRA
                self._mask_seq, self._png = seq, cv2.imencode('.png', rgba)[1].tobytes()
            return self._png


LOOPBACK_NAMES = {'localhost', '127.0.0.1', '::1', '[::1]'}


def _host_name(host_header: str) -> str:
    """'127.0.0.1:8080' -> '127.0.0.1', '[::1]:8080' -> '::1'."""
    if host_header.startswith('['):
        return host_header[1:].split(']')[0]
    return host_header.rsplit(':', 1)[0] if host_header.count(':') == 1 else host_header


def make_app(state: ConsoleState, actions: Actions, page: Path, max_fps: float,
             host: str = '127.0.0.1') -> web.Application:
    frames = FrameCache(state)
    sockets: set[web.WebSocketResponse] = set()
    # The names this console answers to: its address, and localhost's names when it is local.
    # Bound to every address ('0.0.0.0'), any name is the operator's choice.
    names = None if host in ('0.0.0.0', '::', '') else \
        {host} | (LOOPBACK_NAMES if host in LOOPBACK_NAMES else set())

    @web.middleware
    async def same_site_only(request, handler):
        if names is not None and _host_name(request.host) not in names:
            return _error(403, f'this console answers to {sorted(names)}, not to Host {request.host!r}')
        origin = request.headers.get('Origin')
        if origin is not None and origin != f'{request.scheme}://{request.host}':
            return _error(403, f'cross-origin request from {origin} refused')
        if request.method == 'POST' and request.content_type != 'application/json':
            return _error(415, f'the body must be application/json, not {request.content_type!r}')
        return await handler(request)

    app = web.Application(client_max_size=MAX_BODY_BYTES, middlewares=[same_site_only])

    async def index(_request):
        return web.FileResponse(page, headers={'Cache-Control': 'no-store'})

    async def get_state(_request):
        return web.json_response(state.snapshot())

    async def get_frame(_request):
        jpeg = frames.jpeg()
        if not jpeg:
            return _error(503, 'no camera image yet')
        return web.Response(body=jpeg, content_type='image/jpeg')

    async def get_mask(_request):
        png = frames.mask_png()
        if not png:
            return _error(404, 'no self-mask learned')
        return web.Response(body=png, content_type='image/png')

    async def post_align(request):
        try:
            body = json.loads((await request.read()).decode('utf-8'))
            goal = parse_align_request(body)
        except web.HTTPRequestEntityTooLarge:
            return _error(413, f'the body is larger than {MAX_BODY_BYTES} bytes')
        except BadRequest as err:
            return _error(400, str(err))
        except (ValueError, RecursionError) as err:  # json's errors, and UTF-8's, are ValueErrors
            return _error(400, f'the body is not JSON: {err}')
        status, reason = state.may_start(goal)
        if status:
            state.notice(reason)
            return _error(status, reason)
        accepted, reason = await asyncio.get_running_loop().run_in_executor(None, actions.start, goal)
        if not accepted:
            return _error(409, reason)
        return web.json_response({'accepted': True, 'u': goal.u, 'v': goal.v})

    async def post_cancel(_request):
        done, reason = await asyncio.get_running_loop().run_in_executor(None, actions.cancel)
        if not done:
            state.notice(reason)
            return _error(409, reason)
        return web.json_response({'canceled': True})

    async def websocket(request):
        ws = web.WebSocketResponse(heartbeat=10.0)
        await ws.prepare(request)
        sockets.add(ws)
        reader = asyncio.ensure_future(ws.receive())  # the page sends nothing: this notices a close
        sent_seq = -1
        try:
            while not ws.closed:
                snapshot = state.snapshot()
                await ws.send_str(json.dumps(snapshot))
                if snapshot['image']['seq'] != sent_seq:
                    sent_seq = snapshot['image']['seq']
                    jpeg = frames.jpeg()
                    if jpeg:
                        await ws.send_bytes(jpeg)
                done, _ = await asyncio.wait({reader}, timeout=1.0 / max_fps)
                if done and reader.result().type in (WSMsgType.CLOSE, WSMsgType.CLOSING, WSMsgType.CLOSED,
                                                     WSMsgType.ERROR):
                    break
                if done:
                    reader = asyncio.ensure_future(ws.receive())
        except (ConnectionResetError, RuntimeError):
            pass  # the browser went away mid-send: the alignment goes on, a reload shows it
        finally:
            reader.cancel()
            sockets.discard(ws)
            with contextlib.suppress(Exception):
                await ws.close()
        return ws

    async def close_sockets(_app):
        for ws in list(sockets):
            with contextlib.suppress(Exception):
                await ws.close(code=1001, message=b'console stopping')

    app.on_shutdown.append(close_sockets)
    app.router.add_get('/', index)
    app.router.add_get('/ws', websocket)
    app.router.add_get('/api/state', get_state)
    app.router.add_get('/api/frame.jpg', get_frame)
    app.router.add_get('/api/mask.png', get_mask)
    app.router.add_post('/api/align', post_align)
    app.router.add_post('/api/cancel', post_cancel)
    return app


class WebServer:
    """The app on its own thread and event loop (the node's executor keeps the main thread)."""

    def __init__(self, app: web.Application, host: str, port: int):
        self._app, self._host, self._port = app, host, port
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._run, name='console-web', daemon=True)
        self._started = threading.Event()
        self._error: BaseException | None = None
        self._runner: web.AppRunner | None = None
        self.port = port

    def start(self, timeout_s: float = 10.0) -> None:
        """Bind and serve; RuntimeError (with the reason) when the address cannot be had."""
        self._thread.start()
        if not self._started.wait(timeout_s):
            raise RuntimeError(f'the web server did not start within {timeout_s:g} s')
        if self._error is not None:
            raise RuntimeError(f'cannot serve on {self._host}:{self._port}: {self._error}') from None

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._runner = web.AppRunner(self._app, access_log=None, shutdown_timeout=1.0)
            self._loop.run_until_complete(self._runner.setup())
            site = web.TCPSite(self._runner, self._host, self._port)
            self._loop.run_until_complete(site.start())
            self.port = self._runner.addresses[0][1]  # the bound one (port 0: any free port)
        except (OSError, RuntimeError) as err:
            self._error = err
            self._started.set()
            return
        self._started.set()
        self._loop.run_forever()
        self._loop.run_until_complete(self._runner.cleanup())
        self._loop.close()

    def stop(self) -> None:
        if self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(timeout=5.0)

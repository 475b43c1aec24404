"""The explorer's HTTP server: the standard library's ``ThreadingHTTPServer`` on 127.0.0.1 only.

Routes (GET only; anything else is a JSON error):

==========================  ===============================================================
``/``, ``/app.js``,          the page, its script and its style: a fixed whitelist read from
``/style.css``               the package at start (no path ever reaches the file system)
``/api/info``                world, robot, sensors, rules and membership curves
``/api/state?x&y&theta``     what the robot senses at a pose and why it steers so
``/api/occlusion?...&stride``  the chain occlusion map of the steering (hybrid bundles)
``/api/play?...&steps``      the trajectory the controller drives from a pose
==========================  ===============================================================

Every answer is JSON (or one of the three static files) with a strict Content-Security-Policy (no
inline script, nothing fetched from elsewhere), ``nosniff`` and no caching. A bad parameter is HTTP
400 ``{"error": "one line"}``; a request whose ``Host`` is not this server's own address (a page
elsewhere reaching it through DNS rebinding) is 403; an unexpected failure is 500 with a one-line
error (the traceback goes to the server's terminal only, never to the page).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any
from urllib.parse import urlsplit

from xfuzzy.explore.params import BadRequest, integer, parse_query, pose

HOST = "127.0.0.1"
#: The static files the server knows, by URL path: (file in xfuzzy/explore/static, content type).
STATIC: dict[str, tuple[str, str]] = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/app.js": ("app.js", "text/javascript; charset=utf-8"),
    "/style.css": ("style.css", "text/css; charset=utf-8"),
}
SECURITY_HEADERS = {
    "Content-Security-Policy": "default-src 'none'; script-src 'self'; style-src 'self'; connect-src 'self'; "
    "img-src 'self' data:; base-uri 'none'; form-action 'none'; frame-ancestors 'none'",
    "X-Content-Type-Options": "nosniff",
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
}
POSE = ("x", "y", "theta")


def port_number(text: str) -> int:
    """An argparse type for ``--port``: 0 (any free port) to 65535."""
    if not (text.isascii() and text.isdigit()) or int(text) > 65535:
        raise argparse.ArgumentTypeError(f"--port: expected a port number 0..65535 (0: any free port), got {text!r}")
    return int(text)


def read_static() -> dict[str, tuple[bytes, str]]:
    """The whitelisted static files, read once from the package."""
    folder = resources.files("xfuzzy.explore") / "static"
    return {route: ((folder / name).read_bytes(), kind) for route, (name, kind) in STATIC.items()}


class ExploreServer(ThreadingHTTPServer):
    """A threading HTTP server bound to one explorer (threads are daemons: stopping never waits on a play)."""

    daemon_threads = True
    allow_reuse_address = False

    def __init__(self, explorer: Any, port: int = 0, *, verbose: bool = False) -> None:
        self.explorer = explorer
        self.verbose = verbose
        self.static = read_static()
        super().__init__((HOST, port), ExploreHandler)
        self.port = int(self.server_address[1])
        self.hosts = {f"{HOST}:{self.port}", f"localhost:{self.port}"}
        self.routes: dict[str, Callable[[str], dict[str, Any]]] = {
            "/api/info": self._info,
            "/api/state": self._state,
            "/api/occlusion": self._occlusion,
            "/api/play": self._play,
        }

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.port}/"

    def _info(self, query: str) -> dict[str, Any]:
        parse_query(query, ())
        return dict(self.explorer.info())

    def _state(self, query: str) -> dict[str, Any]:
        params = parse_query(query, POSE, POSE)
        return dict(self.explorer.state(pose(params, self.explorer.world)))

    def _occlusion(self, query: str) -> dict[str, Any]:
        from xfuzzy.explore.state import OCCLUSION_STRIDES

        params = parse_query(query, (*POSE, "stride"), (*POSE, "stride"))
        p = pose(params, self.explorer.world)
        stride = integer(params, "stride", min(OCCLUSION_STRIDES), max(OCCLUSION_STRIDES))
        if stride not in OCCLUSION_STRIDES:
            raise BadRequest(f"stride: expected one of {', '.join(map(str, OCCLUSION_STRIDES))}, got {stride}")
        if not self.explorer.is_hybrid:
            raise BadRequest("occlusion: this is a lidar controller; it has no camera to occlude")
        return dict(self.explorer.occlusion(p, stride))

    def _play(self, query: str) -> dict[str, Any]:
        from xfuzzy.explore.state import MAX_PLAY_STEPS

        params = parse_query(query, (*POSE, "steps"), POSE)
        p = pose(params, self.explorer.world)
        return dict(self.explorer.play(p, integer(params, "steps", 1, MAX_PLAY_STEPS, default=400)))


class ExploreHandler(BaseHTTPRequestHandler):
    """GET the whitelisted files and the JSON API; every other method or path is a JSON error."""

    server: ExploreServer
    server_version = "xfuzzy-explore"
    sys_version = ""
    protocol_version = "HTTP/1.0"  # one request per connection: nothing lingers when the server stops
    disable_nagle_algorithm = True  # headers and body go out at once (Nagle + delayed ACK added 40 ms a request)

    def do_GET(self) -> None:
        if self.headers.get("Host", "") not in self.server.hosts:
            self._json(HTTPStatus.FORBIDDEN, {"error": "this server answers only requests to its own address"})
            return
        url = urlsplit(self.path)
        if url.path in self.server.static:
            body, kind = self.server.static[url.path]
            self._send(HTTPStatus.OK, body, kind)
            return
        route = self.server.routes.get(url.path)
        if route is None:
            self._json(HTTPStatus.NOT_FOUND, {"error": f"no such page: {url.path[:64]!a}"})
            return
        try:
            self._json(HTTPStatus.OK, route(url.query))
        except BadRequest as e:
            self._json(HTTPStatus.BAD_REQUEST, {"error": str(e)})
        except Exception as e:  # a bug, never the page's business: one line there, the traceback here
            traceback.print_exc(file=sys.stderr)
            self._json(HTTPStatus.INTERNAL_SERVER_ERROR, {"error": f"internal error ({type(e).__name__})"})

    def _refuse(self) -> None:
        self._json(HTTPStatus.METHOD_NOT_ALLOWED, {"error": f"method {self.command} not allowed (GET only)"})

    do_POST = do_PUT = do_DELETE = do_PATCH = do_HEAD = do_OPTIONS = _refuse

    def send_error(self, code: int, message: str | None = None, explain: str | None = None) -> None:
        """The standard library's own errors (a bad request line, an unknown method) as JSON too."""
        self.close_connection = True
        self._json(code, {"error": message or HTTPStatus(code).phrase})

    def _json(self, code: int, data: dict[str, Any]) -> None:
        body = json.dumps(data, allow_nan=False, separators=(",", ":")).encode("utf-8")
        self._send(code, body, "application/json")

    def _send(self, code: int, body: bytes, kind: str) -> None:
        try:
            self.send_response(code)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            for name, value in SECURITY_HEADERS.items():
                self.send_header(name, value)
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(body)
        except (BrokenPipeError, ConnectionResetError):  # the page moved on (a newer pose): nothing to do
            self.close_connection = True

    def log_message(self, format: str, *args: Any) -> None:
        if self.server.verbose:
            super().log_message(format, *args)


@contextmanager
def running(explorer: Any, port: int = 0) -> Iterator[ExploreServer]:
    """Serve ``explorer`` on 127.0.0.1 from a background thread for the ``with`` block (tests, tutorials)."""
    server = ExploreServer(explorer, port)
    thread = threading.Thread(target=server.serve_forever, name="xfuzzy-explore", daemon=True)
    thread.start()
    try:
        yield server
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=10)

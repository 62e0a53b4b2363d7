"""`papilio view`: a local web page that plays flights in the browser, offline.

The page (``viewer_page/``: index.html and the three.js bundle built from
``web/src/viewer.js``) is served with the flights' animated glTF, each run's
summary and plots, and the centre-of-mass tracks, all read from the run folders
once at start and served from memory; nothing is fetched from the internet.

What it serves, and to whom, is kept narrow: of a run folder, only its own
regular files (a file that is a symlink, or anything else, is refused), each of
at most FILE_BYTES; a request whose Host header is not the viewer's own address
(a page of another site, reaching it by DNS rebinding) gets 403. A connection
holds no thread until it sends a request, and is closed after IDLE_S without
one; WORKERS threads answer the requests, and a client that goes away is no
error.
"""

from __future__ import annotations

import concurrent.futures
import errno
import http.server
import json
import os
import pathlib
import selectors
import socket
import stat
import threading
import time

import numpy as np

from papilio import files as files_
from papilio.outputs import framing, gltf
from papilio.runs import folders, replay

PAGE_DIR = pathlib.Path(__file__).with_name("viewer_page")
_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
          ".png": "image/png", ".glb": "model/gltf-binary", ".json": "application/json",
          ".txt": "text/plain; charset=utf-8"}
FILE_BYTES = 64 << 20
"""Largest file of a run folder the viewer serves (a plot) or reads (its summary), bytes."""
IDLE_S = 10.0
"""A connection that sends no complete request for this long is closed, s."""
WORKERS = 16
"""Threads that answer requests."""
MAX_WAITING = 512
"""Most connections kept open while they wait to send a request; more are closed."""
BACKLOG = 128
"""Connections the kernel queues before the viewer accepts them."""


class ViewerError(ValueError):
    """The viewer cannot start; the message says why and what to do."""


def _own_file(run_dir: pathlib.Path, name: str, required: bool = False) -> bool:
    """Whether run_dir holds name as a regular file of its own; raises ViewerError
    where it holds something else there (a symlink, a folder, a device), or nothing
    and required."""
    path = pathlib.Path(run_dir) / name
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        if required:
            raise ViewerError(f"{path} is missing: {run_dir} is not a finished run folder"
                              ) from None
        return False
    except (OSError, ValueError) as error:
        raise ViewerError(f"cannot read {files_.shown(path)}: {error}") from None
    if stat.S_ISLNK(mode):
        raise ViewerError(f"{path} is a symlink: the viewer serves only a run folder's own"
                          " files")
    if not stat.S_ISREG(mode):
        raise ViewerError(f"{path} is {files_.kind(mode)}, not a regular file")
    return True


def _read_own(run_dir: pathlib.Path, name: str) -> bytes:
    """The bytes of run_dir's own regular file name, opened without following a symlink."""
    path = pathlib.Path(run_dir) / name
    return files_.read_bytes(path, FILE_BYTES, "the run file", ViewerError, follow=False)


def site(run_dirs: list[pathlib.Path], spacing_m: float = 0.3) -> dict[str, bytes]:
    """Every file the page needs, by URL path."""
    for run_dir in run_dirs:
        for name in (folders.CONFIG, folders.TRAJECTORY):
            _own_file(run_dir, name, required=True)
    flights = [replay.load(run_dir) for run_dir in run_dirs]
    document = gltf.flight_document(flights, 60.0, spacing_m)
    files = {"/flight.glb": b"".join(document.save_to_bytes())}
    runs = []
    for index, (run_dir, flight) in enumerate(zip(run_dirs, flights)):
        summary = {}
        if _own_file(run_dir, folders.SUMMARY):
            summary_path = pathlib.Path(run_dir) / folders.SUMMARY
            summary = files_.parse_json(_read_own(run_dir, folders.SUMMARY),
                                        f"{summary_path}", ViewerError)
            if not isinstance(summary, dict):
                raise ViewerError(f"{summary_path} is not a JSON table: run the flight again")
        plots = []
        for name in dict.fromkeys(folders.FLY_PLOTS + folders.OPTIMIZE_PLOTS):
            if _own_file(run_dir, name):
                url = f"/runs/{index}/{name}"
                files[url] = _read_own(run_dir, name)
                plots.append(url.lstrip("/"))
        entry = {"name": pathlib.Path(run_dir).resolve().name, "summary": summary,
                 "plots": plots, "track": _track(flight, flight.offset(index, spacing_m))}
        # the course: points (y-up, m), radius, pass times; a moving target: its radius
        # (the page draws it on flight.glb's animated node target, or target_<index>)
        if flight.targets_m is not None and flight.target_interval_s:
            entry["moving_target"] = f"target_{index}" if len(flights) > 1 else "target"
            entry["target_radius_m"] = flight.target_radius_m
        if flight.targets_m is not None and not flight.target_interval_s:
            points = flight.targets_m + flight.offset(index, spacing_m)
            entry["targets"] = np.round(gltf.y_up(points), 5).tolist()
            entry["target_radius_m"] = flight.target_radius_m
            entry["reached_s"] = (None if flight.reached_s is None else
                                  [None if np.isnan(t) else float(t)
                                   for t in flight.shown_reached_s])
        runs.append(entry)
    try:
        files["/api/runs"] = json.dumps(runs, allow_nan=False).encode()
    except ValueError:  # a summary's NaN or infinity: JSON for the page has none
        files["/api/runs"] = json.dumps(_finite_json(runs)).encode()
    files["/api/camera"] = json.dumps(_camera(flights, spacing_m)).encode()
    for path in PAGE_DIR.iterdir():
        if path.is_file():
            files["/" + path.name] = path.read_bytes()
    files["/"] = files["/index.html"]
    return files


def _finite_json(value):
    """value with every float that JSON cannot hold (NaN, infinities) as None."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite_json(v) for v in value]
    return value


def _track(flight: replay.Flight, shift: np.ndarray, points: int = 1500) -> list[list[float]]:
    """The body's centre-of-mass track in glTF's y-up frame, at most `points` points."""
    times = np.linspace(0.0, flight.duration_s, min(points, len(flight.time_s)))
    com = flight.com_track(times) + shift
    return np.round(gltf.y_up(com), 5).tolist()


def _camera(flights: list[replay.Flight], spacing_m: float, points: int = 1500) -> dict:
    """The follow camera's framing for the page: the same rule as `papilio render
    --camera follow` (papilio.outputs.framing), for each flight on its own (the page
    follows the one chosen). The page sets its distance from the wingspan's share of
    the viewport's width and carries the camera along each flight's lookat, sampled
    like the tracks over its own duration_s (y-up, m)."""
    shot = framing.CAMERAS["follow"]
    first = flights[0]
    wingspan = framing.wingspan_m(first.butterfly.butterfly)
    paths = []
    for index, flight in enumerate(flights):
        times = np.linspace(0.0, flight.duration_s, min(points, len(flight.time_s)))
        lookat = framing.follow_path([flight], [flight.com_track(flight.time_s)], times,
                                     wingspan) + flight.offset(index, spacing_m)
        paths.append({"duration_s": flight.duration_s,
                      "lookat": np.round(gltf.y_up(lookat), 5).tolist()})
    return {"fovy_deg": float(first.butterfly.model.vis.global_.fovy),
            "wingspan_m": wingspan, "wingspan_share": shot.wingspan_share[0],
            "azimuth_deg": shot.view.azimuth_deg, "elevation_deg": shot.view.elevation_deg,
            "flights": paths}


class _Handler(http.server.BaseHTTPRequestHandler):
    timeout = IDLE_S  # a request's lines must arrive within it

    def do_HEAD(self) -> None:  # noqa: N802 (the standard library's names)
        self.do_GET(head=True)

    def do_GET(self, head: bool = False) -> None:  # noqa: N802
        hosts = self.server.hosts  # type: ignore[attr-defined]
        if self.headers.get("Host", "").lower() not in hosts:
            self.send_error(403, "this viewer answers requests for its own address only")
            return
        path = self.path.split("?", 1)[0]
        body = self.server.files.get(path)  # type: ignore[attr-defined]
        if body is None:
            self.send_error(404, "not found")
            return
        suffix = pathlib.PurePath(path).suffix or (".json" if path.startswith("/api/")
                                                   else ".html")
        self.send_response(200)
        self.send_header("Content-Type", _TYPES.get(suffix, "application/octet-stream"))
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        if not head:
            self.wfile.write(body)

    def log_message(self, format: str, *args) -> None:
        pass  # quiet: the command prints its URL once


class ViewerServer(http.server.HTTPServer):
    """The viewer's HTTP server: requests answered by a pool of WORKERS threads, each
    connection handed to one only once it has sent something (a selector watches the
    others, and closes those idle for IDLE_S); quiet when a client goes away."""

    request_queue_size = BACKLOG
    allow_reuse_address = False

    def __init__(self, address: tuple[str, int], files: dict[str, bytes]):
        self.files = files
        self._pool = concurrent.futures.ThreadPoolExecutor(WORKERS,
                                                           thread_name_prefix="viewer")
        self._selector = selectors.DefaultSelector()
        self._lock = threading.Lock()
        self._waiting: dict[socket.socket, float] = {}
        self._closed = threading.Event()
        self._watcher = threading.Thread(target=self._watch, name="viewer-idle", daemon=True)
        super().__init__(address, _Handler)  # binds: an error closes the above again
        host, port = self.server_address[:2]
        names = {host, "localhost", "127.0.0.1"} if host in ("127.0.0.1", "localhost") \
            else {host}
        self.hosts = {f"{name}:{port}" for name in names} | (names if port == 80 else set())
        self._watcher.start()

    def process_request(self, request: socket.socket, client_address) -> None:
        """Keep the new connection until it sends its request (see _watch)."""
        with self._lock:
            if len(self._waiting) >= MAX_WAITING or self._closed.is_set():
                self.shutdown_request(request)
                return
            self._waiting[request] = time.monotonic()
            self._selector.register(request, selectors.EVENT_READ, client_address)

    def _watch(self) -> None:
        """Hand each connection that has data to a worker; close those idle too long."""
        while not self._closed.is_set():
            with self._lock:
                empty = not self._waiting
            if empty:
                time.sleep(0.05)
                continue
            ready = self._selector.select(timeout=0.2)
            now = time.monotonic()
            with self._lock:
                for key, _ in ready:
                    self._selector.unregister(key.fileobj)
                    del self._waiting[key.fileobj]
                    self._pool.submit(self._answer, key.fileobj, key.data)
                for request, since in list(self._waiting.items()):
                    if now - since > IDLE_S:
                        self._selector.unregister(request)
                        del self._waiting[request]
                        self.shutdown_request(request)

    def _answer(self, request: socket.socket, client_address) -> None:
        try:
            self.finish_request(request, client_address)
        except Exception:
            self.handle_error(request, client_address)
        finally:
            self.shutdown_request(request)

    def handle_error(self, request, client_address) -> None:
        """A client that disconnects or times out is no error worth a word; anything
        else gets one line on stderr."""
        import sys

        error = sys.exc_info()[1]
        if isinstance(error, (ConnectionError, TimeoutError)):
            return
        print(f"papilio viewer: {type(error).__name__}: {error} (a request from"
              f" {client_address[0]})", file=sys.stderr)

    def server_close(self) -> None:
        self._closed.set()
        if self._watcher.is_alive():
            self._watcher.join()
        with self._lock:
            for request in list(self._waiting):
                self._selector.unregister(request)
                self.shutdown_request(request)
            self._waiting.clear()
        self._selector.close()
        self._pool.shutdown(wait=True, cancel_futures=True)
        super().server_close()


def serve(run_dirs: list[pathlib.Path], port: int = 8000, host: str = "127.0.0.1",
          spacing_m: float = 0.3) -> ViewerServer:
    """A started (not yet serving) HTTP server of the viewer for run_dirs; port 0
    picks a free one. Call serve_forever() on it, or run it in a thread."""
    files = site(run_dirs, spacing_m)
    try:
        return ViewerServer((host, port), files)
    except OSError as error:
        if error.errno == errno.EADDRINUSE:
            raise ViewerError(f"port {port} on {host} is in use: choose another with"
                              " --port (or --port 0 for any free one)") from None
        raise ViewerError(f"cannot listen on {host}:{port}: {error.strerror}") from None


def serve_in_thread(run_dirs: list[pathlib.Path], port: int = 0) -> tuple[
        ViewerServer, threading.Thread]:
    """serve() in a daemon thread: for tests and notebooks. Stop with server.shutdown()
    and server.server_close()."""
    server = serve(run_dirs, port)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    return server, thread


def address(server: http.server.HTTPServer) -> str:
    """The URL of a started server."""
    host, port = server.server_address[:2]
    return f"http://{host}:{port}/"

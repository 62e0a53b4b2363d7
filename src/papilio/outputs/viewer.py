"""`papilio view`: a local web page that plays flights in the browser, offline.

The page (``viewer_page/``: index.html and the three.js bundle built from
``web/src/viewer.js``) is served with the flights' animated glTF, each run's
summary and plots, and the centre-of-mass tracks, all read from the run folders
once at start and served from memory; nothing is fetched from the internet.
"""

from __future__ import annotations

import errno
import http.server
import json
import pathlib
import threading

import numpy as np

from papilio.outputs import framing, gltf
from papilio.runs import folders, replay

PAGE_DIR = pathlib.Path(__file__).with_name("viewer_page")
_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
          ".png": "image/png", ".glb": "model/gltf-binary", ".json": "application/json",
          ".txt": "text/plain; charset=utf-8"}



class ViewerError(ValueError):
    """The viewer cannot start; the message says why and what to do."""


def site(run_dirs: list[pathlib.Path], spacing_m: float = 0.3) -> dict[str, bytes]:
    """Every file the page needs, by URL path."""
    flights = [replay.load(run_dir) for run_dir in run_dirs]
    document = gltf.flight_document(flights, 60.0, spacing_m)
    files = {"/flight.glb": b"".join(document.save_to_bytes())}
    runs = []
    for index, (run_dir, flight) in enumerate(zip(run_dirs, flights)):
        summary_path = pathlib.Path(run_dir) / "summary.json"
        try:
            summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
        except ValueError:
            raise ViewerError(f"{summary_path} is not valid JSON: run the flight again") from None
        plots = []
        for name in dict.fromkeys(folders.FLY_PLOTS + folders.OPTIMIZE_PLOTS):
            path = pathlib.Path(run_dir) / name
            if path.exists():
                url = f"/runs/{index}/{name}"
                files[url] = path.read_bytes()
                plots.append(url.lstrip("/"))
        entry = {"name": pathlib.Path(run_dir).resolve().name, "summary": summary,
                 "plots": plots, "track": _track(flight, flight.offset(index, spacing_m))}
        if flight.targets_m is not None:  # the course: points (y-up, m), radius, pass times
            points = flight.targets_m + flight.offset(index, spacing_m)
            entry["targets"] = np.round(gltf.y_up(points), 5).tolist()
            entry["target_radius_m"] = flight.target_radius_m
            entry["reached_s"] = (None if flight.reached_s is None else
                                  [None if np.isnan(t) else float(t)
                                   for t in flight.shown_reached_s])
        runs.append(entry)
    files["/api/runs"] = json.dumps(runs).encode()
    files["/api/camera"] = json.dumps(_camera(flights[0])).encode()
    for path in PAGE_DIR.iterdir():
        if path.is_file():
            files["/" + path.name] = path.read_bytes()
    files["/"] = files["/index.html"]
    return files


def _track(flight: replay.Flight, shift: np.ndarray, points: int = 1500) -> list[list[float]]:
    """The body's centre-of-mass track in glTF's y-up frame, at most `points` points."""
    times = np.linspace(0.0, flight.duration_s, min(points, len(flight.time_s)))
    com = flight.com_track(times) + shift
    return np.round(gltf.y_up(com), 5).tolist()


def _camera(flight: replay.Flight, points: int = 1500) -> dict:
    """The follow camera's framing for the page: the same rule as `papilio render
    --camera follow` (papilio.outputs.framing), on the first flight. The page sets its
    distance from the wingspan's share of the viewport's width and carries the
    camera along lookat, sampled like the tracks (y-up, m)."""
    shot = framing.CAMERAS["follow"]
    times = np.linspace(0.0, flight.duration_s, min(points, len(flight.time_s)))
    wingspan = framing.wingspan_m(flight.butterfly.butterfly)
    lookat = framing.follow_path([flight], [flight.com_track(flight.time_s)], times, wingspan)
    return {"fovy_deg": float(flight.butterfly.model.vis.global_.fovy),
            "wingspan_m": wingspan, "wingspan_share": shot.wingspan_share[0],
            "azimuth_deg": shot.view.azimuth_deg, "elevation_deg": shot.view.elevation_deg,
            "duration_s": flight.duration_s, "lookat": np.round(gltf.y_up(lookat), 5).tolist()}


class _Handler(http.server.BaseHTTPRequestHandler):
    def do_HEAD(self) -> None:  # noqa: N802 (the standard library's names)
        self.do_GET(head=True)

    def do_GET(self, head: bool = False) -> None:  # noqa: N802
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
        self.end_headers()
        if not head:
            self.wfile.write(body)

    def log_message(self, format: str, *args) -> None:
        pass  # quiet: the command prints its URL once


def serve(run_dirs: list[pathlib.Path], port: int = 8000, host: str = "127.0.0.1",
          spacing_m: float = 0.3) -> http.server.ThreadingHTTPServer:
    """A started (not yet serving) HTTP server of the viewer for run_dirs; port 0
    picks a free one. Call serve_forever() on it, or run it in a thread."""
    files = site(run_dirs, spacing_m)
    try:
        server = http.server.ThreadingHTTPServer((host, port), _Handler)
    except OSError as error:
        if error.errno == errno.EADDRINUSE:
            raise ViewerError(f"port {port} on {host} is in use: choose another with"
                              " --port (or --port 0 for any free one)") from None
        raise ViewerError(f"cannot listen on {host}:{port}: {error.strerror}") from None
    server.files = files  # type: ignore[attr-defined]
    server.daemon_threads = True
    return server


def serve_in_thread(run_dirs: list[pathlib.Path], port: int = 0) -> tuple[
        http.server.ThreadingHTTPServer, threading.Thread]:
    """serve() in a daemon thread: for tests and notebooks. Stop with server.shutdown()."""
    server = serve(run_dirs, port)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    return server, thread


def address(server: http.server.ThreadingHTTPServer) -> str:
    """The URL of a started server."""
    host, port = server.server_address[:2]
    return f"http://{host}:{port}/"

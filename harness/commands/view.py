"""`python -m harness view PATH`: a report directory or an .rrd in Rerun's bundled web viewer.

Two servers on 127.0.0.1, both stopped with the command:

* port P: the report's own files (or the one .rrd), by Python's http.server, with a CORS header
  for the viewer's origin only;
* port P + 1: the web viewer that ships inside the rerun-sdk wheel, served by the SDK's own CLI
  (`rerun --web-viewer --bind 127.0.0.1`), so the viewer is always the SDK's version.

The viewer opens a recording by `?url=http://127.0.0.1:P/<file>.rrd&theme=dark`: it fetches
the file over HTTP as a file, the way the native viewer reads one, and is sent the file as it
is on disk. The harness writes its blueprint first and makes it active (harness.record): the
web viewer, which gets the file in pieces and draws between them, then lays it out by the
blueprint instead of a default grid of its own. (`rerun --web-viewer FILE.rrd` streams the file
through a gRPC proxy instead.) `theme=dark` is the native viewer's theme; the a_max line is
drawn light for it.

A report's links "open in the web viewer" point at `open/<name>.html`. From disk that is a
small page naming the .rrd and the commands that open it; from `view`, the server answers that
path with a redirect to the viewer on that recording (any query, e.g. `renderer=webgl`, is
passed on to the viewer).
"""

from __future__ import annotations

import contextlib
import errno
import functools
import http.server
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.parse
from pathlib import Path

from harness.html_report.page import MARKER, OPEN, RECORDINGS, report_problem

HOST = "127.0.0.1"
DEFAULT_PORT = 9090
VIEWER_START_TIMEOUT = 20.0  # s: the CLI listens within ~0.1 s here; a stuck one is an error
# What harness.html_report writes: a directory with its marker is a report, its pages for the
# recordings under open/, the recordings under recordings/.
OPEN_PREFIX = f"/{OPEN}/"
REPORT_MARKER = MARKER


class ViewError(ValueError):
    """Bad input or a port in use: one line, exit code 2."""


def viewer_url(viewer_port: int, recording_url: str, query: str = "") -> str:
    """The web viewer's address that opens the recording at `recording_url`, in the native
    viewer's dark theme (the a_max line is drawn light for it)."""
    url = (f"http://{HOST}:{viewer_port}/?url={urllib.parse.quote(recording_url, safe='')}"
           f"&theme=dark")
    return f"{url}&{query}" if query else url


def _cli_binary() -> Path:
    import rerun_cli

    here = Path(rerun_cli.__file__).parent
    bundled = here / "Rerun.app" / "Contents" / "MacOS" / "Rerun"
    binary = bundled if bundled.exists() else here / ("rerun.exe" if os.name == "nt" else "rerun")
    if not binary.exists():
        raise ViewError(f"the rerun-sdk wheel has no rerun CLI at {binary}; reinstall rerun-sdk")
    return binary


class _Handler(http.server.SimpleHTTPRequestHandler):
    """Static files, the `open/` redirects, and a CORS header for the viewer's origin."""

    def __init__(self, *args, site: Site, **kwargs):
        self.site = site
        super().__init__(*args, directory=str(site.root), **kwargs)

    def end_headers(self):
        self.send_header("Access-Control-Allow-Origin", self.site.viewer_origin)
        self.send_header("Cache-Control", "no-store")
        super().end_headers()

    def do_GET(self):
        if self.site.redirect(self):
            return
        super().do_GET()

    def do_HEAD(self):
        if self.site.redirect(self):
            return
        super().do_HEAD()

    def log_message(self, format, *args):  # a reviewer's terminal shows the URL, not a log
        pass


class Site:
    """What one `view` serves: a report directory, or a single recording.

    Attributes:
      root: the directory served on port P.
      recording: for a single .rrd, its name in root; None for a report.
      port, viewer_port: P and P + 1.
    """

    def __init__(self, path: Path, port: int):
        self.path = path
        self.port = port
        self.viewer_port = port + 1
        if path.is_dir():
            self.root, self.recording = path, None
        else:
            self.root, self.recording = path.parent, path.name

    @property
    def viewer_origin(self) -> str:
        return f"http://{HOST}:{self.viewer_port}"

    def file_url(self, relative: str) -> str:
        return f"http://{HOST}:{self.port}/{urllib.parse.quote(relative)}"

    def url(self) -> str:
        """What to open: the report's index, or the viewer on the one recording."""
        if self.recording is None:
            return self.file_url("index.html")
        return viewer_url(self.viewer_port, self.file_url(self.recording))

    def recordings(self) -> list[str]:
        if self.recording is not None:
            return [self.recording]
        return sorted(p.relative_to(self.root).as_posix() for p in self.root.rglob("*.rrd"))

    def redirect(self, handler: http.server.BaseHTTPRequestHandler) -> bool:
        """Answer `open/<name>.html` (a report) or `/` (one recording) with the viewer."""
        parts = urllib.parse.urlsplit(handler.path)
        target = None
        if self.recording is not None:
            if parts.path in ("/", "/index.html"):
                target = self.recording
            elif parts.path != f"/{urllib.parse.quote(self.recording)}":
                handler.send_error(404, "only the recording is served here")
                return True
        elif parts.path.startswith(OPEN_PREFIX) and parts.path.endswith(".html"):
            name = urllib.parse.unquote(parts.path[len(OPEN_PREFIX):-len(".html")])
            candidate = f"{RECORDINGS}/{name}.rrd"
            if "/" not in name and (self.root / candidate).is_file():
                target = candidate
        if target is None:
            return False
        handler.send_response(302)
        handler.send_header("Location", viewer_url(self.viewer_port, self.file_url(target),
                                                   parts.query))
        handler.send_header("Content-Length", "0")
        handler.end_headers()
        return True


def check_path(path: str | os.PathLike) -> Path:
    """The report directory or .rrd to serve.

    Raises:
      ViewError: nothing there, a directory that is not a report, a file that is not an .rrd.
    """
    path = Path(path)
    if not path.exists():
        raise ViewError(f"{path}: no such file or directory")
    if path.is_dir():
        if not (path / REPORT_MARKER).is_file() or not (path / "index.html").is_file():
            raise ViewError(f"{path} is not a report directory (no {REPORT_MARKER} and "
                            f"index.html; write one with validate, campaign or tune --html)")
        problem = report_problem(path)
        if problem is not None:  # served, it would look whole
            raise ViewError(problem)
        return path
    if path.suffix != ".rrd":
        raise ViewError(f"{path} is not a Rerun recording (.rrd) or a report directory")
    # Read it through once now: a truncated or foreign file is one line here rather than an
    # error page in the browser after the viewer has started.
    from harness.record import incomplete

    reason = incomplete(path)
    if reason is not None:
        raise ViewError(f"{path} is not a readable Rerun recording "
                        f"({reason.removeprefix(f'{path}: ')})")
    return path


def _bind(site: Site, port: int) -> http.server.ThreadingHTTPServer:
    handler = functools.partial(_Handler, site=site)
    try:
        return http.server.ThreadingHTTPServer((HOST, port), handler)
    except OSError as error:
        if error.errno == errno.EADDRINUSE:
            raise ViewError(f"port {port} on {HOST} is in use; give another with "
                            f"--port") from None
        raise ViewError(f"cannot listen on {HOST}:{port}: {error.strerror}") from None


def _free(port: int) -> bool:
    with socket.socket() as probe:
        try:
            probe.bind((HOST, port))
        except OSError:
            return False
    return True


class Server:
    """The two servers of one `view`, as a context manager: `with Server(path, port) as s:`."""

    def __init__(self, path: str | os.PathLike, port: int = DEFAULT_PORT):
        path = check_path(path)
        if not 0 <= port <= 65534:
            raise ViewError(f"--port must be 0 (any free pair) or 1..65534, got {port}")
        self.site, self._http = self._listen(path, port)
        self._viewer: subprocess.Popen | None = None
        self._thread = threading.Thread(target=self._http.serve_forever, daemon=True,
                                        name="harness-view")

    @staticmethod
    def _listen(path: Path, port: int) -> tuple[Site, http.server.ThreadingHTTPServer]:
        if port != 0:
            if not _free(port + 1):
                both = " and the page's " + str(port) if not _free(port) else ""
                raise ViewError(f"port {port + 1} on {HOST} (the web viewer's, --port + 1)"
                                f"{both} {'are' if both else 'is'} in use; give another "
                                f"--port")
            site = Site(path, port)
            return site, _bind(site, port)
        for _ in range(50):  # --port 0: a free pair P, P + 1
            with socket.socket() as probe:
                probe.bind((HOST, 0))
                candidate = probe.getsockname()[1]
            if candidate < 65535 and _free(candidate + 1):
                site = Site(path, candidate)
                try:
                    return site, _bind(site, candidate)
                except ViewError:
                    continue
        raise ViewError(f"found no two free consecutive ports on {HOST}")

    def start(self) -> Server:
        self._thread.start()
        recordings = self.site.recordings()
        if recordings:
            self._viewer = self._start_viewer(self.site.file_url(recordings[0]))
        return self

    def _start_viewer(self, some_recording: str) -> subprocess.Popen:
        port = self.site.viewer_port
        # A recording URL on the command line makes the CLI host only the viewer (no gRPC
        # proxy); BROWSER=true keeps it from opening a browser: `view` prints the URL.
        environment = {**os.environ, "BROWSER": shutil.which("true") or "true"}
        process = subprocess.Popen(
            [str(_cli_binary()), "--web-viewer", "--bind", HOST, "--web-viewer-port",
             str(port), some_recording], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, env=environment,
            preexec_fn=_dies_with(os.getpid()) if sys.platform == "linux" else None)
        deadline = time.monotonic() + VIEWER_START_TIMEOUT
        while time.monotonic() < deadline:
            if process.poll() is not None:
                lines = process.stderr.read().decode(errors="replace").strip().splitlines()
                raise ViewError(f"the rerun web viewer did not start on {HOST}:{port}: "
                                f"{lines[-1] if lines else f'exit code {process.returncode}'}")
            with socket.socket() as probe:
                if probe.connect_ex((HOST, port)) == 0:
                    # Its log is not read from here on: a pipe nobody reads could fill and
                    # block it, so the CLI's stderr goes to a drain thread.
                    threading.Thread(target=_drain, args=(process.stderr,),
                                     daemon=True).start()
                    return process
            time.sleep(0.05)
        _stop(process)
        raise ViewError(f"the rerun web viewer did not listen on {HOST}:{port} within "
                        f"{VIEWER_START_TIMEOUT:g} s")

    def close(self) -> None:
        if self._thread.is_alive():
            self._http.shutdown()
        self._http.server_close()
        if self._viewer is not None:
            _stop(self._viewer)
            self._viewer = None

    def __enter__(self) -> Server:
        try:
            return self.start()
        except BaseException:
            self.close()
            raise

    def __exit__(self, *exc) -> None:
        self.close()


def _dies_with(parent: int):
    """The viewer child's preexec_fn: the kernel sends it SIGTERM when `view` dies, however
    it dies (kill -9 left it running under pid 1, holding the port)."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)

    def arm() -> None:
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
        if os.getppid() != parent:  # the parent died before the prctl took hold
            os._exit(1)

    return arm


def _drain(stream) -> None:
    """Read the CLI's log to the end; the stream closed under it (at _stop) is the end too."""
    with contextlib.suppress(OSError, ValueError), open(os.devnull, "wb") as sink:
        shutil.copyfileobj(stream, sink)


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    with contextlib.suppress(OSError, ValueError):
        process.stderr.close()


def command(*, path: str, port: int = DEFAULT_PORT) -> int:
    """`python -m harness view PATH [--port P]`: serve until Ctrl-C, then exit 130.

    Raises:
      ViewError: a missing file, a directory without a report, a port in use (one line).
    """
    def stop(signum, frame):  # a service manager's SIGTERM stops it as Ctrl-C does
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        return _serve(path, port)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _serve(path: str, port: int) -> int:
    with Server(path, port) as server:
        site = server.site
        print(f"serving {site.path} on http://{HOST}:{site.port} (web viewer on "
              f"{site.viewer_origin}); Ctrl-C stops")
        print(site.url(), flush=True)
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            print("stopped", file=sys.stderr)
            return 130

"""Where a Rerun recording goes: an .rrd file, a spawned viewer, or a gRPC (+ web viewer) server,
and failing fast (one line, ``ViewerUnavailable``) when a live viewer cannot start or stops
answering: a stream waiting for a viewer that never came would block forever.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass

import rerun as rr

_SINK_KINDS = ("save", "spawn", "serve")


@dataclass(frozen=True)
class RerunSink:
    """Where a recording goes: an .rrd file, a spawned viewer, or a gRPC (+ web viewer) server."""

    kind: str
    """"save" (write ``path``), "spawn" (start a native viewer) or "serve" (gRPC server)."""
    path: str | None = None
    """The .rrd file of a "save" sink."""
    grpc_port: int | None = None
    """Port of a "serve" sink's gRPC server (None: Rerun's default)."""
    web_viewer: bool = True
    """For "serve": also serve the web viewer, connected to the gRPC server."""

    def __post_init__(self):
        if self.kind not in _SINK_KINDS:
            raise ValueError(f"kind must be one of {', '.join(_SINK_KINDS)}, got {self.kind!r}")
        if self.kind == "save" and not self.path:
            raise ValueError("path must be a file name for a 'save' sink")
        if self.grpc_port is not None and not (isinstance(self.grpc_port, int) and 0 < self.grpc_port < 65536):
            raise ValueError(f"grpc_port must be an integer in 1..65535, got {self.grpc_port!r}")

    @staticmethod
    def save(path) -> "RerunSink":
        return RerunSink("save", path=str(path))

    @staticmethod
    def spawn() -> "RerunSink":
        return RerunSink("spawn")

    @staticmethod
    def serve(grpc_port: int | None = None, web_viewer: bool = True) -> "RerunSink":
        return RerunSink("serve", grpc_port=grpc_port, web_viewer=web_viewer)

    def attach(self, recording: rr.RecordingStream, blueprint=None) -> str | None:
        """Connect ``recording`` to this sink; returns the server URI of a "serve" sink.

        A viewer that cannot start raises ``ViewerUnavailable`` (one line) at once: without a
        display a spawned viewer dies, and a stream waiting for it would block forever."""
        if self.kind == "save":
            recording.save(self.path, default_blueprint=blueprint)
            return None
        if self.kind == "spawn":
            if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
                raise ViewerUnavailable("cannot spawn a Rerun viewer: no display ($DISPLAY and $WAYLAND_DISPLAY are "
                                        "unset); save a recording (--rerun out.rrd) or serve it (--rerun-serve)")
            recording.spawn(default_blueprint=blueprint)
            check_connection(recording, "the spawned Rerun viewer")
            return None
        try:
            uri = recording.serve_grpc(grpc_port=self.grpc_port, default_blueprint=blueprint)
            # a port in use only shows in the server thread: it shuts down, and a flush says so
            recording.flush(timeout_sec=VIEWER_TIMEOUT_S)
            if self.web_viewer:
                rr.serve_web_viewer(connect_to=uri, open_browser=False)
        except (RuntimeError, OSError) as error:
            raise ViewerUnavailable(f"cannot serve the recording (gRPC port {self.grpc_port or 'default'}): "
                                    f"{str(error).splitlines()[0]}") from None
        return uri


class ViewerUnavailable(RuntimeError):
    """A Rerun viewer or server that cannot be reached (one-line message)."""


#: How long a live sink may take to accept data before ``ViewerUnavailable`` [s].
VIEWER_TIMEOUT_S = 5.0


def check_connection(recording: rr.RecordingStream, what: str) -> None:
    try:
        recording.flush(timeout_sec=VIEWER_TIMEOUT_S)
    except RuntimeError as error:
        raise ViewerUnavailable(f"{what} is not reachable: {str(error).splitlines()[0]}") from None


def wait_for_viewer(uri: str | None, stream=None) -> None:
    """Keep a served recording alive until Ctrl-C (the server lives in this process)."""
    stream = sys.stderr if stream is None else stream
    stream.write(f"serving Rerun recording at {uri}; press Ctrl-C to stop\n")
    stream.flush()
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass

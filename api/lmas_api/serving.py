"""Serving the app with uvicorn so that open event streams end when the server stops.

uvicorn's graceful shutdown waits for every open response to end, and an event stream
(`GET /events/stream`) does not end by itself. The server here sets the app's closing signal
(`closing_signal`) the moment it is asked to stop (SIGINT, SIGTERM); the streams watch it
and end, and the shutdown goes on as usual.
"""

from __future__ import annotations

import contextlib
import threading
from types import FrameType

import uvicorn
from fastapi import FastAPI

STARTUP_FAILURE = 3  # the exit code uvicorn.run gives when the server could not start
_MAKING = threading.Lock()


def closing_signal(app: FastAPI) -> threading.Event:
    """Set once the server serving `app` is stopping: what streams end on."""
    with _MAKING:
        closing: threading.Event | None = getattr(app.state, "closing", None)
        if closing is None:
            closing = app.state.closing = threading.Event()
        return closing


class Server(uvicorn.Server):
    """uvicorn's server, setting the app's closing signal when asked to stop."""

    def __init__(self, config: uvicorn.Config, closing: threading.Event) -> None:
        super().__init__(config)
        self._closing = closing

    def handle_exit(self, sig: int, frame: FrameType | None) -> None:
        self._closing.set()
        super().handle_exit(sig, frame)


def serve(app: FastAPI, *, host: str, port: int, log_level: str) -> None:
    """Run `app` until the process is asked to stop (as `uvicorn.run` does)."""
    server = Server(
        uvicorn.Config(app, host=host, port=port, log_level=log_level), closing_signal(app)
    )
    with contextlib.suppress(KeyboardInterrupt):  # as uvicorn.run: Ctrl-C is a normal stop
        server.run()
    if not server.started:
        raise SystemExit(STARTUP_FAILURE)

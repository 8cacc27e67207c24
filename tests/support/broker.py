"""A real MQTT broker for the device tests: Debian's `mosquitto` (`make system-deps` installs
it, as Java and Chromium) on a free loopback port, with a generated configuration in a
temporary folder; stopped on leaving, or restarted on the same port meanwhile."""

from __future__ import annotations

import getpass
import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest

from support.server import free_port

MOSQUITTO = shutil.which("mosquitto") or shutil.which("mosquitto", path="/usr/sbin:/sbin")


@dataclass
class Broker:
    host: str
    port: int
    folder: Path
    process: subprocess.Popen[bytes] | None = None

    def stop(self) -> None:
        if self.process is not None:
            self.process.terminate()
            self.process.wait(timeout=10)
            self.process = None

    def start(self) -> None:
        """Mosquitto on this broker's port with its configuration (no persistence: a
        restarted broker knows no session, subscription or retained message)."""
        self.process = subprocess.Popen(
            [MOSQUITTO or "mosquitto", "-c", str(self.folder / "mosquitto.conf")],
            stderr=subprocess.DEVNULL,
        )
        _wait_listening(self.port, self.process, self.folder)

    def restart(self, down_s: float = 0.5) -> None:
        """Stop the broker, leave it down `down_s` real seconds, start it again."""
        self.stop()
        time.sleep(down_s)
        self.start()

    @property
    def url(self) -> str:
        return f"mqtt://{self.host}:{self.port}"

    def log(self) -> str:
        return (self.folder / "mosquitto.log").read_text(encoding="utf-8", errors="replace")


def _wait_listening(port: int, process: subprocess.Popen[bytes], folder: Path) -> None:
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"mosquitto ended: {(folder / 'mosquitto.log').read_text()}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise RuntimeError(f"mosquitto did not listen on port {port}")


@contextmanager
def mosquitto(
    folder: Path, extra: str = "allow_anonymous true\n", port: int | None = None
) -> Iterator[Broker]:
    """A broker with `extra` configuration lines (default: anonymous clients allowed), on
    `port` or a free one."""
    if MOSQUITTO is None:
        pytest.fail(
            "mosquitto is not installed: run `make system-deps` (apt-get install mosquitto)"
        )
    port = port or free_port()
    conf = folder / "mosquitto.conf"
    conf.write_text(
        f"listener {port} 127.0.0.1\n"
        "persistence false\n"
        "set_tcp_nodelay true\n"
        f"log_dest file {folder / 'mosquitto.log'}\n"
        "log_type all\n"
        f"user {getpass.getuser()}\n" + extra,  # as root, stay root: the files here are ours
        encoding="utf-8",
    )
    broker = Broker("127.0.0.1", port, folder)
    try:
        broker.start()
        yield broker
    finally:
        broker.stop()

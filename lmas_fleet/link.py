"""One vehicle's MQTT connection (paho-mqtt 2.x), with the last will of section 6.14.

The broker URL carries no secret (`mqtt://host:port`, `mqtts://` for TLS); the user name,
password and TLS files come from the environment: `LMAS_MQTT_USERNAME` (`{serial}` in it
becomes the vehicle's serial number, for one broker account per vehicle),
`LMAS_MQTT_PASSWORD`, `LMAS_MQTT_CA_FILE`, `LMAS_MQTT_CERT_FILE`, `LMAS_MQTT_KEY_FILE`.
The MQTT client id is the serial number (what a `%c` ACL pattern checks).
"""

from __future__ import annotations

import json
import logging
import os
import ssl
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlsplit

import paho.mqtt.client as paho
from paho.mqtt.enums import CallbackAPIVersion

log = logging.getLogger(__name__)
Deliver = Callable[[str, bytes], None]
Json = dict[str, Any]


@dataclass(frozen=True)
class Broker:
    host: str
    port: int
    tls: bool = False
    username: str | None = None
    password: str | None = field(default=None, repr=False)
    ca_file: str | None = None
    cert_file: str | None = None
    key_file: str | None = None

    @classmethod
    def from_url(cls, url: str, env: Mapping[str, str] | None = None) -> Broker:
        """ValueError for a URL that is not mqtt[s]://host[:port] or holds a password."""
        env = os.environ if env is None else env
        parts = urlsplit(url)
        if parts.scheme not in ("mqtt", "mqtts") or not parts.hostname:
            raise ValueError("the broker URL is mqtt://host[:port] or mqtts://host[:port]")
        if parts.password is not None:
            raise ValueError("no password in the broker URL: set LMAS_MQTT_PASSWORD instead")
        tls = parts.scheme == "mqtts"
        return cls(
            host=parts.hostname,
            port=parts.port or (8883 if tls else 1883),
            tls=tls,
            username=parts.username or env.get("LMAS_MQTT_USERNAME") or None,
            password=env.get("LMAS_MQTT_PASSWORD") or None,
            ca_file=env.get("LMAS_MQTT_CA_FILE") or None,
            cert_file=env.get("LMAS_MQTT_CERT_FILE") or None,
            key_file=env.get("LMAS_MQTT_KEY_FILE") or None,
        )

    @property
    def safe_url(self) -> str:
        return f"{'mqtts' if self.tls else 'mqtt'}://{self.host}:{self.port}"


class Link:
    """A vehicle's connection: connect with a retained last will, subscribe, publish. When
    the connection is lost paho connects again; the subscriptions are renewed and
    `on_reconnect` runs (the vehicle announces itself ONLINE again)."""

    def __init__(self, broker: Broker, serial: str, will: tuple[str, Json]) -> None:
        self._client = paho.Client(CallbackAPIVersion.VERSION2, client_id=serial)
        self._broker = broker
        self._ready = threading.Event()
        self._refusal: str | None = None
        self._pending: list[paho.MQTTMessageInfo] = []
        self._subscriptions: list[str] = []
        self._on_reconnect: Callable[[], None] = lambda: None
        if broker.username is not None:
            self._client.username_pw_set(
                broker.username.replace("{serial}", serial), broker.password
            )
        if broker.tls:
            self._client.tls_set(
                ca_certs=broker.ca_file,
                certfile=broker.cert_file,
                keyfile=broker.key_file,
                tls_version=ssl.PROTOCOL_TLS_CLIENT,
            )
        self._client.will_set(will[0], json.dumps(will[1]), qos=1, retain=True)
        self._client.on_connect = self._on_connect

    def _on_connect(self, _c: Any, _u: Any, _f: Any, reason: Any, _p: Any) -> None:
        if reason.is_failure:
            self._refusal = str(reason)
        else:
            for name in self._subscriptions:
                self._client.subscribe(name, qos=0)
            if self._ready.is_set():
                self._on_reconnect()
        self._ready.set()

    def connect(
        self,
        subscriptions: list[str],
        deliver: Deliver,
        on_reconnect: Callable[[], None],
        timeout_s: float = 10.0,
    ) -> None:
        def on_message(_c: Any, _u: Any, message: paho.MQTTMessage) -> None:
            deliver(message.topic, bytes(message.payload))

        self._client.on_message = on_message
        self._subscriptions, self._on_reconnect = subscriptions, on_reconnect
        try:
            self._client.connect(self._broker.host, self._broker.port, keepalive=15)
        except OSError as error:
            raise ConnectionError(f"cannot reach {self._broker.safe_url}: {error}") from error
        self._client.loop_start()
        if not self._ready.wait(timeout_s) or self._refusal is not None:
            self._client.loop_stop()
            raise ConnectionError(f"{self._broker.safe_url} refused: {self._refusal or 'timeout'}")

    def publish(self, topic: str, payload: Json, qos: int = 0, retain: bool = False) -> None:
        info = self._client.publish(topic, json.dumps(payload), qos=qos, retain=retain)
        if qos > 0:
            self._pending = [*(p for p in self._pending if not p.is_published()), info]

    def close(self) -> None:
        """A graceful end, once the broker has what we sent at QoS 1: no last will."""
        for info in self._pending:
            try:
                info.wait_for_publish(timeout=2.0)
            except (RuntimeError, ValueError):  # the connection is gone: nothing to wait for
                break
        self._client.disconnect()
        self._client.loop_stop()

    def break_off(self) -> None:
        """End the connection without an MQTT DISCONNECT, as a crash would: the broker then
        publishes the last will (CONNECTIONBROKEN)."""
        self._client.loop_stop()
        sock = self._client.socket()
        if sock is not None:
            sock.close()

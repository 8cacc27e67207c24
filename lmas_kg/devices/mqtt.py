"""A thin MQTT client for master control over `paho-mqtt` (2.x).

Why paho: it is the Eclipse reference client for Python, maintained, speaks MQTT 3.1.1 and
5, does TLS with client certificates and the last will VDA 5050 needs (section 6.14), and
runs its network loop in its own thread, so the synchronous holons can use it without an
event loop (`aiomqtt`, the asyncio client, is itself a wrapper over paho).

Settings: the broker's address comes as a URL without secrets (`mqtt://host:1883`,
`mqtts://host:8883` for TLS; a user name may be in it), the password and the TLS files from
options or the environment (`LMAS_MQTT_USERNAME`, `LMAS_MQTT_PASSWORD`, `LMAS_MQTT_CA_FILE`,
`LMAS_MQTT_CERT_FILE`, `LMAS_MQTT_KEY_FILE`). A URL carrying a password is refused, so it
never ends up in a log or a process list; `safe_url` is what may be shown.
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
from paho.mqtt.reasoncodes import ReasonCode

log = logging.getLogger(__name__)
Handler = Callable[[str, bytes], None]
ENV_PREFIX = "LMAS_MQTT_"
_SCHEMES = {"mqtt": (False, 1883), "mqtts": (True, 8883)}


@dataclass(frozen=True)
class MqttSettings:
    host: str = "127.0.0.1"
    port: int = 1883
    username: str | None = None
    password: str | None = field(default=None, repr=False)
    tls: bool = False
    ca_file: str | None = None
    cert_file: str | None = None
    key_file: str | None = None
    client_id: str = ""
    keepalive_s: int = 15  # VDA 5050 6.14: a heartbeat of about 15 seconds

    @classmethod
    def from_url(
        cls, url: str, env: Mapping[str, str] | None = None, **options: Any
    ) -> MqttSettings:
        """Settings from `mqtt[s]://[user@]host[:port]`, the environment, then `options`
        (which win). ValueError for another scheme or a password in the URL."""
        env = os.environ if env is None else env
        parts = urlsplit(url)
        if parts.scheme not in _SCHEMES or not parts.hostname:
            raise ValueError("the broker URL is mqtt://host[:port] or mqtts://host[:port]")
        if parts.password is not None:
            raise ValueError(
                f"no password in the broker URL: set {ENV_PREFIX}PASSWORD instead (URLs get logged)"
            )
        tls, default_port = _SCHEMES[parts.scheme]
        from_env = {
            key: env[ENV_PREFIX + key.upper()]
            for key in ("username", "password", "ca_file", "cert_file", "key_file")
            if env.get(ENV_PREFIX + key.upper())
        }
        values: dict[str, Any] = {"host": parts.hostname, "port": parts.port or default_port}
        values |= {"tls": tls} | from_env
        if parts.username:
            values["username"] = parts.username
        return cls(**(values | {k: v for k, v in options.items() if v is not None}))

    @property
    def safe_url(self) -> str:
        """The broker as it may be logged: scheme, user name, host and port, no secret."""
        user = f"{self.username}@" if self.username else ""
        return f"{'mqtts' if self.tls else 'mqtt'}://{user}{self.host}:{self.port}"


@dataclass(frozen=True)
class Will:
    """The message the broker publishes for us when our connection breaks."""

    topic: str
    payload: Mapping[str, Any]
    qos: int = 1
    retain: bool = True


class MqttClient:
    """One connection to the broker: publish JSON, subscribe with a handler per filter.
    Handlers run on paho's network thread; an exception in one is logged, never fatal.
    After a lost connection paho connects again by itself; the subscriptions are renewed
    then (the broker forgets them with the clean session) and `on_reconnect` runs, on
    paho's thread (what was said while the connection was down is lost: QoS 0);
    `on_disconnect` runs when the connection is lost."""

    def __init__(self, settings: MqttSettings, will: Will | None = None) -> None:
        self.settings = settings
        self._client = paho.Client(CallbackAPIVersion.VERSION2, client_id=settings.client_id)
        self._connected = threading.Event()
        self._refused: str | None = None
        self._subscriptions: dict[str, int] = {}  # topic filter -> QoS
        self.on_reconnect: Callable[[], None] | None = None
        self.on_disconnect: Callable[[], None] | None = None
        self._closing = False
        if settings.username is not None:
            self._client.username_pw_set(settings.username, settings.password)
        if settings.tls:
            self._client.tls_set(
                ca_certs=settings.ca_file,
                certfile=settings.cert_file,
                keyfile=settings.key_file,
                tls_version=ssl.PROTOCOL_TLS_CLIENT,
            )
        if will is not None:
            self._client.will_set(will.topic, json.dumps(will.payload), will.qos, will.retain)
        self._client.on_connect = self._on_connect
        self._client.on_disconnect = self._on_disconnect

    def _on_connect(self, _c: Any, _u: Any, _f: Any, reason: ReasonCode, _p: Any) -> None:
        if reason.is_failure:
            self._refused = str(reason)
        else:
            for topic_filter, qos in self._subscriptions.items():
                self._client.subscribe(topic_filter, qos)
            if self._connected.is_set():
                log.warning("connected again to %s", self.settings.safe_url)
                if self.on_reconnect is not None:
                    self.on_reconnect()
        self._connected.set()

    def _on_disconnect(self, _c: Any, _u: Any, _f: Any, reason: ReasonCode, _p: Any) -> None:
        if not self._closing:
            log.warning("lost the connection to %s: %s", self.settings.safe_url, reason)
            if self.on_disconnect is not None:
                self.on_disconnect()

    def connect(self, timeout_s: float = 10.0) -> None:
        """Connect and wait for the broker's answer; ConnectionError naming the broker
        (never the password) when it refuses or does not answer."""
        where = self.settings.safe_url
        try:
            self._client.connect(self.settings.host, self.settings.port, self.settings.keepalive_s)
        except OSError as error:
            raise ConnectionError(f"cannot reach the MQTT broker {where}: {error}") from error
        self._client.loop_start()
        if not self._connected.wait(timeout_s) or self._refused is not None:
            self.close()
            raise ConnectionError(f"the MQTT broker {where} refused: {self._refused or 'timeout'}")
        log.info("connected to %s", where)

    def subscribe(self, topic_filter: str, handler: Handler, qos: int = 0) -> None:
        def deliver(_c: Any, _u: Any, message: paho.MQTTMessage) -> None:
            try:
                handler(message.topic, bytes(message.payload))
            except Exception:
                log.exception("the handler of %s failed on a message", message.topic)

        self._client.message_callback_add(topic_filter, deliver)
        self._subscriptions[topic_filter] = qos
        if self._client.is_connected():
            self._client.subscribe(topic_filter, qos)

    def publish(
        self, topic: str, payload: Mapping[str, Any], qos: int = 0, retain: bool = False
    ) -> None:
        info = self._client.publish(topic, json.dumps(payload), qos, retain)
        if info.rc != paho.MQTT_ERR_SUCCESS:
            log.warning("not sent on %s: %s", topic, paho.error_string(info.rc))

    def close(self) -> None:
        self._closing = True
        self._client.disconnect()
        self._client.loop_stop()

"""The read path for many viewers, against a real server: the views' ETag and 304, and the
push stream `GET /events/stream` (every transition in order, resuming, a reset's status,
and a server that still stops promptly with streams open)."""

from __future__ import annotations

import json
import signal
import threading
import time
from typing import Any

import httpx
import pytest

from support.server import Server, start_server, wait_for

VIEWS = ("/snapshot", "/holons", "/holons?kind=OrderHolon", "/orders")


class Stream:
    """A server-sent event stream read in a thread: `events` as (kind, id, data), oldest
    first; `ended` once the server closed it."""

    def __init__(self, url: str, *, params: dict | None = None, headers: dict | None = None):
        self.events: list[tuple[str, str | None, dict[str, Any]]] = []
        self.received_at: list[float] = []
        self.status_code: int | None = None
        self.content_type = ""
        self.ended = threading.Event()
        self._client = httpx.Client(timeout=httpx.Timeout(10, read=60))
        self._thread = threading.Thread(
            target=self._read, args=(url + "/events/stream", params, headers), daemon=True
        )
        self._thread.start()

    def _read(self, url: str, params: dict | None, headers: dict | None) -> None:
        try:
            with self._client.stream("GET", url, params=params, headers=headers) as r:
                self.status_code = r.status_code
                self.content_type = r.headers.get("content-type", "")
                kind, ident, data = "message", None, []
                for line in r.iter_lines():
                    if line == "":
                        if data:
                            self.events.append((kind, ident, json.loads("\n".join(data))))
                            self.received_at.append(time.time())
                        kind, ident, data = "message", None, []
                    elif line.startswith("event:"):
                        kind = line[6:].strip()
                    elif line.startswith("id:"):
                        ident = line[3:].strip()
                    elif line.startswith("data:"):
                        data.append(line[5:].strip())
        except httpx.HTTPError:
            pass  # closed by `close`
        finally:
            self.ended.set()

    def of(self, kind: str) -> list[dict[str, Any]]:
        return [data for k, _, data in self.events if k == kind]

    def wait(self, predicate, timeout_s: float = 60) -> None:
        wait_for(lambda: predicate(self) or self.ended.is_set(), timeout_s, 0.02)
        assert predicate(self), self.events[-5:]

    def close(self) -> None:
        self._client.close()
        self._thread.join(timeout=10)


def finished(stream: Stream) -> bool:
    return any(s["state"] == "finished" for s in stream.of("status"))


@pytest.fixture
def idle(planned_server: Server) -> Server:
    """The planned server with its simulation reset."""
    with planned_server.client() as c:
        assert c.post("/simulation/reset").status_code == 200
    return planned_server


# -- ETag and 304 ----------------------------------------------------------------------------


def test_each_view_carries_its_version_and_a_repeat_is_answered_304(idle: Server):
    with idle.client() as c:
        for path in VIEWS:
            first = c.get(path)
            assert first.status_code == 200, (path, first.text)
            etag = first.headers["etag"]
            assert etag.startswith('"') and etag.endswith('"') and len(etag) > 2
            assert first.headers["cache-control"] == "no-cache"
            for header in (etag, f"W/{etag}", f'"other", {etag}', "*"):
                again = c.get(path, headers={"If-None-Match": header})
                assert again.status_code == 304, (path, header)
                assert again.content == b"" and again.headers["etag"] == etag
            stale = c.get(path, headers={"If-None-Match": '"not-the-version"'})
            assert stale.status_code == 200 and stale.content == first.content
            assert stale.headers["etag"] == etag


def test_a_new_version_once_the_simulation_moves_on(idle: Server):
    with idle.client() as c:
        before = {path: c.get(path) for path in VIEWS}
        assert c.get("/simulation/record").status_code == 404  # nothing executed yet
        assert c.put("/simulation/time", json={"time_s": 40.0}).status_code == 200
        for path, old in before.items():
            now = c.get(path, headers={"If-None-Match": old.headers["etag"]})
            assert now.status_code == 200 and now.headers["etag"] != old.headers["etag"]
        snapshot = c.get("/snapshot").json()
        assert snapshot["time_s"] == snapshot["simulation"]["time_s"] == 40.0
        assert snapshot["simulation"]["state"] == "paused" and snapshot["holons"]
        assert all("events" in h for h in snapshot["holons"])  # the HolonOut shape, as before
        record = c.get("/simulation/record")
        assert record.status_code == 200 and record.json()["simulation"]["time_s"] == 40.0
        repeat = c.get("/simulation/record", headers={"If-None-Match": record.headers["etag"]})
        assert repeat.status_code == 304
        # a paused simulation does not move: the versions stay
        assert c.get("/snapshot").headers["etag"] == c.get("/snapshot").headers["etag"]


def test_the_openapi_documents_the_304(server: Server):
    spec = httpx.get(server.url + "/openapi.json").json()
    for path in ("/snapshot", "/holons", "/orders", "/simulation/record"):
        answers = spec["paths"][path]["get"]["responses"]
        assert "304" in answers and "200" in answers, path
    stream = spec["paths"]["/events/stream"]["get"]["responses"]["200"]
    assert "text/event-stream" in stream["content"]


# -- the push stream -------------------------------------------------------------------------


def test_a_stream_pushes_every_transition_of_a_run_in_order(idle: Server):
    stream = Stream(idle.url)
    try:
        stream.wait(lambda s: s.of("status"), 30)
        assert stream.status_code == 200 and stream.content_type.startswith("text/event-stream")
        first = stream.events[0]
        assert first[0] == "status" and first[2]["state"] == "idle"
        assert {"version", "committed_at", "transitions", "speed"} <= set(first[2])
        with idle.client() as c:
            assert c.post("/simulation/start", json={"speed": 400}).status_code == 200
            stream.wait(finished, 120)
            history = c.get("/events", params={"limit": 10000}).json()
        transitions = stream.of("transition")
        assert [t["sequence"] for t in transitions] == list(range(1, len(history) + 1))
        assert [{k: v for k, v in t.items() if k != "committed_at"} for t in transitions] == history
        ids = [ident for kind, ident, _ in stream.events if kind == "transition"]
        assert ids == [str(t["sequence"]) for t in transitions]
        received = [at for (kind, _, _), at in zip(stream.events, stream.received_at, strict=True)
                    if kind == "transition"]  # fmt: skip
        for t, at in zip(transitions, received, strict=True):
            assert 0 <= at - t["committed_at"] < 30
        states = [s["state"] for s in stream.of("status")]
        assert states[0] == "idle" and "running" in states and states[-1] == "finished"
    finally:
        stream.close()


def test_a_stream_resumes_after_last_event_id_or_after(planned_server: Server):
    with planned_server.client() as c:
        c.post("/simulation/reset")
        c.post("/simulation/start", json={"paced": False})
        wait_for(lambda: c.get("/simulation").json()["state"] == "finished", 60)
        total = c.get("/simulation").json()["transitions"]
    assert total > 10
    cases = (
        ({"headers": {"Last-Event-ID": "7"}}, 7),
        ({"params": {"after": 3}}, 3),
        ({"params": {"after": 3}, "headers": {"Last-Event-ID": "9"}}, 9),  # the header wins
    )
    for kwargs, after in cases:
        stream = Stream(planned_server.url, **kwargs)
        try:
            wanted = total - after
            stream.wait(lambda s, n=wanted: len(s.of("transition")) >= n, 30)
            time.sleep(0.2)  # nothing more comes
            assert stream.events[0][0] == "status"
            sequences = [t["sequence"] for t in stream.of("transition")]
            assert sequences == list(range(after + 1, total + 1)), kwargs
        finally:
            stream.close()


def test_a_reset_sends_a_status_event(planned_server: Server):
    with planned_server.client() as c:
        c.put("/simulation/time", json={"time_s": 30.0})
        stream = Stream(planned_server.url)
        try:
            stream.wait(lambda s: s.of("status") and s.of("transition"), 30)
            assert c.post("/simulation/reset").status_code == 200
            stream.wait(lambda s: s.of("status")[-1]["state"] == "idle", 30)
            assert stream.of("status")[-1]["transitions"] == 0
        finally:
            stream.close()


def test_a_bad_last_event_id_is_refused_naming_the_header(server: Server):
    r = httpx.get(server.url + "/events/stream", headers={"Last-Event-ID": "seven"})
    assert r.status_code == 422 and r.headers["content-type"].startswith("application/problem")
    assert any(v["location"].endswith("last-event-id") for v in r.json()["violations"]), r.text
    assert httpx.get(server.url + "/events/stream", params={"after": -1}).status_code == 422


def test_the_server_stops_promptly_with_streams_open(tmp_path):
    srv = start_server(tmp_path)
    streams = [Stream(srv.url) for _ in range(3)]
    try:
        for stream in streams:
            stream.wait(lambda s: s.of("status"), 30)
        t0 = time.monotonic()
        srv.process.send_signal(signal.SIGINT)
        srv.process.wait(timeout=15)
        assert time.monotonic() - t0 < 5
        assert all(s.ended.wait(5) for s in streams)
    finally:
        for stream in streams:
            stream.close()
        srv.stop()

// The page's link to the execution: server-sent events from GET /events/stream (every state
// transition as the holons write it, and the simulation's status when it changes) and the
// simulated clock, run on locally between two events at the simulation's speed.

const clock = { time_s: 0, speed: null, state: "idle", wall: performance.now() };
// push latency (s): wall time the page received a transition minus the time the server
// committed it; the last 2 000 kept for bench/operator_page.py
const latencies = [];
window.lmasPushLatencies = latencies;

export function setClock(status) {
  clock.time_s = status.time_s;
  clock.speed = status.speed;
  clock.state = status.state;
  clock.wall = performance.now();
}

// The simulated time now: the last status's time, moved on at the speed while running.
export function clockNow() {
  if (clock.state !== "running" || !clock.speed) return clock.time_s;
  return clock.time_s + ((performance.now() - clock.wall) / 1000) * clock.speed;
}

// A transition at simulated time t was written: the clock is at least there.
export function advanceClock(t) {
  if (clock.state !== "running" || t <= clockNow()) return;
  clock.time_s = t;
  clock.wall = performance.now();
}

export function clockState() {
  return clock.state;
}

// Opens the stream; `onTransition(event)` for each transition, `onStatus(status)` for each
// status. The browser reconnects by itself and resumes after the last event id it saw.
export function connect({ onTransition, onStatus, onError }) {
  const source = new EventSource("/events/stream");
  source.addEventListener("transition", (m) => {
    const e = JSON.parse(m.data);
    if (typeof e.committed_at === "number") {
      latencies.push(Date.now() / 1000 - e.committed_at);
      if (latencies.length > 2000) latencies.shift();
    }
    onTransition(e);
  });
  source.addEventListener("status", (m) => onStatus(JSON.parse(m.data)));
  source.onerror = () => onError && onError();
  return source;
}

// The operator page: everything comes from the REST API. Changes are pushed by the server
// (GET /events/stream); the page then re-reads the views that changed (answered 304 when they
// did not) and animates the floor map and the Gantt chart's now line every frame.
import { $, api, cell, explain, fmt, forget, say } from "./api.js";
import { drawCurve } from "./curve.js";
import { drawGantt, moveNow } from "./gantt.js";
import { applyTransition, closeDetail, drawHolons, holonOf, refreshDetail, setCommandHandler, showHolon } from "./holons.js";
import { advanceClock, clockNow, connect, setClock } from "./live.js";
import { drawOrders } from "./orders.js";

let job = null;
let floor = null;
let horizon = 0;
let scrubbing = false;

// -- case ---------------------------------------------------------------------------------

async function showCase(res) {
  const el = $("case-summary");
  if (!res.ok) return explain(el, res);
  const s = res.data;
  say(el, `Case ${s.case}: shop floor ${s.shop_floor}, ${s.station_types} station types, ` +
    `${s.equipment_units} equipment units, assembly types ${s.assembly_types.join(", ")}; ` +
    `orders: ${s.orders.join(", ") || "none"}.`);
  const select = $("assembly-type");
  select.replaceChildren(...s.assembly_types.map((t) => new Option(t, t)));
  let n = 1;
  while (s.orders.includes(`ORDER_${n}`)) n += 1;
  $("order-id").value = `ORDER_${n}`;
  refresh({ plan: true });
  fillUnits();
}

$("example-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  say($("case-summary"), "Loading…");
  showCase(await api("POST", "/knowledge/examples/" + encodeURIComponent($("example").value)));
});

$("upload-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  const files = {};
  for (const f of $("files").files) {
    try { files[f.name] = JSON.parse(await f.text()); } catch (err) { files[f.name] = await f.text(); }
  }
  showCase(await api("PUT", "/knowledge", files));
});

$("generate-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  say($("case-summary"), "Generating…");
  showCase(await api("POST", "/knowledge/generate",
    { case: $("bench").value, seed: Number($("seed").value) }));
});

// -- orders and planning --------------------------------------------------------------------

$("order-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  const order = {
    orders: [{ id: $("order-id").value, items: [
      { assembly_type: $("assembly-type").value, quantity: Number($("quantity").value) }] }],
    optimization: { time_limit_s: Number($("time-limit").value) },
  };
  if ($("live-mode").value) order.optimization.live = $("live-mode").value;
  const res = await api("POST", "/orders", order);
  if (!res.ok) return explain($("job"), res);
  job = res.data.job.id;
  say($("job"), `Order accepted; planning job ${job} queued.`);
  watchJob(Number($("time-limit").value));
});

async function watchJob(limit) {
  const res = await api("GET", "/jobs/" + job);
  if (!res.ok) return explain($("job"), res);
  const j = res.data;
  const p = j.progress;
  const fmt = (x) => (x === null || x === undefined ? "–" : Number(x).toFixed(1));
  let text = `Job ${j.id}: ${j.status}`;
  if (p) text += ` · ${fmt(p.elapsed_s)} s · incumbent ${fmt(p.incumbent_s)} s · bound ` +
    `${fmt(p.bound_s)} s · gap ${p.gap === null ? "–" : (100 * p.gap).toFixed(2) + " %"} (${p.phase})`;
  if (j.result) text += ` · ${j.result.status}, makespan ${fmt(j.result.makespan_s)} s`;
  const live = j.result && j.result.live;
  if (live) text += ` · planned into the run: live ${live.mode}` +
    (live.chosen !== live.mode ? ` → ${live.chosen}` : "") + `, churn ${live.churn ?? "–"}`;
  if (j.error) text += ` · ${j.error}`;
  say($("job"), text);
  $("job").dataset.status = j.status;
  const done = !["queued", "running"].includes(j.status);
  const frac = done ? 1 : Math.min(0.99, (p ? p.elapsed_s : 0) / Math.max(1, limit));
  $("job-bar-fill").style.width = (100 * frac).toFixed(0) + "%";
  if (done) {
    refresh({ plan: true });
    const s = await api("GET", "/knowledge/summary");
    if (s.ok) showCase(s);
  } else {
    setTimeout(() => watchJob(limit), 300);
  }
}

// -- disruptions ---------------------------------------------------------------------------

async function fillUnits() {
  const res = await api("GET", "/knowledge");
  if (!res.ok) return;
  // station equipment only: the service refuses transporter failures (not modelled)
  const transporters = new Set(
    (res.data["assembly_equipment_type.json"] || []).filter((t) => t.kind === "transporter").map((t) => t.id),
  );
  const units = (res.data["assembly_equipment.json"] || [])
    .filter((u) => !transporters.has(u.equipment_type))
    .map((u) => u.id);
  const select = $("fail-unit");
  const was = select.value;
  select.replaceChildren(...units.map((u) => new Option(u, u)));
  if (units.includes(was)) select.value = was;
}

function failureTime() {
  const text = $("fail-at").value.trim();
  if (!text || text.toLowerCase() === "now") return null;
  const n = Number(text);
  return Number.isFinite(n) ? n : text;
}

function describe(d) {
  const at = d.at_s === null || d.at_s === undefined ? `end of ${d.at_operation_end}` : `t = ${d.at_s.toFixed(1)} s`;
  let text = `#${d.id} ${d.unit} at ${at}: ${d.status}`;
  if (d.strategy) text += `, ${d.strategy} (${d.chosen_by})`;
  if (d.replacement) text += `, replacement ${d.replacement}`;
  if (d.handling_duration_s !== null && d.handling_duration_s !== undefined) {
    text += `, handled in ${d.handling_duration_s.toFixed(1)} s`;
  }
  if (d.fallback) text += ` (${d.fallback})`;
  return text;
}

async function injectFailure(e) {
  e.preventDefault();
  const body = { unit: $("fail-unit").value, at: failureTime(), strategy: $("fail-strategy").value };
  say($("disruption-status"), "Injecting…");
  const res = await api("POST", "/disruptions", body);
  if (!res.ok) return explain($("disruption-status"), res);
  say($("disruption-status"), "Failure injected: " + describe(res.data));
  refresh();
}

function drawDisruptions(list) {
  $("disruption-table").hidden = list.length === 0;
  $("disruption-rows").replaceChildren(...list.map((d) => {
    const tr = document.createElement("tr");
    tr.dataset.disruption = String(d.id);
    const pred = d.predicted ? Object.entries(d.predicted).map(([k, v]) => `${k} ${fmt(v)}`).join(", ") : "–";
    const at = d.at_s === null || d.at_s === undefined ? `end of ${d.at_operation_end}` : fmt(d.at_s);
    for (const text of [d.id, d.unit, d.station || "–", at, d.strategy || `(${d.requested} asked)`, d.chosen_by,
      pred, fmt(d.handling_duration_s), d.replacement || "–", d.status]) cell(tr, String(text));
    tr.lastChild.className = "disruption-" + d.status;
    return tr;
  }));
}

// -- simulation control -------------------------------------------------------------------

async function command(method, path, body) {
  const res = await api(method, path, body);
  if (!res.ok) explain($("job"), res);
  await refresh();
  refreshDetail();
}
setCommandHandler(command);

$("sim-start").addEventListener("click", () =>
  command("POST", "/simulation/start", { speed: Number($("speed").value) }));
$("sim-pause").addEventListener("click", () => command("POST", "/simulation/pause"));
$("sim-reset").addEventListener("click", () => command("POST", "/simulation/reset"));
$("sim-jump").addEventListener("click", () =>
  command("PUT", "/simulation/time", { time_s: Number($("sim-set").value) }));

// The scrub bar: dragging shows the floor at that moment from what the page holds; letting go
// sets the simulation's time there (backwards: the service replays the execution up to it).
$("scrub").addEventListener("input", () => {
  scrubbing = true;
  $("scrub-time").textContent = Number($("scrub").value).toFixed(1);
});
$("scrub-live").addEventListener("click", () => { scrubbing = false; });
$("scrub").addEventListener("change", async () => {
  await command("PUT", "/simulation/time", { time_s: Number($("scrub").value) });
  scrubbing = false;
});

// -- the floor map ---------------------------------------------------------------------------

function showFloor(model) {
  if (!window.FloorMap) return;
  if (!floor) {
    $("floor-map").replaceChildren(); // the placeholder text
    floor = window.FloorMap.create($("floor-map"), model);
    window.lmasFloor = floor; // for the page benchmark and the tests
    floor.onSelect = (id) => showHolon(holonOf.get(id) || id);
  } else {
    floor.setModel(model);
  }
  horizon = Math.max(model.horizon_s || 0, model.now_s || 0);
  $("scrub").max = String(Math.max(1, horizon));
}

// -- reading the views -----------------------------------------------------------------------

let pending = null;
let again = false;

// Re-reads every view (those unchanged answer 304 and are not redrawn). Calls while one runs
// are folded into one more pass after it.
async function refresh(opts = {}) {
  if (opts.plan) forget("/schedule");
  if (pending) {
    again = true;
    return pending;
  }
  pending = (async () => {
    try {
      do {
        again = false;
        await readAll(opts);
      } while (again);
    } finally {
      pending = null;
    }
  })();
  return pending;
}

async function readAll(opts) {
  const res = await api("GET", "/simulation");
  if (!res.ok) return;
  const s = res.data;
  setClock(s);
  $("sim-state").textContent = s.state + (s.error ? " (" + s.error + ")" : "");
  document.body.dataset.simulation = s.state;
  if (s.configured) {
    const rec = await api("GET", "/simulation/record");
    if (rec.ok && (rec.changed || opts.plan)) drawGantt(rec.data.schedule, rec.data.executed, s.time_s);
    const holons = await api("GET", "/holons");
    if (holons.ok && holons.changed) drawHolons(holons.data);
  } else {
    const plan = await api("GET", "/schedule");
    if (plan.changed || opts.plan) drawGantt(plan.ok ? plan.data : null, null, 0);
  }
  const fl = await api("GET", "/floor");
  if (fl.ok && fl.changed) showFloor(fl.data);
  const orders = await api("GET", "/orders");
  if (orders.ok && orders.changed) drawOrders(orders.data);
  const curve = await api("GET", "/planning/history");
  if (curve.changed) drawCurve(curve.ok ? curve.data : null);
  const d = await api("GET", "/disruptions");
  if (d.ok && d.changed) drawDisruptions(d.data);
}

// -- the live loop ---------------------------------------------------------------------------

let soon = null;
function refreshSoon() {
  if (soon === null) soon = setTimeout(() => { soon = null; refresh(); }, 250);
}

function frame() {
  const t = scrubbing ? Number($("scrub").value) : clockNow();
  if (floor) floor.draw(t);
  moveNow(t);
  $("sim-time").textContent = t.toFixed(1);
  if (!scrubbing) {
    $("scrub").value = String(t);
    $("scrub-time").textContent = t.toFixed(1);
  }
  requestAnimationFrame(frame);
}

function init() {
  if (document.body.dataset.tokenRequired === "true") {
    $("token-box").hidden = false;
    $("token").value = sessionStorage.getItem("lmas-token") || "";
    $("token").addEventListener("change", () => sessionStorage.setItem("lmas-token", $("token").value));
  }
  $("disruption-form").addEventListener("submit", injectFailure);
  $("detail-close").addEventListener("click", closeDetail);
  api("GET", "/knowledge/summary").then((res) => { if (res.ok) showCase(res); });
  let poll = null;
  connect({
    onTransition: (e) => {
      applyTransition(e);
      advanceClock(e.time_s);
      refreshSoon();
    },
    onStatus: (s) => {
      setClock(s);
      if (poll !== null) { clearInterval(poll); poll = null; }
      refresh();
    },
    // the stream is down (the browser retries it): read the views every few seconds meanwhile
    onError: () => { if (poll === null) poll = setInterval(refresh, 3000); },
  });
  refresh({ plan: true });
  requestAnimationFrame(frame);
}

init();

// The operator page: everything comes from the REST API; the Gantt chart is drawn as SVG.
"use strict";

const $ = (id) => document.getElementById(id);
const SVG = "http://www.w3.org/2000/svg";
const OPERATIONAL = ["OrderHolon", "StationHolon", "AssemblyEquipmentHolon", "SubAssemblyHolon"];
let job = null;
let scheduleKey = null;
let plan = null;

function token() {
  return $("token").value || sessionStorage.getItem("lmas-token") || "";
}

async function api(method, path, body) {
  const headers = { Accept: "application/json" };
  if (body !== undefined) headers["Content-Type"] = "application/json";
  if (token()) headers.Authorization = "Bearer " + token();
  const res = await fetch(path, {
    method, headers, body: body === undefined ? undefined : JSON.stringify(body),
  });
  let data = null;
  const type = res.headers.get("content-type") || "";
  if (type.includes("json")) data = await res.json();
  return { ok: res.ok, status: res.status, data };
}

function explain(el, res) {
  const p = res.data || {};
  const list = (p.violations || []).map((v) => `${v.file} ${v.location} [${v.rule}] ${v.message}`);
  el.textContent = `${p.detail || "error " + res.status}` + (list.length ? "\n" + list.join("\n") : "");
  el.classList.add("error");
}

function say(el, text) {
  el.textContent = text;
  el.classList.remove("error");
}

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
  scheduleKey = null;
  refreshGantt();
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
  if (j.error) text += ` · ${j.error}`;
  say($("job"), text);
  $("job").dataset.status = j.status;
  const done = !["queued", "running"].includes(j.status);
  const frac = done ? 1 : Math.min(0.99, (p ? p.elapsed_s : 0) / Math.max(1, limit));
  $("job-bar-fill").style.width = (100 * frac).toFixed(0) + "%";
  if (done) {
    scheduleKey = null;
    refreshGantt();
    const s = await api("GET", "/knowledge/summary");
    if (s.ok) showCase(s);
  } else {
    setTimeout(() => watchJob(limit), 300);
  }
}

// -- simulation control -------------------------------------------------------------------

async function command(method, path, body) {
  const res = await api(method, path, body);
  if (!res.ok) explain($("job"), res);
  tick();
}

$("sim-start").addEventListener("click", () =>
  command("POST", "/simulation/start", { speed: Number($("speed").value) }));
$("sim-pause").addEventListener("click", () => command("POST", "/simulation/pause"));
$("sim-reset").addEventListener("click", () => command("POST", "/simulation/reset"));
$("sim-jump").addEventListener("click", () =>
  command("PUT", "/simulation/time", { time_s: Number($("sim-set").value) }));

// -- the Gantt chart ------------------------------------------------------------------------

function el(name, attrs, text) {
  const node = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

function drawGantt(schedule, executed, now) {
  const box = $("gantt");
  if (!schedule || !schedule.operations || !schedule.operations.length) {
    box.innerHTML = '<p class="status">No schedule yet.</p>';
    return;
  }
  const stations = [...new Set(schedule.stations.map((s) => s.id))].sort();
  const rows = stations.length + 1; // + transports
  const left = 70, top = 20, rowH = 28, width = Math.max(600, box.clientWidth - 10);
  const ends = schedule.operations.map((o) => o.end_s)
    .concat((executed ? executed.operations : []).map((o) => o.end_s))
    .concat(schedule.transports.map((t) => t.end_s))
    .concat(schedule.stations.map((s) => s.dissolve_s));
  const horizon = Math.max(...ends, now || 0, 1) * 1.02;
  const x = (t) => left + (t / horizon) * (width - left - 10);
  const svg = el("svg", { width, height: top + rows * rowH + 24, id: "gantt-svg",
    role: "img", "aria-label": "Gantt chart of plan and execution" });
  const rowOf = (station) => stations.indexOf(station);
  stations.forEach((s, i) => {
    svg.append(el("text", { x: 4, y: top + i * rowH + 17, class: "label" }, s));
    svg.append(el("line", { x1: left, x2: width, y1: top + (i + 1) * rowH, y2: top + (i + 1) * rowH, class: "grid" }));
  });
  svg.append(el("text", { x: 4, y: top + stations.length * rowH + 17, class: "label" }, "transport"));
  for (const s of schedule.stations) {
    const i = rowOf(s.id);
    svg.append(el("rect", { x: x(s.setup_start_s), y: top + i * rowH + 2, width: Math.max(1, x(s.ready_s) - x(s.setup_start_s)), height: rowH - 4, class: "setup" }));
  }
  for (const o of schedule.operations) {
    const i = rowOf(o.station);
    const r = el("rect", { x: x(o.start_s), y: top + i * rowH + 3, width: Math.max(1, x(o.end_s) - x(o.start_s)), height: (rowH - 6) / 2, class: "plan", "data-op": o.id });
    r.append(el("title", {}, `${o.id} planned ${o.start_s.toFixed(1)}–${o.end_s.toFixed(1)} s`));
    svg.append(r);
  }
  for (const t of schedule.transports) {
    svg.append(el("rect", { x: x(t.start_s), y: top + stations.length * rowH + 3, width: Math.max(1, x(t.end_s) - x(t.start_s)), height: (rowH - 6) / 2, class: "plan transport" }));
  }
  if (executed) {
    for (const o of executed.operations) {
      const i = rowOf(o.station);
      const r = el("rect", { x: x(o.start_s), y: top + i * rowH + 3 + (rowH - 6) / 2, width: Math.max(1, x(o.end_s) - x(o.start_s)), height: (rowH - 6) / 2, class: "exec", "data-op": o.id });
      r.append(el("title", {}, `${o.id} executed ${o.start_s.toFixed(1)}–${o.end_s.toFixed(1)} s`));
      svg.append(r);
    }
  }
  const axisY = top + rows * rowH;
  const step = niceStep(horizon / 8);
  for (let t = 0; t <= horizon; t += step) {
    svg.append(el("line", { x1: x(t), x2: x(t), y1: top, y2: axisY, class: "tick" }));
    svg.append(el("text", { x: x(t) - 10, y: axisY + 16, class: "axis" }, String(Math.round(t))));
  }
  if (now) svg.append(el("line", { x1: x(now), x2: x(now), y1: top - 6, y2: axisY, class: "now", id: "gantt-now" }));
  box.replaceChildren(svg);
}

function niceStep(raw) {
  const p = Math.pow(10, Math.floor(Math.log10(Math.max(raw, 1e-9))));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}

async function refreshGantt(status) {
  if (status && status.configured) {
    const rec = await api("GET", "/simulation/record");
    if (rec.ok) {
      plan = rec.data.schedule;
      drawGantt(rec.data.schedule, rec.data.executed, status.time_s);
      return;
    }
  }
  const res = await api("GET", "/schedule");
  const key = res.ok ? JSON.stringify([res.data.makespan_s, res.data.operations.length, res.data.solve_time_s]) : "none";
  if (key === scheduleKey && !status) return;
  scheduleKey = key;
  plan = res.ok ? res.data : null;
  drawGantt(plan, null, status ? status.time_s : 0);
}

// -- holons --------------------------------------------------------------------------------

function holonRow(h) {
  const tr = document.createElement("tr");
  tr.dataset.holon = h.id;
  const state = h.state || "–";
  const cells = [h.id, h.kind.replace("Holon", ""), state, h.since_s === null ? "–" : h.since_s.toFixed(1), ""];
  for (const text of cells) {
    const td = document.createElement("td");
    td.textContent = text;
    tr.append(td);
  }
  tr.children[2].className = "state state-" + state;
  if (h.kind === "OrderHolon") {
    for (const cmd of ["pause", "unpause"]) {
      const b = document.createElement("button");
      b.textContent = cmd;
      b.className = "holon-" + cmd;
      b.addEventListener("click", () => command("POST", `/holons/${encodeURIComponent(h.id)}/${cmd}`));
      tr.lastChild.append(b);
    }
  }
  return tr;
}

async function refreshHolons() {
  const res = await api("GET", "/holons");
  if (!res.ok) return;
  const rows = res.data.filter((h) => OPERATIONAL.includes(h.kind));
  rows.sort((a, b) => OPERATIONAL.indexOf(a.kind) - OPERATIONAL.indexOf(b.kind) || a.id.localeCompare(b.id));
  if (rows.length) $("holon-rows").replaceChildren(...rows.map(holonRow));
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
  refreshDisruptions();
}

async function refreshDisruptions() {
  const res = await api("GET", "/disruptions");
  if (!res.ok) return;
  const list = res.data;
  $("disruption-table").hidden = list.length === 0;
  const fmt = (x) => (x === null || x === undefined ? "–" : Number(x).toFixed(1));
  $("disruption-rows").replaceChildren(...list.map((d) => {
    const tr = document.createElement("tr");
    tr.dataset.disruption = String(d.id);
    const pred = d.predicted ? Object.entries(d.predicted).map(([k, v]) => `${k} ${fmt(v)}`).join(", ") : "–";
    const at = d.at_s === null || d.at_s === undefined ? `end of ${d.at_operation_end}` : fmt(d.at_s);
    for (const text of [d.id, d.unit, d.station || "–", at, d.strategy || `(${d.requested} asked)`, d.chosen_by,
      pred, fmt(d.handling_duration_s), d.replacement || "–", d.status]) {
      const td = document.createElement("td");
      td.textContent = String(text);
      tr.append(td);
    }
    tr.lastChild.className = "disruption-" + d.status;
    return tr;
  }));
}

// -- the live loop ------------------------------------------------------------------------

let busy = false;
async function tick() {
  if (busy) return;
  busy = true;
  try {
    const res = await api("GET", "/simulation");
    if (res.ok) {
      const s = res.data;
      $("sim-state").textContent = s.state + (s.error ? " (" + s.error + ")" : "");
      $("sim-time").textContent = s.time_s.toFixed(1);
      document.body.dataset.simulation = s.state;
      await refreshGantt(s.configured ? s : null);
      if (s.configured) await refreshHolons();
      await refreshDisruptions();
    }
  } finally {
    busy = false;
  }
}

function init() {
  if (document.body.dataset.tokenRequired === "true") {
    $("token-box").hidden = false;
    $("token").value = sessionStorage.getItem("lmas-token") || "";
    $("token").addEventListener("change", () => sessionStorage.setItem("lmas-token", $("token").value));
  }
  $("disruption-form").addEventListener("submit", injectFailure);
  api("GET", "/knowledge/summary").then((res) => { if (res.ok) showCase(res); });
  tick();
  setInterval(tick, 700);
}

init();

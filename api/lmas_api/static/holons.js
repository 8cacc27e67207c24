// The holons: a table row per operational holon (its state and the commands it enables
// updated in place by each pushed transition), and the detail of one holon: its state history, its schedule and the commands
// its current state allows (GET /holons/{id}).
import { $, api, cell, explain, fmt, say } from "./api.js";

export const OPERATIONAL = ["OrderHolon", "StationHolon", "AssemblyEquipmentHolon", "SubAssemblyHolon"];
let selected = null;
let detailTimer = null; // a detail re-read pending: one per 300 ms however many transitions
let onCommand = () => {};
// the holon controlling a thing of the floor (unit, transporter, station, sub-assembly)
export const holonOf = new Map();

export function setCommandHandler(handler) {
  onCommand = handler;
}

// holon class -> state -> the commands that state allows (GET /holons/commands, read once:
// it is the state models' guard, the same for every run)
let commandTable = null;
let lastList = null;
const COMMAND_ORDER = ["pause", "unpause", "resetup", "replan", "update_schedule", "abort"];

let tableAsked = false;

async function loadCommandTable() {
  tableAsked = true;
  const res = await api("GET", "/holons/commands");
  if (!res.ok) { tableAsked = false; return; }
  commandTable = res.data;
  if (lastList) drawHolons(lastList);
}

// the commands of a holon kind, whatever its state
function kindCommands(kind) {
  const states = (commandTable && commandTable[kind]) || {};
  const names = new Set(Object.values(states).flat());
  return COMMAND_ORDER.filter((c) => names.has(c));
}

// each command button of a row is enabled only when the holon's state allows it (the holon's
// own detail lists exactly what it accepts now)
function enableCommands(tr, state) {
  const allowed = ((commandTable && commandTable[tr.dataset.kind]) || {})[state] || [];
  for (const b of tr.querySelectorAll("button[data-command]")) {
    b.disabled = !allowed.includes(b.dataset.command);
    b.title = b.disabled ? `not in ${state}` : "";
  }
}

function holonRow(h) {
  const tr = document.createElement("tr");
  tr.dataset.holon = h.id;
  tr.dataset.kind = h.kind;
  const state = h.state || "–";
  cell(tr, h.id);
  cell(tr, h.kind.replace("Holon", ""));
  cell(tr, state, "state state-" + state);
  cell(tr, h.since_s === null ? "–" : h.since_s.toFixed(1), "since");
  const actions = cell(tr, "");
  for (const cmd of kindCommands(h.kind)) {
    const b = document.createElement("button");
    b.textContent = cmd;
    b.className = "holon-" + cmd;
    b.dataset.command = cmd;
    b.addEventListener("click", (e) => {
      e.stopPropagation();
      onCommand("POST", `/holons/${encodeURIComponent(h.id)}/${cmd}`);
    });
    actions.append(b);
  }
  enableCommands(tr, state);
  tr.addEventListener("click", () => showHolon(h.id));
  return tr;
}

export function drawHolons(list) {
  lastList = list;
  if (commandTable === null && !tableAsked) loadCommandTable();
  const rows = list.filter((h) => OPERATIONAL.includes(h.kind));
  rows.sort((a, b) => OPERATIONAL.indexOf(a.kind) - OPERATIONAL.indexOf(b.kind) || a.id.localeCompare(b.id));
  holonOf.clear();
  for (const h of list) if (h.controls) holonOf.set(decodeURIComponent(h.controls.split("/").pop()), h.id);
  if (rows.length) $("holon-rows").replaceChildren(...rows.map(holonRow));
}

// A pushed transition: the holon's row shows its new state at once, without a reload.
export function applyTransition(e) {
  const tr = document.querySelector(`tr[data-holon="${CSS.escape(e.holon)}"]`);
  if (!tr) return false;
  const state = tr.children[2];
  state.textContent = e.to;
  state.className = "state state-" + e.to;
  enableCommands(tr, e.to);
  tr.children[3].textContent = e.time_s.toFixed(1);
  if (selected === e.holon && detailTimer === null) {
    detailTimer = setTimeout(() => { detailTimer = null; refreshDetail(); }, 300);
  }
  return true;
}

export async function showHolon(id) {
  selected = id;
  await refreshDetail();
}

export async function refreshDetail() {
  if (!selected) return;
  const box = $("holon-detail");
  const res = await api("GET", "/holons/" + encodeURIComponent(selected));
  box.hidden = false;
  if (!res.ok) return explain($("detail-title"), res);
  const h = res.data;
  box.dataset.holon = h.id;
  say($("detail-title"), `${h.id} · ${h.kind.replace("Holon", "")} · ${h.state || "–"}` +
    (h.since_s === null || h.since_s === undefined ? "" : ` since ${h.since_s.toFixed(1)} s`));
  const buttons = (h.commands || []).map((c) => {
    const b = document.createElement("button");
    b.textContent = c.name;
    b.dataset.command = c.name;
    b.addEventListener("click", () => onCommand(c.method, c.path));
    return b;
  });
  $("detail-commands").replaceChildren(...(buttons.length ? buttons : [document.createTextNode("no commands in this state")]));
  $("detail-history").replaceChildren(...(h.history || []).map((e) => {
    const tr = document.createElement("tr");
    for (const text of [fmt(e.time_s), e.from || "–", e.to, e.cause || ""]) cell(tr, text);
    return tr;
  }));
  $("detail-schedule").replaceChildren(...(h.schedule || []).map((a) => {
    const tr = document.createElement("tr");
    for (const text of [a.kind, a.id || "–", a.station || "–", fmt(a.start_s), fmt(a.end_s)]) cell(tr, text);
    return tr;
  }));
}

export function closeDetail() {
  selected = null;
  $("holon-detail").hidden = true;
}

// The orders panel: each order's assemblies, progress (operations done / all), planned and
// projected completion, and lateness against its latest finish (GET /orders).
import { $, cell, fmt } from "./api.js";

function progressBar(p) {
  const td = document.createElement("td");
  const bar = document.createElement("div");
  bar.className = "progress";
  const fill = document.createElement("div");
  const frac = p && p.operations ? p.operations_done / p.operations : 0;
  fill.style.width = (100 * frac).toFixed(0) + "%";
  bar.append(fill);
  const label = document.createElement("span");
  label.textContent = p && p.operations ? `${p.operations_done}/${p.operations}` : "–";
  td.append(bar, label);
  return td;
}

function lateness(p) {
  if (!p || p.lateness_s === null || p.lateness_s === undefined) return ["–", ""];
  if (p.lateness_s > 0) return [`${fmt(p.lateness_s)} late`, "late"];
  return [`${fmt(-p.lateness_s)} early`, "on-time"];
}

export function drawOrders(orders) {
  const rows = orders.map((o) => {
    const p = o.progress;
    const tr = document.createElement("tr");
    tr.dataset.order = o.id;
    cell(tr, o.id);
    cell(tr, o.status, "state state-" + o.status);
    cell(tr, o.assemblies.join(", "));
    tr.append(progressBar(p));
    cell(tr, fmt(p && p.planned_completion_s));
    cell(tr, fmt(p && p.projected_completion_s), "projected");
    cell(tr, fmt(p && p.latest_finish_s));
    const [text, cls] = lateness(p);
    cell(tr, text, "lateness " + cls);
    return tr;
  });
  $("order-rows").replaceChildren(...rows);
  $("orders-table").hidden = rows.length === 0;
}

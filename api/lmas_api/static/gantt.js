// The Gantt chart of the plan in force and of what has executed, as SVG: a row per station
// and one for transports; the red line is the simulated now.
import { $, niceStep, svgEl } from "./api.js";

export function drawGantt(schedule, executed, now) {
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
  const svg = svgEl("svg", { width, height: top + rows * rowH + 24, id: "gantt-svg",
    role: "img", "aria-label": "Gantt chart of plan and execution" });
  const rowOf = (station) => stations.indexOf(station);
  stations.forEach((s, i) => {
    svg.append(svgEl("text", { x: 4, y: top + i * rowH + 17, class: "label" }, s));
    svg.append(svgEl("line", { x1: left, x2: width, y1: top + (i + 1) * rowH, y2: top + (i + 1) * rowH, class: "grid" }));
  });
  svg.append(svgEl("text", { x: 4, y: top + stations.length * rowH + 17, class: "label" }, "transport"));
  for (const s of schedule.stations) {
    const i = rowOf(s.id);
    svg.append(svgEl("rect", { x: x(s.setup_start_s), y: top + i * rowH + 2, width: Math.max(1, x(s.ready_s) - x(s.setup_start_s)), height: rowH - 4, class: "setup" }));
  }
  for (const o of schedule.operations) {
    const i = rowOf(o.station);
    const r = svgEl("rect", { x: x(o.start_s), y: top + i * rowH + 3, width: Math.max(1, x(o.end_s) - x(o.start_s)), height: (rowH - 6) / 2, class: "plan", "data-op": o.id });
    r.append(svgEl("title", {}, `${o.id} planned ${o.start_s.toFixed(1)}–${o.end_s.toFixed(1)} s`));
    svg.append(r);
  }
  for (const t of schedule.transports) {
    svg.append(svgEl("rect", { x: x(t.start_s), y: top + stations.length * rowH + 3, width: Math.max(1, x(t.end_s) - x(t.start_s)), height: (rowH - 6) / 2, class: "plan transport" }));
  }
  if (executed) {
    for (const o of executed.operations) {
      const i = rowOf(o.station);
      const r = svgEl("rect", { x: x(o.start_s), y: top + i * rowH + 3 + (rowH - 6) / 2, width: Math.max(1, x(o.end_s) - x(o.start_s)), height: (rowH - 6) / 2, class: "exec", "data-op": o.id });
      r.append(svgEl("title", {}, `${o.id} executed ${o.start_s.toFixed(1)}–${o.end_s.toFixed(1)} s`));
      svg.append(r);
    }
  }
  const axisY = top + rows * rowH;
  const step = niceStep(horizon / 8);
  for (let t = 0; t <= horizon; t += step) {
    svg.append(svgEl("line", { x1: x(t), x2: x(t), y1: top, y2: axisY, class: "tick" }));
    svg.append(svgEl("text", { x: x(t) - 10, y: axisY + 16, class: "axis" }, String(Math.round(t))));
  }
  if (now) svg.append(svgEl("line", { x1: x(now), x2: x(now), y1: top - 6, y2: axisY, class: "now", id: "gantt-now" }));
  box.replaceChildren(svg);
  scale = x;
}

let scale = null;

// Moves the now line to simulated time t between two redraws (called every frame).
export function moveNow(t) {
  const line = $("gantt-now");
  if (!line || !scale || !(t > 0)) return;
  const x = scale(t).toFixed(1);
  line.setAttribute("x1", x);
  line.setAttribute("x2", x);
}

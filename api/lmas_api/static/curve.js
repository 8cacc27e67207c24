// The planning curve of the job whose plan is in force (GET /planning/history): the
// incumbent's makespan and the lower bound over the planner's wall time (thesis R30–R32).
import { $, niceStep, svgEl } from "./api.js";

export function drawCurve(history) {
  const box = $("curve");
  const points = (history && history.curve) || [];
  const inc = points.filter((p) => p.incumbent_s !== null && p.incumbent_s !== undefined);
  if (!inc.length) {
    box.innerHTML = '<p class="status">No planning curve yet.</p>';
    return;
  }
  const width = Math.max(320, box.clientWidth - 10), height = 170, left = 64, top = 10, bottom = 26;
  const values = inc.map((p) => p.incumbent_s)
    .concat(points.filter((p) => p.bound_s !== null && p.bound_s !== undefined).map((p) => p.bound_s));
  const lo = Math.min(...values), hi = Math.max(...values);
  const pad = Math.max(1, (hi - lo) * 0.08);
  const tmax = Math.max(...points.map((p) => p.elapsed_s), 0.001);
  const x = (t) => left + (t / tmax) * (width - left - 10);
  const y = (v) => top + (1 - (v - lo + pad) / (hi - lo + 2 * pad)) * (height - top - bottom);
  const svg = svgEl("svg", { width, height, id: "curve-svg", role: "img",
    "aria-label": "incumbent and bound over planning time" });
  const line = (key, cls) => {
    const pts = points.filter((p) => p[key] !== null && p[key] !== undefined);
    if (!pts.length) return;
    // a step line: a value holds until the next report
    let d = `M${x(pts[0].elapsed_s).toFixed(1)},${y(pts[0][key]).toFixed(1)}`;
    for (const p of pts.slice(1)) d += `H${x(p.elapsed_s).toFixed(1)}V${y(p[key]).toFixed(1)}`;
    d += `H${x(tmax).toFixed(1)}`;
    svg.append(svgEl("path", { d, class: cls }));
  };
  line("incumbent_s", "incumbent");
  line("bound_s", "bound");
  const step = niceStep(tmax / 6);
  for (let t = 0; t <= tmax + 1e-9; t += step) {
    svg.append(svgEl("text", { x: x(t) - 6, y: height - 8, class: "axis" }, String(+t.toFixed(2))));
  }
  svg.append(svgEl("text", { x: 2, y: y(hi) + 4, class: "axis" }, String(Math.round(hi))));
  svg.append(svgEl("text", { x: 2, y: y(lo) + 4, class: "axis" }, String(Math.round(lo))));
  svg.append(svgEl("text", { x: width - 60, y: height - 8, class: "axis" }, "wall s"));
  box.replaceChildren(svg);
}

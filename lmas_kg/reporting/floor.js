/* The shop-floor map: draws the floor model (docs/execution.md, "The floor map"; served by
   GET /floor and inlined in lmas run's floor.html) into one SVG. Plain browser JavaScript,
   no library, no build step.

   FloorMap.create(container, model) -> map   builds the SVG once (svg#floor-svg)
   map.setModel(model)                         a new model, the same SVG
   map.draw(t)                                 the floor at simulated time t (cheap: call it
                                               every animation frame)
   map.onSelect = (id, kind) => ...            called on a click on a station ("station"), a
                                               unit ("unit"), a transporter ("transporter")
                                               or a sub-assembly ("assembly")
   FloorMap.positionAt(moves, startCell, t)    where a mover is: the definition of
                                               lmas_kg/reporting/floor.py's position_at

   A cell [x, y] (the input files' [row, col]) is drawn x across, y down. */
(function () {
  "use strict";

  const SVG_NS = "http://www.w3.org/2000/svg"; // a namespace name, never fetched
  const SIZE_PX = 760; // the drawing's width in pixels, about (36 to 110 per cell)
  const LEGEND_W = 3.6; // cells
  const STYLE = `
#floor-svg { font: 0.2px sans-serif; max-width: 100%; height: auto; background: #fff; }
#floor-svg .cell { stroke: #d0d0d0; stroke-width: 0.02; }
#floor-svg .cell.allowed { fill: #fafafa; }
#floor-svg .cell.blocked { fill: #e4e4e4; }
#floor-svg .cell.resource, #floor-svg .legend-resource { fill: #e3dcf2; }
#floor-svg .legend-blocked { fill: #e4e4e4; }
#floor-svg .axis { fill: #888; font-size: 0.18px; }
#floor-svg .station rect { stroke: #555; stroke-width: 0.03; }
#floor-svg .station text { fill: #222; font-size: 0.17px; pointer-events: none; }
#floor-svg .swatch { stroke: #555; stroke-width: 0.02; }
#floor-svg .setup > rect, #floor-svg .swatch.setup { fill: #f6e3a1; }
#floor-svg .working > rect, #floor-svg .swatch.working { fill: #a8d5a2; }
#floor-svg .idle > rect, #floor-svg .swatch.idle { fill: #cfe0ea; }
#floor-svg .failed > rect, #floor-svg .swatch.failed-station { fill: #f2b8b5; stroke: #c0392b; }
#floor-svg .mover, #floor-svg .swatch.dot { stroke: #222; stroke-width: 0.015; }
#floor-svg .k-robot { fill: #4e79a7; }
#floor-svg .k-fixture { fill: #9c755f; }
#floor-svg .k-agv { fill: #76b7b2; }
#floor-svg .k-tool { fill: #b07aa1; }
#floor-svg .k-metrology { fill: #59a14f; }
#floor-svg .k-transporter { fill: #f28e2b; stroke-width: 0.03; }
#floor-svg .mover.failed, #floor-svg .swatch.failed-unit { fill: #e15759; stroke: #8b0000; stroke-width: 0.03; }
#floor-svg .assembly, #floor-svg .swatch.assembly-mark { fill: #edc948; stroke: #222; stroke-width: 0.02; }
#floor-svg .legend text { fill: #333; font-size: 0.2px; }
#floor-svg .selected { stroke: #000; stroke-width: 0.05; }
#floor-tip { position: absolute; display: none; pointer-events: none; z-index: 10;
  background: rgba(255,255,255,.96); border: 1px solid #999; border-radius: 3px;
  padding: 4px 6px; font: 12px sans-serif; white-space: pre; box-shadow: 0 1px 3px #0003; }`;

  // -- the one definition of a position (floor.py: position_at, along_l_path) ---------

  function lastAtOrBefore(starts, t) {
    let lo = 0;
    let hi = starts.length;
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (starts[mid] <= t) lo = mid + 1;
      else hi = mid;
    }
    return lo - 1;
  }

  function sign(v) {
    return v > 0 ? 1 : v < 0 ? -1 : 0;
  }

  function alongLPath(a, b, fraction) {
    const dx = b[0] - a[0];
    const dy = b[1] - a[1];
    const length = Math.abs(dx) + Math.abs(dy);
    if (length === 0) return [a[0], a[1]];
    const d = Math.max(0, Math.min(1, fraction)) * length;
    if (d <= Math.abs(dx)) return [a[0] + sign(dx) * d, a[1]];
    return [b[0], a[1] + sign(dy) * (d - Math.abs(dx))];
  }

  function positionIndexed(moves, starts, startCell, t) {
    const i = lastAtOrBefore(starts, t);
    if (i < 0) return [startCell[0], startCell[1]];
    const m = moves[i];
    if (m.halted_s !== undefined && m.halted_s !== null) t = Math.min(t, m.halted_s);
    if (t >= m.end_s || m.end_s <= m.start_s) return [m.to_cell[0], m.to_cell[1]];
    return alongLPath(m.from_cell, m.to_cell, (t - m.start_s) / (m.end_s - m.start_s));
  }

  function positionAt(moves, startCell, t) {
    return positionIndexed(moves, moves.map((m) => m.start_s), startCell, t);
  }

  // -- small helpers -------------------------------------------------------------------

  function el(name, attrs, text) {
    const node = document.createElementNS(SVG_NS, name);
    for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
    if (text !== undefined) node.textContent = text;
    return node;
  }

  function setAttr(node, name, value) {
    const v = String(value);
    if (node.getAttribute(name) !== v) node.setAttribute(name, v);
  }

  function fmt(s) {
    return s === null || s === undefined ? "-" : Number(s).toFixed(1) + " s";
  }

  function offsets(n, radius) {
    // a fixed spot per mover inside its cell, so that movers on one cell do not hide each other
    const out = [];
    for (let i = 0; i < n; i++) {
      const r = radius * Math.sqrt((i + 0.5) / Math.max(1, n));
      const a = i * 2.399963229728653;
      out.push([r * Math.cos(a), r * Math.sin(a)]);
    }
    return out;
  }

  // -- the map -------------------------------------------------------------------------

  class Floor {
    constructor(container, model) {
      this.container = container;
      this.onSelect = null;
      this.t = 0;
      this.tipFor = null; // [kind, id] of the item the tooltip describes
      this.selected = null;
      if (getComputedStyle(container).position === "static") container.style.position = "relative";
      this.svg = el("svg", { id: "floor-svg", xmlns: SVG_NS });
      this.svg.append(el("style", {}, STYLE));
      this.gridLayer = el("g", { class: "grid" });
      this.stationLayer = el("g", { class: "stations" });
      this.moverLayer = el("g", { class: "movers" });
      this.assemblyLayer = el("g", { class: "assemblies" });
      this.legend = el("g", { id: "floor-legend", class: "legend" });
      this.svg.append(this.gridLayer, this.stationLayer, this.moverLayer, this.assemblyLayer,
        this.legend);
      this.tip = document.createElement("div");
      this.tip.id = "floor-tip";
      container.append(this.svg, this.tip);
      this.stationEls = new Map();
      this.moverEls = new Map();
      this.assemblyEls = new Map();
      this.gridKey = null;
      this.listen();
      this.setModel(model);
    }

    // -- building (once per model; never per frame) ------------------------------------

    setModel(model) {
      this.model = model;
      const g = model.grid;
      const key = JSON.stringify([g.width, g.height, g.cells]);
      if (key !== this.gridKey) this.buildGrid(g, key);
      this.indexStations(model.stations || []);
      this.indexMovers(model.movers || [], model.failures || []);
      this.indexAssemblies(model.assemblies || []);
      this.draw(this.t);
    }

    buildGrid(g, key) {
      this.gridKey = key;
      this.gridLayer.replaceChildren();
      for (const c of g.cells) {
        const [x, y] = c.cell;
        this.gridLayer.append(el("rect", {
          class: "cell " + c.kind, "data-cell": x + "," + y, x, y, width: 1, height: 1,
        }));
      }
      for (const [x, y] of g.resource_area || []) {
        const r = this.gridLayer.querySelector(`rect[data-cell="${x},${y}"]`);
        if (r) r.classList.add("resource");
      }
      for (let x = 0; x < g.width; x++)
        this.gridLayer.append(el("text", { class: "axis", x: x + 0.5, y: -0.08, "text-anchor": "middle" }, x));
      for (let y = 0; y < g.height; y++)
        this.gridLayer.append(el("text", { class: "axis", x: -0.08, y: y + 0.56, "text-anchor": "end" }, y));
      this.buildLegend(g.width);
      const h = Math.max(g.height, 6.0);
      const w = g.width + LEGEND_W + 0.4;
      this.svg.setAttribute("viewBox", `-0.4 -0.4 ${w} ${h + 0.4}`);
      const px = Math.max(36, Math.min(110, SIZE_PX / w));
      this.svg.setAttribute("width", Math.round(w * px));
      this.svg.setAttribute("height", Math.round((h + 0.4) * px));
    }

    buildLegend(width) {
      this.legend.replaceChildren();
      const x = width + 0.35;
      const rows = [
        ["box", "setup", "station: setting up"],
        ["box", "working", "station: working"],
        ["box", "idle", "station: idle"],
        ["box", "failed-station", "station: a unit failed"],
        ["dot", "k-robot", "robot"],
        ["dot", "k-fixture", "fixture"],
        ["dot", "k-agv", "AGV"],
        ["dot", "k-tool", "tool"],
        ["dot", "k-metrology", "metrology"],
        ["dot", "k-transporter", "transporter"],
        ["dot", "failed-unit", "failed unit"],
        ["small", "assembly-mark", "sub-assembly"],
        ["box", "legend-resource", "resource area"],
        ["box", "legend-blocked", "no station here"],
      ];
      rows.forEach(([what, cls, label], i) => {
        const y = 0.2 + i * 0.4;
        let mark;
        if (what === "dot") {
          mark = el("circle", { class: "swatch dot " + cls, cx: x + 0.14, cy: y, r: 0.1 });
        } else if (what === "small") {
          mark = el("rect", { class: "swatch " + cls, x: x + 0.06, y: y - 0.08, width: 0.16, height: 0.16 });
        } else {
          mark = el("rect", { class: "swatch " + cls, x, y: y - 0.14, width: 0.28, height: 0.28 });
        }
        this.legend.append(mark, el("text", { x: x + 0.4, y: y + 0.07 }, label));
      });
    }

    indexStations(stations) {
      const keep = new Map();
      this.stations = stations.map((s) => {
        let node = this.stationEls.get(s.id);
        if (!node) {
          node = el("g", { class: "station", "data-station": s.id });
          node.append(el("rect", { width: 0.88, height: 0.88 }), el("text", {}));
        }
        keep.set(s.id, node);
        const [x, y] = s.cell;
        const [rect, label] = node.children;
        setAttr(rect, "x", x + 0.06);
        setAttr(rect, "y", y + 0.06);
        setAttr(label, "x", x + 0.1);
        setAttr(label, "y", y + 0.26);
        label.textContent = s.id;
        const ops = (s.operations || []).slice().sort((a, b) => a.start_s - b.start_s);
        return { s, node, ops, opStarts: ops.map((o) => o.start_s), phase: "" };
      });
      for (const [id, node] of this.stationEls) if (!keep.has(id)) node.remove();
      this.stationEls = keep;
      this.stationById = new Map(this.stations.map((x) => [x.s.id, x]));
    }

    indexMovers(movers, failures) {
      this.failedAt = new Map();
      for (const f of failures) {
        const prev = this.failedAt.get(f.unit);
        if (prev === undefined || f.at_s < prev) this.failedAt.set(f.unit, f.at_s);
      }
      const spots = offsets(movers.length, 0.34);
      const radius = Math.max(0.05, Math.min(0.11, 0.6 / Math.sqrt(Math.max(1, movers.length))));
      const keep = new Map();
      this.movers = movers.map((m, i) => {
        let node = this.moverEls.get(m.id);
        if (!node) {
          node = el("circle", { "data-mover": m.id });
          this.moverLayer.append(node);
        }
        keep.set(m.id, node);
        node.setAttribute("data-kind", m.kind);
        node.setAttribute("r", m.kind === "transporter" ? radius * 1.3 : radius);
        const moves = (m.moves || []).slice().sort((a, b) => a.start_s - b.start_s);
        const failed = this.failedAt.has(m.id) ? this.failedAt.get(m.id) : null;
        return {
          m, node, moves, starts: moves.map((x) => x.start_s), spot: spots[i], failed,
          base: "mover k-" + (m.equipment_kind || m.kind), cls: "", x: null, y: null,
        };
      });
      for (const [id, node] of this.moverEls) if (!keep.has(id)) node.remove();
      this.moverEls = keep;
      this.moverById = new Map(this.movers.map((x) => [x.m.id, x]));
    }

    indexAssemblies(assemblies) {
      const spots = offsets(assemblies.length, 0.2);
      const keep = new Map();
      this.assemblies = assemblies.map((a, i) => {
        let node = this.assemblyEls.get(a.id);
        if (!node) node = el("rect", { class: "assembly", "data-assembly": a.id, width: 0.16, height: 0.16 });
        keep.set(a.id, node);
        const moves = (a.moves || []).slice().sort((p, q) => p.start_s - q.start_s);
        return { a, node, moves, starts: moves.map((x) => x.start_s), spot: spots[i] };
      });
      for (const [id, node] of this.assemblyEls) if (!keep.has(id)) node.remove();
      this.assemblyEls = keep;
      this.assemblyById = new Map(this.assemblies.map((x) => [x.a.id, x]));
    }

    // -- drawing (every frame: attributes only) ----------------------------------------

    draw(t) {
      this.t = t;
      for (const st of this.stations) this.drawStation(st, t);
      for (const mv of this.movers) this.drawMover(mv, t);
      for (const as of this.assemblies) this.drawAssembly(as, t);
      if (this.tipFor) this.tip.textContent = this.describe(this.tipFor[0], this.tipFor[1]);
    }

    drawStation(st, t) {
      const s = st.s;
      const present = s.setup_start_s <= t && t < s.dissolve_s;
      if (!present) {
        if (st.node.parentNode) st.node.remove();
        return;
      }
      if (!st.node.parentNode) this.stationLayer.append(st.node);
      const phase = this.stationPhase(st, t)[0];
      if (phase !== st.phase) {
        st.phase = phase;
        st.node.setAttribute("class", "station " + phase);
      }
    }

    stationPhase(st, t) {
      // [phase, since, what]
      const s = st.s;
      if (t < s.ready_s) return ["setup", s.setup_start_s, null];
      const i = lastAtOrBefore(st.opStarts, t);
      if (i >= 0 && t < st.ops[i].end_s) return ["working", st.ops[i].start_s, st.ops[i]];
      if (s.failed_s !== null && s.failed_s !== undefined && t >= s.failed_s) return ["failed", s.failed_s, null];
      return ["idle", i >= 0 ? Math.max(st.ops[i].end_s, s.ready_s) : s.ready_s, null];
    }

    drawMover(mv, t) {
      const [x, y] = positionIndexed(mv.moves, mv.starts, mv.m.start_cell, t);
      if (x !== mv.x || y !== mv.y) {
        mv.x = x;
        mv.y = y;
        mv.node.setAttribute("data-x", x);
        mv.node.setAttribute("data-y", y);
        mv.node.setAttribute("cx", x + 0.5 + mv.spot[0]);
        mv.node.setAttribute("cy", y + 0.5 + mv.spot[1]);
      }
      const failed = mv.failed !== null && t >= mv.failed;
      const cls = mv.base + (failed ? " failed" : "") + (this.isSelected("mover", mv.m.id) ? " selected" : "");
      if (cls !== mv.cls) {
        mv.cls = cls;
        mv.node.setAttribute("class", cls);
      }
    }

    currentMove(moves, starts, t) {
      const i = lastAtOrBefore(starts, t);
      if (i < 0) return [null, null];
      const m = moves[i];
      const halted = m.halted_s !== undefined && m.halted_s !== null && t >= m.halted_s;
      return [t < m.end_s && !halted ? m : null, m];
    }

    drawAssembly(as, t) {
      const a = as.a;
      const visible = a.appear_s <= t && (a.done_s === null || a.done_s === undefined || t < a.done_s);
      if (!visible) {
        if (as.node.parentNode) as.node.remove();
        return;
      }
      if (!as.node.parentNode) this.assemblyLayer.append(as.node);
      const [x, y] = positionIndexed(as.moves, as.starts, a.start_cell, t);
      const [moving] = this.currentMove(as.moves, as.starts, t);
      const carrier = moving && moving.by ? this.moverById.get(moving.by) : null;
      const spot = carrier ? carrier.spot : as.spot;
      setAttr(as.node, "data-x", x);
      setAttr(as.node, "data-y", y);
      setAttr(as.node, "x", x + 0.5 + spot[0] - 0.08);
      setAttr(as.node, "y", y + 0.5 + spot[1] - 0.08);
    }

    // -- what a tooltip says -----------------------------------------------------------

    describe(kind, id) {
      const t = this.t;
      if (kind === "station") {
        const st = this.stationById.get(id);
        if (!st) return id;
        const [phase, since, op] = this.stationPhase(st, t);
        const s = st.s;
        const lines = [`${s.id} · station (${s.station_type}) at [${s.cell}]`,
          `${phase}${op ? " " + op.id : ""} since ${fmt(since)}`,
          `units: ${s.equipment.join(", ") || "-"}`];
        if (s.failed_units && s.failed_units.length) lines.push(`failed: ${s.failed_units.join(", ")}`);
        if (s.re_formed_from) lines.push(`re-formed from ${s.re_formed_from}`);
        return lines.join("\n");
      }
      if (kind === "assembly") {
        const as = this.assemblyById.get(id);
        if (!as) return id;
        return `${id} · sub-assembly (${as.a.assembly_type || ""}, ${as.a.order})\n` +
          this.assemblyState(as, t);
      }
      const mv = this.moverById.get(id);
      if (!mv) return id;
      const m = mv.m;
      return `${m.id} · ${m.kind} (${m.equipment_type})\n${this.moverState(mv, t)}\n` +
        `at [${mv.x.toFixed(2)}, ${mv.y.toFixed(2)}]`;
    }

    moverState(mv, t) {
      if (mv.failed !== null && t >= mv.failed) return `failed since ${fmt(mv.failed)}`;
      const [moving, last] = this.currentMove(mv.moves, mv.starts, t);
      if (moving) {
        const what = moving.carrying ? `carrying ${moving.carrying}` :
          moving.station ? `to ${moving.station}` : "empty, to a pick-up";
        return `moving (${what}) since ${fmt(moving.start_s)}`;
      }
      if (last && last.station) {
        const st = this.stationById.get(last.station);
        if (st && t < st.s.dissolve_s) return `at station ${last.station} since ${fmt(last.end_s)}`;
        if (st) return `idle since ${fmt(Math.max(st.s.dissolve_s, last.end_s))}`;
      }
      return `idle since ${fmt(last ? last.end_s : 0)}`;
    }

    assemblyState(as, t) {
      const [moving, last] = this.currentMove(as.moves, as.starts, t);
      if (moving) return `carried by ${moving.by} since ${fmt(moving.start_s)}`;
      const ops = as.a.operations || [];
      const op = ops.find((o) => o.start_s <= t && t < o.end_s);
      if (op) return `in ${op.id} at ${op.station} since ${fmt(op.start_s)}`;
      const ended = ops.filter((o) => o.end_s <= t).map((o) => o.end_s);
      const since = Math.max(as.a.appear_s, last ? last.end_s : 0, ...ended);
      return `waiting since ${fmt(since)}`;
    }

    // -- hover and click ---------------------------------------------------------------

    isSelected(kind, id) {
      return this.selected !== null && this.selected[0] === kind && this.selected[1] === id;
    }

    itemOf(target) {
      const node = target.closest ? target.closest("[data-mover],[data-station],[data-assembly]") : null;
      if (!node) return null;
      if (node.hasAttribute("data-mover")) return ["mover", node.getAttribute("data-mover"), node.getAttribute("data-kind")];
      if (node.hasAttribute("data-station")) return ["station", node.getAttribute("data-station"), "station"];
      return ["assembly", node.getAttribute("data-assembly"), "assembly"];
    }

    showTip(item, event) {
      this.tipFor = item;
      this.tip.textContent = this.describe(item[0], item[1]);
      this.tip.style.display = "block";
      const box = this.container.getBoundingClientRect();
      this.tip.style.left = event.clientX - box.left + 14 + "px";
      this.tip.style.top = event.clientY - box.top + 14 + "px";
    }

    listen() {
      this.svg.addEventListener("mouseover", (e) => {
        const item = this.itemOf(e.target);
        if (item) this.showTip(item, e);
      });
      this.svg.addEventListener("mousemove", (e) => {
        const item = this.itemOf(e.target);
        if (item) this.showTip(item, e);
      });
      this.svg.addEventListener("mouseout", (e) => {
        if (!this.itemOf(e.relatedTarget || this.svg)) {
          this.tipFor = null;
          this.tip.style.display = "none";
        }
      });
      this.svg.addEventListener("click", (e) => {
        const item = this.itemOf(e.target);
        if (!item) return;
        this.showTip(item, e);
        this.selected = [item[0], item[1]];
        this.draw(this.t);
        if (typeof this.onSelect === "function") this.onSelect(item[1], item[2]);
      });
    }
  }

  window.FloorMap = {
    create(container, model) {
      return new Floor(container, model);
    },
    positionAt,
  };
})();

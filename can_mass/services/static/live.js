// The live view of can-mass (can_mass/services/web.py serves it; no build step, no CDN).
//
// Why hand-written SVG and no chart library: the page draws a handful of lines with a band
// and a status strip, which is a few dozen lines of SVG; a vendored library would be ten
// times this file and still need the same data plumbing. Every SVG node is made once and
// only its attributes change on an update, so the DOM does not grow however long the page
// runs; each series keeps at most the last window of sample time (tests/browser measure
// both, and the cost of an update, window.canMassStats). Measured in headless Chromium on
// the project's 2-core machine at load 10: an update redraws the page in 3-4 ms with
// 5 x 101 points kept, 10-60 ms with 5 x 1400-1700 (the demo at 150-170 s); 649 elements.
//
// Data-driven: the server's "init" event names every message of the DBC it decodes, with
// each signal's unit and decimals and which signals carry a 1-sigma. Corner and vehicle
// cards are laid out here; any other message (a centre of gravity, axle loads) is shown
// as a table, with a chart for each banded signal, as soon as it is published.
"use strict";
(() => {
  const SVGNS = "http://www.w3.org/2000/svg";
  const L = 52, R = 10, T = 8, B = 34, STRIP = 7;
  const MAX_DRAWN = 400;     // points per path: about one per 1.5 px of a chart
  const BUCKETS = 80;        // rectangles of a status strip
  const CORNER_TITLES = {FL: "front left", FR: "front right", RL: "rear left", RR: "rear right"};
  const CG = /cg|gravity/i, AXLE = /axle/i;
  const $ = (id) => document.getElementById(id);
  const stats = window.canMassStats = {updates: 0, renderMs: 0, renderMsMax: 0, points: 0, series: 0};

  let schema = {}, colours = {}, windowS = 300, nowS = 0, notFaults = new Set(), drawn = new Set();
  const series = new Map();  // "Message.Signal" -> {t: [], v: [], s: [], st: []}
  const latest = new Map();  // message key -> values
  const charts = [];         // {chart, key} drawn on every update
  const tables = new Map();  // generic message cards, by key
  let built = false;

  function el(tag, attrs, parent, ns) {
    const e = ns ? document.createElementNS(SVGNS, tag) : document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
    if (parent) parent.appendChild(e);
    return e;
  }

  function fmt(message, signal, v) {
    if (v === null || v === undefined) return "n/a";
    if (typeof v === "string") return v;
    const spec = schema[message] && schema[message].signals[signal];
    return spec ? v.toFixed(spec.decimals) : String(v);
  }
  const unitOf = (m, s) => (schema[m] && schema[m].signals[s] && schema[m].signals[s].unit) || "";

  function setBadge(badge, status) {
    badge.textContent = status || "-";
    badge.dataset.status = status || "";
    badge.style.background = colours[status] || "#9aa5b1";
  }

  // ------------------------------------------------------------------ a chart
  // W x H: about the size in px the chart is shown at, so that its text reads at its size.
  let clips = 0;
  function makeChart(parent, label, W = 600, H = 170) {
    const svg = el("svg", {viewBox: `0 0 ${W} ${H}`, role: "img", "aria-label": label},
                   parent, true);
    const c = {svg, W, H, grid: [], ylab: [], xlab: [], strip: []};
    const clip = `clip${clips++}`;
    el("rect", {x: L, y: T, width: W - L - R, height: H - T - B},
       el("clipPath", {id: clip}, svg, true), true);
    for (let i = 0; i < 5; i++) {
      c.grid.push(el("line", {class: "grid", x1: L, x2: W - R}, svg, true));
      c.ylab.push(el("text", {class: "axis", x: L - 6, "text-anchor": "end", dy: "3"}, svg, true));
    }
    for (let i = 0; i < 4; i++) {
      c.xlab.push(el("text", {class: "axis", y: H - 4, "text-anchor": "middle"}, svg, true));
    }
    c.band = el("path", {class: "bandfill", "clip-path": `url(#${clip})`}, svg, true);
    c.line = el("path", {class: "line"}, svg, true);
    const sy = H - B + 4;
    for (let i = 0; i < BUCKETS; i++) {
      c.strip.push(el("rect", {y: sy, height: STRIP, fill: "none"}, svg, true));
    }
    c.empty = el("text", {class: "axis", x: W / 2, y: H / 2, "text-anchor": "middle"}, svg, true);
    c.empty.textContent = "no data yet";
    return c;
  }

  // A value without a status (a message with no EstStatus) is drawn as it is.
  const isEstimate = (status) => status === null || drawn.has(status);

  function niceStep(span) {
    const raw = span / 4, mag = Math.pow(10, Math.floor(Math.log10(raw)));
    const f = raw / mag;
    return (f < 1.5 ? 1 : f < 3 ? 2 : f < 7 ? 5 : 10) * mag;
  }

  function drawChart(c, ser) {
    const W = c.W, H = c.H, n = ser ? ser.t.length : 0;
    c.empty.style.display = n ? "none" : "";
    if (!n) return;
    const t1 = Math.max(ser.t[n - 1], nowS), t0 = Math.max(ser.t[0], t1 - windowS);
    const span = Math.max(t1 - t0, 10);
    // The axis spans the values, not the band: the first estimates' band spans the whole
    // prior and would flatten the convergence; the band is clipped to the plot.
    let lo = Infinity, hi = -Infinity;
    for (let i = 0; i < n; i++) {
      const v = ser.v[i];
      if (v === null || ser.t[i] < t0 || !isEstimate(ser.st[i])) continue;
      if (v < lo) lo = v;
      if (v > hi) hi = v;
    }
    if (lo === Infinity) { lo = 0; hi = 1; }
    const minSpan = Math.max(1, Math.abs(hi) * 0.02);
    if (hi - lo < minSpan) { const m = (hi + lo) / 2; lo = m - minSpan / 2; hi = m + minSpan / 2; }
    const pad = (hi - lo) * 0.12; lo -= pad; hi += pad;
    const x = (t) => L + (t - t0) / span * (W - L - R);
    const y = (v) => T + (hi - v) / (hi - lo) * (H - T - B);
    const step = niceStep(hi - lo), first = Math.ceil(lo / step) * step;
    const digits = step < 1 ? Math.ceil(-Math.log10(step)) : 0;
    c.grid.forEach((g, i) => {
      const v = first + i * step, show = v <= hi;
      g.style.display = c.ylab[i].style.display = show ? "" : "none";
      if (!show) return;
      g.setAttribute("y1", y(v)); g.setAttribute("y2", y(v));
      c.ylab[i].setAttribute("y", y(v)); c.ylab[i].textContent = v.toFixed(digits);
    });
    const xs = niceStep(span * 4 / 3);
    const x0 = Math.ceil(t0 / xs) * xs;
    c.xlab.forEach((lab, i) => {
      const t = x0 + i * xs, show = t <= t0 + span;
      lab.style.display = show ? "" : "none";
      if (!show) return;
      lab.setAttribute("x", x(t)); lab.textContent = `${t.toFixed(0)} s`;
    });
    // Thinned to MAX_DRAWN points; a gap (n/a, or a value that is no estimate: INIT at the
    // prior's centre, DEGRADED, FAULT) breaks the line and the band.
    const stride = Math.max(1, Math.ceil(n / MAX_DRAWN));
    let line = "", upper = [], lower = [], band = "";
    const flush = () => {
      if (upper.length) band += "M" + upper.join("L") + "L" + lower.reverse().join("L") + "Z";
      upper = []; lower = [];
    };
    let pen = false;
    for (let i = 0; i < n; i++) {
      if (ser.t[i] < t0 || (i % stride && i !== n - 1)) continue;
      const v = isEstimate(ser.st[i]) ? ser.v[i] : null;
      if (v === null) { pen = false; flush(); continue; }
      const px = x(ser.t[i]).toFixed(1), s = 2 * (ser.s[i] || 0);
      line += (pen ? "L" : "M") + px + "," + y(v).toFixed(1);
      upper.push(px + "," + y(v + s).toFixed(1)); lower.push(px + "," + y(v - s).toFixed(1));
      pen = true;
    }
    flush();
    c.line.setAttribute("d", line); c.band.setAttribute("d", band);
    // The status strip: each bucket of time takes the status of its last point.
    const bw = (W - L - R) / BUCKETS;
    let j = 0, status = null;
    for (let b = 0; b < BUCKETS; b++) {
      const end = t0 + (b + 1) * span / BUCKETS;
      let seen = false;
      while (j < n && ser.t[j] <= end) { if (ser.t[j] >= t0) { status = ser.st[j]; seen = true; } j++; }
      const r = c.strip[b];
      r.setAttribute("x", (L + b * bw).toFixed(1)); r.setAttribute("width", (bw + 0.3).toFixed(1));
      r.setAttribute("fill", (seen || (status && end <= t1)) && status ? colours[status] || "#ccc" : "none");
      if (status) r.dataset.status = status;
    }
  }

  // ------------------------------------------------------------------ the cards
  function cornerCard(message) {
    const corner = message.split("_").pop();
    const card = el("article", {class: "card corner", "data-message": message}, $("corners"));
    const head = el("div", {class: "head"}, card);
    el("h2", {}, head).textContent = `${corner} \u00b7 ${CORNER_TITLES[corner] || ""}`;
    const badge = el("span", {class: "badge"}, head);
    const big = el("div", {class: "big"}, card);
    const value = el("span", {class: "value", "data-signal": "SprungMass"}, big);
    value.textContent = "-";
    el("span", {class: "unit"}, big).textContent = " kg";
    const band = el("span", {class: "band"}, big);
    const facts = el("div", {class: "facts"}, card);
    const damping = el("span", {}, facts), branches = el("span", {}, facts);
    const chart = makeChart(el("div", {class: "chart"}, card), `${corner} sprung mass`);
    charts.push({chart, key: `${message}.SprungMass`});
    return () => {
      const v = latest.get(message);
      if (!v) return;
      value.textContent = fmt(message, "SprungMass", v.SprungMass);
      value.dataset.time = v.time_s;
      band.textContent = v.MassStd == null ? "" : `\u00b1 ${(2 * v.MassStd).toFixed(1)} kg (2\u03c3)`;
      setBadge(badge, v.EstStatus);
      damping.innerHTML = `damping <b>${fmt(message, "Damping", v.Damping)}</b> N\u00b7s/m`;
      const d = latest.get(`DamperEst_${corner}`);
      branches.innerHTML = d ? `ext / cmp <b>${fmt("DamperEst", "DampingExt", d.DampingExt)}` +
        ` / ${fmt("DamperEst", "DampingCmp", d.DampingCmp)}</b> N\u00b7s/m` : "";
    };
  }

  function vehicleCard() {
    const badge = $("vehicle").querySelector(".badge");
    charts.push({chart: makeChart($("chart-total"), "total sprung mass", 860, 250),
                 key: "VehicleMass.TotalMass"});
    return () => {
      const v = latest.get("VehicleMass");
      if (!v) return;
      $("total-mass").textContent = fmt("VehicleMass", "TotalMass", v.TotalMass);
      $("total-mass").dataset.time = v.time_s;
      $("total-band").textContent = v.TotalMassStd == null ? "" :
        `\u00b1 ${(2 * v.TotalMassStd).toFixed(1)} kg (2\u03c3) \u00b7 corners ` +
        (v.CornerMask >>> 0).toString(2).padStart(4, "0");
      setBadge(badge, v.EstStatus);
    };
  }

  // The value element of a labelled row, made on first use: the DOM grows with the names
  // the DBC has, never with time.
  function cellOf(cells, parent, name, [rowTag, labelTag, valueTag]) {
    let cell = cells.get(name);
    if (!cell) {
      const row = el(rowTag, {}, parent);
      el(labelTag, {}, row).textContent = name;
      cell = el(valueTag, {"data-signal": name}, row);
      cells.set(name, cell);
    }
    return cell;
  }

  // A message without a card of its own: its signals as a table, a chart per banded signal.
  function messageTable(key, parent) {
    let t = tables.get(key);
    if (t) return t;
    const name = key.split(" ")[0];
    const body = parent.querySelector(".body") || parent;
    const none = body.querySelector(".none");
    if (none) none.remove();
    const box = el("div", {"data-message": key}, body);
    if (parent.id === "others") {
      box.className = "card";
      el("div", {class: "head"}, box).appendChild(document.createElement("h2")).textContent = key;
    }
    const table = el("table", {class: "kv"}, box);
    const rows = new Map();
    const bands = (schema[name] && schema[name].bands) || {};
    for (const signal of Object.keys(bands)) {
      charts.push({chart: makeChart(el("div", {class: "chart"}, box), `${key} ${signal}`),
                   key: `${name}.${signal}`});
    }
    t = (v) => {
      for (const [signal, value] of Object.entries(v)) {
        if (signal === "time_s") continue;
        const row = cellOf(rows, table, signal, ["tr", "td", "td"]);
        const unit = unitOf(name, signal);
        row.textContent = fmt(name, signal, value) + (unit && value != null ? ` ${unit}` : "");
        if (signal === "EstStatus") row.style.color = colours[value] || "";
      }
    };
    tables.set(key, t);
    return t;
  }

  function diagCard() {
    const box = $("diag").querySelector(".body");
    const cells = new Map();
    return () => {
      const v = latest.get("EstimatorDiag");
      if (!v) return;
      let grid = box.querySelector(".counters");
      if (!grid) { box.innerHTML = ""; grid = el("div", {class: "counters"}, box); }
      for (const [name, value] of Object.entries(v)) {
        if (name === "time_s") continue;
        const cell = cellOf(cells, grid, name, ["div", "span", "b"]);
        cell.textContent = value == null ? "n/a" : String(value);
        cell.parentNode.className = value && !notFaults.has(name) ? "nonzero" : "";
      }
    };
  }

  function weightsCard(sa) {
    $("j1939-sa").textContent = sa == null ? "any sender" : `SA 0x${sa.toString(16).toUpperCase()}`;
    return (w) => {
      if (!Object.keys(w).length) return;
      const t = messageTable("weights", $("j1939"));
      const kg = {};
      for (const [k, v] of Object.entries(w)) {
        kg[k] = v == null ? null : typeof v === "string" ? v : `${v.toFixed(1)} kg`;
      }
      t(kg);
    };
  }

  let renderers = [], renderWeights = null;
  // Shown in their own places (EstimateAuth as the header's trust line).
  const SHOWN = /^(MassEst_|VehicleMass$|DamperEst|EstimatorDiag$|EstimateAuth$|VW |VW$|CVW$)/;

  function build(init) {
    schema = init.schema; colours = init.status_colours; notFaults = new Set(init.not_faults);
    drawn = new Set(init.drawn_statuses);  // the statuses whose values are estimates
    const asked = parseFloat(new URLSearchParams(location.search).get("window"));
    windowS = asked > 0 ? Math.min(asked, init.window_s) : init.window_s;
    if (built) return;
    renderers = [vehicleCard(), ...init.corners.map(cornerCard), diagCard()];
    renderWeights = weightsCard(init.j1939_source_address);
    built = true;
  }

  function take(update) {
    nowS = Math.max(nowS, update.sample_time_s || 0);
    for (const [key, v] of Object.entries(update.messages)) latest.set(key, v);
    const cap = Math.ceil(windowS / 0.1) + 1;
    for (const [key, pts] of Object.entries(update.series)) {
      let s = series.get(key);
      if (!s) { s = {t: [], v: [], s: [], st: []}; series.set(key, s); }
      for (const p of pts) { s.t.push(p[0]); s.v.push(p[1]); s.s.push(p[2]); s.st.push(p[3]); }
      const last = s.t[s.t.length - 1];
      let drop = 0;
      while (drop < s.t.length && (s.t[drop] < last - windowS || s.t.length - drop > cap)) drop++;
      if (drop) for (const a of [s.t, s.v, s.s, s.st]) a.splice(0, drop);
    }
  }

  function render(update) {
    const start = performance.now();
    $("sample-time").textContent = nowS.toFixed(1);
    $("frames").textContent = update.frames.accepted;
    $("lost").textContent = update.frames.lost;
    const trust = update.trust, refused = Object.entries(trust.refused || {});
    $("trust").textContent = (trust.verified ? `authenticated (${trust.cycles} cycles)` :
      "unauthenticated") + (refused.length ? `, refused ${refused.map(([k, v]) => `${k} ${v}`).join(", ")}` : "");
    $("trust").title = trust.latest || "";
    $("trust").className = refused.length ? "warn" : "";
    renderers.forEach((r) => r());
    renderWeights(update.weights);
    for (const [key, v] of latest) {
      if (SHOWN.test(key)) continue;
      const name = key.split(" ")[0];
      const home = CG.test(name) ? $("cg") : AXLE.test(name) ? $("axles") : $("others");
      messageTable(key, home)(v);
    }
    charts.forEach(({chart, key}) => drawChart(chart, series.get(key)));
    const ms = performance.now() - start;
    stats.updates += 1; stats.renderMs = ms; stats.renderMsMax = Math.max(stats.renderMsMax, ms);
    stats.points = 0; series.forEach((s) => { stats.points += s.t.length; });
    stats.series = series.size;
    stats.sampleTime = nowS;
  }

  function connect() {
    const source = new EventSource("events");
    source.addEventListener("init", (e) => {
      const init = JSON.parse(e.data);
      series.clear(); latest.clear(); nowS = 0;
      build(init); take(init); render(init);
      $("link").className = "link"; $("link").textContent = "live";
    });
    source.addEventListener("update", (e) => { const u = JSON.parse(e.data); take(u); render(u); });
    source.onerror = () => { $("link").className = "link down"; $("link").textContent = "reconnecting"; };
  }
  connect();
})();

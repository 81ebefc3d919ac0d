/* swarmkit viewer: plays a run's recorded frames on a canvas.
 *
 * Three sources feed the same page: the local server (frames fetched in
 * blocks as they are needed), an exported file (every frame embedded in the
 * page) and a live run (the newest frame, polled). No library and no
 * network resource: the page works offline. `window.swarmkitViewer`
 * exposes what was drawn, so tests compare numbers, not pixels.
 */
"use strict";

(function () {
  // ---- colours (matplotlib's tab20, viridis and RdYlGn, as `swarmkit snapshot`)
  const TAB20 = ["#1f77b4", "#aec7e8", "#ff7f0e", "#ffbb78", "#2ca02c", "#98df8a",
    "#d62728", "#ff9896", "#9467bd", "#c5b0d5", "#8c564b", "#c49c94", "#e377c2",
    "#f7b6d2", "#7f7f7f", "#c7c7c7", "#bcbd22", "#dbdb8d", "#17becf", "#9edae5"];
  const VIRIDIS = ["#440154", "#472c7a", "#3b518b", "#2c718e", "#21908d", "#27ad81",
    "#5cc863", "#aadc32", "#fde725"];
  const RDYLGN = ["#a50026", "#d73027", "#f46d43", "#fdae61", "#fee08b", "#ffffbf",
    "#d9ef8b", "#a6d96a", "#66bd63", "#1a9850", "#006837"];
  const NODE_COLOURS = { bias: "#999999", input: "#4c72b0", output: "#dd8452", hidden: "#55a868" };

  function hex(c) { return [1, 3, 5].map((i) => parseInt(c.slice(i, i + 2), 16)); }
  function ramp(stops, t) {
    t = Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0));
    const x = t * (stops.length - 1), i = Math.min(stops.length - 2, Math.floor(x));
    const a = hex(stops[i]), b = hex(stops[i + 1]), f = x - i;
    const c = a.map((v, k) => Math.round(v + (b[k] - v) * f));
    return `rgb(${c[0]},${c[1]},${c[2]})`;
  }
  function itemColour(k, colours) {
    if (colours <= 1) return "#8c8c8c";
    return ramp(RDYLGN, (((k % colours) + colours) % colours) / (colours - 1));
  }
  // every text from a run file goes through esc() before it meets innerHTML:
  // a run file (or an experiment's index) may come from anyone
  const ESC = { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" };
  function esc(v) { return String(v).replace(/[&<>"']/g, (c) => ESC[c]); }
  function mod(a, n) { return ((a % n) + n) % n; }
  function luminance(css) {
    const m = css.startsWith("#") ? hex(css) : css.match(/\d+/g).map(Number);
    return (0.299 * m[0] + 0.587 * m[1] + 0.114 * m[2]) / 255;
  }

  // ---- sources ------------------------------------------------------------------
  async function getJSON(url) {
    const res = await fetch(url, { cache: "no-store" });
    const body = await res.json();
    if (!res.ok || body.error) throw new Error(body.error || `${url}: ${res.status}`);
    return body;
  }

  class HttpSource {
    constructor(key) { this.key = key; this.q = `run=${encodeURIComponent(key)}`; }
    meta() { return getJSON(`/api/meta?${this.q}`); }
    frames(start, count) { return getJSON(`/api/frames?${this.q}&start=${start}&count=${count}`); }
    robot(g) { return getJSON(`/api/robot?${this.q}&genome=${g}`); }
    network(g) { return getJSON(`/api/network?${this.q}&genome=${g}`); }
  }

  class EmbeddedSource {
    constructor(run) { this.run = run; }
    async meta() { return this.run.meta; }
    async frames(start, count) {
      const all = this.run.frames, out = { start };
      for (const [k, v] of Object.entries(all)) if (Array.isArray(v)) out[k] = v.slice(start, start + count);
      return out;
    }
    async robot(g) {
      const table = this.run.phylogeny, row = table[g];
      if (!row) return { genome: g, known: false };
      const node = (r) => ({ robot: r[0], birth_step: r[1], fitness: r[2] });
      const ancestors = [];
      let cur = row;
      while (cur[3].length && ancestors.length < 200) {
        const p = Math.min(...cur[3]);
        if (!table[p]) break;
        ancestors.push({ genome: p, ...node(table[p]) });
        cur = table[p];
      }
      return { genome: g, known: true, ...node(row), parents: row[3], ancestors,
        n_ancestors: ancestors.length, partial: true };
    }
    async network(g) {
      const net = this.run.networks[g];
      if (net) return { genome: g, available: true, ...net };
      return { genome: g, available: false, reason: this.run.network_note ||
        "this export does not include that genome's network (open the run file with `swarmkit view`)" };
    }
  }

  // ---- the page -----------------------------------------------------------------
  const $ = (id) => document.getElementById(id);
  const V = {
    mode: "file", source: null, meta: null, frame: 0, playing: false, speed: 1,
    colourBy: "auto", trails: false, trailLength: 10, selected: null, chunks: new Map(),
    drawn: null, details: null, network: null, live: null, errors: [], runKey: null,
    wanted: 0, lastTime: 0, acc: 0,
  };

  function say(text) { $("message").textContent = text || ""; }
  function fail(err) {
    const text = err && err.message ? err.message : String(err);
    V.errors.push(text); say(text);
  }

  // frames: blocks of meta.chunk frames, fetched once
  function chunkOf(i) { return Math.floor(i / V.meta.chunk); }
  function loadChunk(c) {
    if (!V.chunks.has(c)) {
      const size = V.meta.chunk;
      const p = V.source.frames(c * size, size).catch((e) => { V.chunks.delete(c); throw e; });
      V.chunks.set(c, p);
      p.then((block) => { p.block = block; });
    }
    return V.chunks.get(c);
  }
  function cachedFrame(i) {
    if (V.mode === "live") return V.live.frames[i] || null;
    const p = V.chunks.get(chunkOf(i));
    if (!p || !p.block) return null;
    const b = p.block, j = i - b.start, f = {};
    for (const [k, v] of Object.entries(b)) if (Array.isArray(v)) f[k] = v[j];
    return f;
  }
  async function frameAt(i) {
    if (V.mode === "live") return cachedFrame(i);
    await loadChunk(chunkOf(i));
    return cachedFrame(i);
  }
  function nFrames() { return V.mode === "live" ? V.live.frames.length : V.meta.steps.length; }

  // colour of every robot in a frame
  function colourOption() { return V.meta.colour_options.find((o) => o.key === V.colourBy); }
  function robotColours(f) {
    const n = f.pose.length, o = colourOption();
    if (!o) return new Array(n).fill("#4c72b0");
    if (o.kind === "lineage") return f.founder.map((g) => TAB20[mod(g, 20)]);
    if (o.kind === "genome") return f.genome.map((g) => TAB20[mod(g * 7919, 20)]);
    const values = o.key === "fitness" ? f.fitness : f[`state.${o.key}`];
    if (!values) return new Array(n).fill("#4c72b0");
    if (o.kind === "led") return values.map((v) => itemColour(Math.max(0, v), V.meta.scene.item_colours));
    if (o.kind === "categorical") return values.map((v) => TAB20[mod(v - o.lo, 20)]);
    const span = o.hi > o.lo ? o.hi - o.lo : 1;
    return values.map((v) => (v === null ? "#bbbbbb" : ramp(VIRIDIS, (v - o.lo) / span)));
  }

  // ---- drawing the arena --------------------------------------------------------
  function fitCanvas(canvas) {
    const r = canvas.getBoundingClientRect(), d = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(r.width * d)), h = Math.max(1, Math.round(r.height * d));
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    return { ctx: canvas.getContext("2d"), w, h, d };
  }
  function transform(w, h) {
    const [x0, y0, x1, y1] = V.meta.scene.bounds, pad = 0.03 * Math.max(x1 - x0, y1 - y0);
    const s = Math.min(w / (x1 - x0 + 2 * pad), h / (y1 - y0 + 2 * pad));
    const ox = (w - s * (x1 - x0)) / 2 - s * x0, oy = (h - s * (y1 - y0)) / 2 - s * y0;
    return { s, x: (x) => ox + s * x, y: (y) => oy + s * y, inv: (px, py) => [(px - ox) / s, (py - oy) / s] };
  }

  function drawArena(f, i) {
    const { ctx, w, h, d } = fitCanvas($("arena"));
    const t = transform(w, h), sc = V.meta.scene;
    ctx.clearRect(0, 0, w, h);
    const [x0, y0, x1, y1] = sc.bounds;
    ctx.fillStyle = "#fcfcfc";
    if (sc.world && sc.world.includes("circ")) {
      ctx.beginPath();
      ctx.ellipse(t.x((x0 + x1) / 2), t.y((y0 + y1) / 2), t.s * (x1 - x0) / 2, t.s * (y1 - y0) / 2, 0, 0, 2 * Math.PI);
      ctx.fill();
    } else ctx.fillRect(t.x(x0), t.y(y0), t.s * (x1 - x0), t.s * (y1 - y0));
    ctx.strokeStyle = "#262626"; ctx.lineWidth = 1.5 * d; ctx.beginPath();
    for (const [a, b, c, e] of sc.segments) { ctx.moveTo(t.x(a), t.y(b)); ctx.lineTo(t.x(c), t.y(e)); }
    ctx.stroke();
    if (f.item_pos) {
      const r = Math.max(1, t.s * sc.item_radius);
      f.item_pos.forEach(([x, y], k) => {
        if (!f.item_active[k]) return;
        ctx.fillStyle = itemColour(sc.item_colour[k], sc.item_colours);
        ctx.globalAlpha = 0.85; ctx.beginPath(); ctx.arc(t.x(x), t.y(y), r, 0, 2 * Math.PI); ctx.fill();
      });
      ctx.globalAlpha = 1;
    }
    const colours = robotColours(f);
    if (V.trails) drawTrails(ctx, t, i, colours, d);
    const r = Math.max(2 * d, t.s * sc.robot_radius);
    f.pose.forEach(([x, y, a], k) => {
      const px = t.x(x), py = t.y(y);
      ctx.fillStyle = colours[k]; ctx.beginPath(); ctx.arc(px, py, r, 0, 2 * Math.PI); ctx.fill();
      ctx.strokeStyle = "#222"; ctx.lineWidth = Math.max(0.6, 0.6 * d); ctx.stroke(); // robots, not items
      ctx.strokeStyle = luminance(colours[k]) > 0.5 ? "#000" : "#fff"; ctx.lineWidth = Math.max(1, 0.9 * d);
      ctx.beginPath(); ctx.moveTo(px, py); ctx.lineTo(px + r * Math.cos(a), py + r * Math.sin(a)); ctx.stroke();
    });
    if (V.selected !== null && f.pose[V.selected]) {
      const [x, y] = f.pose[V.selected];
      ctx.strokeStyle = "#c0392b"; ctx.lineWidth = 2 * d;
      ctx.beginPath(); ctx.arc(t.x(x), t.y(y), r + 4 * d, 0, 2 * Math.PI); ctx.stroke();
    }
    drawScaleBar(ctx, t, w, h, d);
    V.drawn = { frame: i, step: f.step, robots: f.pose.map(([x, y, a], k) => ({
      x, y, heading: a, genome: f.genome ? f.genome[k] : null, colour: colours[k] })),
    transform: t, dpr: d };
  }

  function drawTrails(ctx, t, i, colours, d) {
    const first = Math.max(0, i - V.trailLength), past = [];
    for (let j = first; j <= i; j++) { const f = cachedFrame(j); if (f) past.push(f.pose); }
    if (past.length < 2) return;
    ctx.globalAlpha = 0.4; ctx.lineWidth = Math.max(1, 0.8 * d);
    for (let k = 0; k < past[0].length; k++) {
      ctx.strokeStyle = colours[k]; ctx.beginPath();
      past.forEach((pose, j) => { const [x, y] = pose[k]; j ? ctx.lineTo(t.x(x), t.y(y)) : ctx.moveTo(t.x(x), t.y(y)); });
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
  }

  function drawScaleBar(ctx, t, w, h, d) {
    const [x0, , x1] = V.meta.scene.bounds, width = x1 - x0;
    const raw = width / 5, p = Math.pow(10, Math.floor(Math.log10(raw)));
    const len = [1, 2, 5, 10].map((m) => m * p).filter((v) => v <= raw).pop() || p;
    const px = t.s * len, xr = w - 12 * d, yb = h - 10 * d;
    ctx.strokeStyle = "#222"; ctx.lineWidth = 2 * d; ctx.beginPath();
    ctx.moveTo(xr - px, yb); ctx.lineTo(xr, yb); ctx.stroke();
    ctx.fillStyle = "#222"; ctx.font = `${11 * d}px system-ui, sans-serif`; ctx.textAlign = "right";
    ctx.fillText(`${len} px`, xr - px - 6 * d, yb + 4 * d);
  }

  // ---- the fitness chart --------------------------------------------------------
  function fitnessSeries() {
    return V.mode === "live" ? V.live.fitness : V.meta.fitness;
  }
  function chartBox(w, h, d) { return { l: 56 * d, r: w - 10 * d, t: 8 * d, b: h - 30 * d }; }
  function drawFitness(step) {
    const { ctx, w, h, d } = fitCanvas($("fitness")), s = fitnessSeries(), box = chartBox(w, h, d);
    ctx.clearRect(0, 0, w, h);
    const total = Math.max(1, V.meta.total_steps);
    const vals = s.values.filter((v) => v !== null);
    let lo = vals.length ? Math.min(...vals) : 0, hi = vals.length ? Math.max(...vals) : 1;
    if (hi <= lo) { hi = lo + 1; }
    const X = (x) => box.l + (box.r - box.l) * x / total, Y = (y) => box.b - (box.b - box.t) * (y - lo) / (hi - lo);
    ctx.strokeStyle = "#999"; ctx.lineWidth = d; ctx.beginPath();
    ctx.moveTo(box.l, box.t); ctx.lineTo(box.l, box.b); ctx.lineTo(box.r, box.b); ctx.stroke();
    ctx.fillStyle = "#444"; ctx.font = `${10 * d}px system-ui, sans-serif`;
    ctx.textAlign = "right"; ctx.textBaseline = "middle";
    ctx.fillText(fmt(hi), box.l - 4 * d, box.t + 4 * d); ctx.fillText(fmt(lo), box.l - 4 * d, box.b - 4 * d);
    ctx.textAlign = "center"; ctx.textBaseline = "top";
    ctx.fillText("0", box.l, box.b + 3 * d); ctx.fillText(String(total), box.r - 12 * d, box.b + 3 * d);
    ctx.fillText("step", (box.l + box.r) / 2, box.b + 14 * d);
    ctx.save(); ctx.translate(11 * d, (box.t + box.b) / 2); ctx.rotate(-Math.PI / 2);
    ctx.fillText(s.label, 0, -6 * d); ctx.restore();
    ctx.strokeStyle = "#4d4d4d"; ctx.lineWidth = 1.2 * d; ctx.beginPath();
    let started = false;
    s.steps.forEach((x, k) => {
      const y = s.values[k];
      if (y === null) { started = false; return; }
      started ? ctx.lineTo(X(x), Y(y)) : ctx.moveTo(X(x), Y(y)); started = true;
    });
    ctx.stroke();
    if (!s.steps.length) { ctx.textAlign = "center"; ctx.fillText("no complete generation yet", (box.l + box.r) / 2, (box.t + box.b) / 2); }
    ctx.strokeStyle = "#d62728"; ctx.lineWidth = 1.5 * d; ctx.beginPath();
    ctx.moveTo(X(step), box.t); ctx.lineTo(X(step), box.b); ctx.stroke();
    V.cursorStep = step;
  }
  function fmtValue(v) { return typeof v === "number" && !Number.isInteger(v) ? fmt(v) : v; }
  function fmt(v) { return Math.abs(v) >= 1000 || Math.abs(v) < 0.01 && v !== 0 ? v.toExponential(2) : (+v.toFixed(3)).toString(); }

  // ---- legend -------------------------------------------------------------------
  function drawLegend() {
    const o = colourOption(), el = $("legend");
    if (!o) { el.textContent = ""; return; }
    if (o.kind === "led") {
      el.innerHTML = "LED colour:" + Array.from({ length: o.categories }, (_, k) =>
        `<span class="swatch" style="background:${itemColour(k, V.meta.scene.item_colours)}"></span>${k}`).join("");
    } else if (o.kind === "categorical") {
      let html = `${esc(o.label)}:`;
      for (let v = o.lo; v <= o.hi; v++) html += `<span class="swatch" style="background:${TAB20[mod(v - o.lo, 20)]}"></span>${v}`;
      el.innerHTML = html;
    } else if (o.kind === "continuous") {
      el.innerHTML = `${esc(o.label)}: ${fmt(o.lo)}<span class="bar" style="background:linear-gradient(to right,${VIRIDIS.join(",")})"></span>${fmt(o.hi)}`;
    } else el.textContent = o.kind === "lineage" ? "colour: the founder each robot's genome descends from" : "colour: the genome each robot runs";
  }

  // ---- showing a frame ----------------------------------------------------------
  async function show(i) {
    const n = nFrames();
    if (!n) return;
    i = Math.max(0, Math.min(n - 1, i));
    V.wanted = i;
    const f = await frameAt(i);
    if (V.wanted !== i || !f) return; // a newer request won
    if (V.trails && V.mode !== "live") {
      const first = Math.max(0, i - V.trailLength);
      await Promise.all([loadChunk(chunkOf(first)), loadChunk(chunkOf(i))]);
      if (V.wanted !== i) return;
    }
    V.frame = i;
    drawArena(f, i);
    drawFitness(f.step);
    $("scrub").max = String(n - 1);
    $("scrub").value = String(i);
    const total = V.meta.total_steps;
    $("step-label").textContent = `step ${f.step} of ${total}` + (V.mode === "live" ? " (live)" : "");
    if (V.selected !== null) showSelected(f);
    if (V.mode !== "live" && V.playing) prefetch(i);
  }
  function prefetch(i) {
    const c = chunkOf(i), next = c + 1;
    if (next * V.meta.chunk < nFrames() && (i % V.meta.chunk) > V.meta.chunk / 2) loadChunk(next).catch(fail);
  }

  // ---- robots: click, details, network ------------------------------------------
  function robotAt(clientX, clientY) {
    const canvas = $("arena"), rect = canvas.getBoundingClientRect(), d = V.drawn;
    if (!d) return null;
    const px = (clientX - rect.left) * d.dpr, py = (clientY - rect.top) * d.dpr;
    const [wx, wy] = d.transform.inv(px, py);
    let best = null, bestD = Infinity;
    d.robots.forEach((r, k) => { const dd = Math.hypot(r.x - wx, r.y - wy); if (dd < bestD) { bestD = dd; best = k; } });
    const reach = Math.max(V.meta.scene.robot_radius * 1.6, 8 * d.dpr / d.transform.s);
    return bestD <= reach ? best : null;
  }
  function select(k) {
    V.selected = k; V.details = null; V.network = null;
    $("network-box").hidden = true;
    const f = cachedFrame(V.frame);
    if (f) { drawArena(f, V.frame); showSelected(f); }
  }
  function showSelected(f) {
    const k = V.selected, info = $("robot-info");
    $("robot-hint").hidden = true; info.hidden = false;
    const g = f.genome ? f.genome[k] : null;
    const rows = [["robot", k], ["genome", g === null ? "not recorded" : g]];
    if (f.fitness) rows.push(["fitness so far", f.fitness[k] === null ? "–" : fmt(f.fitness[k])]);
    for (const key of Object.keys(f)) if (key.startsWith("state.")) rows.push([key.slice(6), fmtValue(f[key][k])]);
    const [x, y, a] = f.pose[k];
    rows.push(["x, y (px)", `${x.toFixed(1)}, ${y.toFixed(1)}`], ["heading (rad)", a.toFixed(2)]);
    let html = "<table>" + rows.map(([a, b]) => `<tr><td>${esc(a)}</td><td data-key="${esc(a)}">${esc(b)}</td></tr>`).join("") + "</table>";
    html += `<div id="ancestry"></div>`;
    if (V.meta.network_note && V.mode !== "live") html += `<p class="note">network: ${esc(V.meta.network_note)}</p>`;
    info.innerHTML = html;
    const note = V.meta.network_note;
    $("draw-network").hidden = g === null || V.mode === "live" || Boolean(note);
    if (g === null) return;
    if (V.mode === "live") {
      $("ancestry").textContent = "Ancestry and networks: open the finished run file (swarmkit view).";
      return;
    }
    if (V.details && V.details.genome === g) renderDetails(V.details);
    else V.source.robot(g).then((det) => { if (V.selected === k) { V.details = det; renderDetails(det); } }).catch(fail);
    if (V.network && V.network.genome !== g) { V.network = null; $("network-box").hidden = true; }
  }
  function renderDetails(det) {
    const el = $("ancestry");
    if (!el) return;
    if (!det.known) { el.textContent = `genome ${det.genome} is not in the file's lineage yet.`; return; }
    const fit = det.fitness === null ? "still being evaluated" : fmt(det.fitness);
    let html = `<p>born at step ${det.birth_step} on robot ${det.robot}; fitness of its evaluation: ${fit}; ` +
      `parent${det.parents.length === 1 ? "" : "s"}: <span id="parents">${det.parents.join(", ") || "none (a founder)"}</span></p>`;
    html += `<p>line of first parents (${det.n_ancestors} ancestor${det.n_ancestors === 1 ? "" : "s"}${det.ancestors.length < det.n_ancestors ? `, newest ${det.ancestors.length} shown` : ""}):</p>`;
    html += `<div class="ancestry"><table><tr><th>genome</th><th>robot</th><th>born</th><th>fitness</th></tr>` +
      det.ancestors.map((a) => `<tr><td>${a.genome}</td><td>${a.robot}</td><td>${a.birth_step}</td><td>${a.fitness === null ? "–" : fmt(a.fitness)}</td></tr>`).join("") +
      "</table></div>";
    el.innerHTML = html;
  }
  async function drawNetwork() {
    const f = cachedFrame(V.frame);
    if (V.selected === null || !f || !f.genome) return;
    const g = f.genome[V.selected];
    try {
      const net = await V.source.network(g);
      V.network = net;
      $("network-box").hidden = false;
      $("network").hidden = !net.available;
      if (!net.available) { $("network-legend").textContent = net.reason; return; }
      paintNetwork(net);
    } catch (e) { fail(e); }
  }
  function paintNetwork(net) {
    const { ctx, w, h, d } = fitCanvas($("network"));
    ctx.clearRect(0, 0, w, h);
    const xs = net.nodes.map((n) => n.x), ys = net.nodes.map((n) => n.y);
    const xmax = Math.max(1, ...xs), ymin = Math.min(0, ...ys), ymax = Math.max(0, ...ys);
    ctx.font = `${9 * d}px system-ui, sans-serif`;
    const widest = (kinds) => Math.max(0, ...net.nodes.filter((n) => kinds.includes(n.kind))
      .map((n) => ctx.measureText(n.label).width));
    const left = widest(["input", "bias"]) + 14 * d, right = widest(["output"]) + 14 * d, my = 16 * d;
    const X = (x) => left + (w - left - right) * x / xmax;
    const Y = (y) => (ymax > ymin ? my + (h - 2 * my) * (y - ymin) / (ymax - ymin) : h / 2);
    const at = new Map(net.nodes.map((n) => [n.id, [X(n.x), Y(n.y)]]));
    const wmax = Math.max(1e-9, ...net.edges.map((e) => Math.abs(e.weight)));
    for (const e of net.edges) {
      const [ax, ay] = at.get(e.source), [bx, by] = at.get(e.target);
      ctx.strokeStyle = e.weight < 0 ? "#c44e52" : "#4c72b0";
      ctx.lineWidth = (0.5 + 2.5 * Math.abs(e.weight) / wmax) * d;
      ctx.globalAlpha = e.enabled ? 0.8 : 0.35;
      ctx.setLineDash(e.enabled ? [] : [3 * d, 3 * d]);
      ctx.beginPath(); ctx.moveTo(ax, ay);
      if (e.recurrent || e.source === e.target) {
        const cx = (ax + bx) / 2 + 30 * d, cy = (ay + by) / 2 - 30 * d;
        ctx.quadraticCurveTo(cx, cy, bx, by);
      } else ctx.lineTo(bx, by);
      ctx.stroke();
    }
    ctx.setLineDash([]); ctx.globalAlpha = 1;
    ctx.font = `${9 * d}px system-ui, sans-serif`; ctx.textBaseline = "middle";
    for (const n of net.nodes) {
      const [x, y] = at.get(n.id);
      ctx.fillStyle = NODE_COLOURS[n.kind] || "#ccc";
      ctx.beginPath(); ctx.arc(x, y, 5 * d, 0, 2 * Math.PI); ctx.fill();
      ctx.fillStyle = "#333";
      if (n.kind === "output") { ctx.textAlign = "left"; ctx.fillText(n.label, x + 8 * d, y); }
      else if (n.kind !== "hidden") { ctx.textAlign = "right"; ctx.fillText(n.label, x - 8 * d, y); }
    }
    const hidden = net.nodes.filter((n) => n.kind === "hidden").length;
    const on = net.edges.filter((e) => e.enabled).length;
    $("network-legend").innerHTML = `genome ${net.genome}: ${hidden} hidden neurons, ${on} enabled links of ${net.edges.length}<br>` +
      Object.entries(NODE_COLOURS).map(([k, c]) => `<span class="swatch" style="background:${c}"></span>${k}`).join("") +
      "<br>blue: positive weight, red: negative; width: |weight|; dashed: disabled; curved: recurrent";
  }

  // ---- playing ------------------------------------------------------------------
  function setPlaying(on) {
    V.playing = on; $("play").textContent = on ? "⏸" : "▶";
    if (on) { V.lastTime = performance.now(); V.acc = 0; requestAnimationFrame(tick); }
  }
  function tick(now) {
    if (!V.playing) return;
    const dt = (now - V.lastTime) / 1000; V.lastTime = now;
    V.acc += dt * 10 * V.speed; // 10 frames a second at 1x
    const ahead = Math.floor(V.acc);
    if (ahead >= 1 && V.wanted === V.frame) {
      V.acc -= ahead;
      const next = V.frame + ahead;
      if (next >= nFrames()) { if (V.mode !== "live") setPlaying(false); show(nFrames() - 1); }
      else show(next).catch(fail);
    }
    requestAnimationFrame(tick);
  }

  // ---- live ---------------------------------------------------------------------
  async function livePoll() {
    const L = V.live;
    try {
      const r = await getJSON(`/api/live?since=${L.seq}`);
      if (r.meta && !V.meta) startLive(r.meta);
      L.status = r.status;
      if (r.frame && r.seq !== L.seq) {
        L.seq = r.seq;
        const follow = V.frame >= L.frames.length - 1;
        L.frames.push(r.frame);
        liveAdd(r.frame);
        if (L.frames.length % 10 === 1) drawLegend();
        if (L.frames.length > 2000) L.frames.splice(0, L.frames.length - 2000);
        if (follow || V.playing) await show(L.frames.length - 1);
      }
      $("run-info").textContent = `live run: ${L.status}`;
      if (r.complete) {
        $("run-info").innerHTML = `live run complete — <a href="/?file=1" id="open-finished">open the run file</a>`;
        return;
      }
      if (["interrupted", "failed"].includes(r.status)) return;
    } catch (e) { fail(e); }
    setTimeout(livePoll, 40);
  }
  function startLive(meta) {
    const opts = [];
    if (meta.series.includes("state.led")) opts.push({ key: "led", kind: "led", categories: Math.max(1, meta.scene.item_colours) });
    if (meta.series.includes("genome")) opts.push({ key: "genome", kind: "genome" });
    for (const name of meta.series) {
      if (name === "fitness") opts.push({ key: "fitness", kind: "continuous", lo: Infinity, hi: -Infinity, label: "fitness so far" });
      else if (name.startsWith("state.") && name !== "state.led") opts.push({ key: name.slice(6), kind: "continuous", lo: Infinity, hi: -Infinity, label: name.slice(6) });
    }
    V.meta = { ...meta, steps: [], chunk: 1, colour_options: opts, fitness: null };
    V.live.fitness = { steps: [], values: [], label: "mean fitness (live)" };
    fillColourPicker();
    $("run-title").textContent = meta.title;
  }
  function liveAdd(frame) {
    // colour ranges grow with what the run has shown so far
    for (const o of V.meta.colour_options) {
      if (o.kind !== "continuous") continue;
      const values = (o.key === "fitness" ? frame.fitness : frame[`state.${o.key}`]) || [];
      for (const v of values) if (v !== null) { if (v < o.lo) o.lo = v; if (v > o.hi) o.hi = v; }
    }
    if (frame.fitness) {
      const ok = frame.fitness.filter((v) => v !== null);
      if (ok.length) { V.live.fitness.steps.push(frame.step); V.live.fitness.values.push(ok.reduce((a, b) => a + b, 0) / ok.length); }
    }
  }

  // ---- start-up -----------------------------------------------------------------
  function fillColourPicker() {
    const sel = $("colour-by"), opts = V.meta.colour_options;
    sel.innerHTML = opts.map((o) => `<option value="${esc(o.key)}">${esc(o.key)}</option>`).join("");
    if (V.colourBy === "auto" || !opts.some((o) => o.key === V.colourBy)) {
      V.colourBy = opts.some((o) => o.key === "led") ? "led" : (opts[0] || { key: "none" }).key;
    }
    sel.value = V.colourBy;
    drawLegend();
  }
  async function openRun(source, key) {
    V.source = source; V.runKey = null; V.chunks = new Map(); V.selected = null; V.details = null;
    V.meta = await source.meta();
    const m = V.meta;
    $("run-title").textContent = m.title;
    const frames = m.decimated
      ? `${m.steps.length} frames every ${m.scene.every * m.decimated} steps (1 in ${m.decimated} of the ${m.recorded_frames} recorded, to fit the export's size cap)`
      : `${m.steps.length} frames every ${m.scene.every} steps`;
    $("run-info").textContent = `${m.file} · ${m.n_robots} robots · ${frames} · seed ${m.seed} · ${m.status}`;
    $("robot-hint").hidden = false; $("robot-info").hidden = true; $("draw-network").hidden = true; $("network-box").hidden = true;
    fillColourPicker();
    V.frame = 0;
    await show(0);
    V.runKey = key; // after the first frame of this run is drawn
  }
  function wire() {
    $("play").addEventListener("click", () => setPlaying(!V.playing));
    $("scrub").addEventListener("input", (e) => { show(Number(e.target.value)).catch(fail); });
    $("speed").addEventListener("change", (e) => { V.speed = Number(e.target.value); });
    $("colour-by").addEventListener("change", (e) => { V.colourBy = e.target.value; drawLegend(); show(V.frame).catch(fail); });
    $("trails").addEventListener("change", (e) => { V.trails = e.target.checked; show(V.frame).catch(fail); });
    $("trail-length").addEventListener("change", (e) => { V.trailLength = Math.max(1, Number(e.target.value) || 10); show(V.frame).catch(fail); });
    $("arena").addEventListener("click", (e) => { const k = robotAt(e.clientX, e.clientY); if (k !== null) select(k); });
    $("draw-network").addEventListener("click", drawNetwork);
    $("fitness").addEventListener("click", (e) => {
      const c = $("fitness"), rect = c.getBoundingClientRect(), d = window.devicePixelRatio || 1;
      const box = chartBox(c.width, c.height, d);
      const step = ((e.clientX - rect.left) * d - box.l) / (box.r - box.l) * V.meta.total_steps;
      show(indexOfStep(step)).catch(fail);
    });
    document.addEventListener("keydown", (e) => {
      if (e.target.tagName === "INPUT" || e.target.tagName === "SELECT") return;
      if (e.key === " ") { e.preventDefault(); setPlaying(!V.playing); }
      if (e.key === "ArrowRight") show(V.frame + 1).catch(fail);
      if (e.key === "ArrowLeft") show(V.frame - 1).catch(fail);
    });
    window.addEventListener("resize", () => show(V.frame).catch(fail));
    $("run-picker").addEventListener("change", (e) => openRun(new HttpSource(e.target.value), e.target.value).catch(fail));
  }
  function indexOfStep(step) {
    const steps = V.mode === "live" ? V.live.frames.map((f) => f.step) : V.meta.steps;
    let i = 0;
    while (i + 1 < steps.length && steps[i + 1] <= step) i++;
    return i;
  }

  async function start() {
    wire();
    const embedded = document.getElementById("swarmkit-data");
    if (embedded) {
      V.mode = "export";
      const data = JSON.parse(embedded.textContent);
      await openRun(new EmbeddedSource(data.run), "0");
    } else {
      const info = await getJSON("/api/runs");
      const fileMode = new URLSearchParams(location.search).has("file");
      if (info.live && !fileMode) {
        V.mode = "live"; V.live = { seq: -1, frames: [], status: "starting" };
        await livePoll();
      } else {
        const picker = $("run-picker");
        picker.innerHTML = info.runs.map((r) => `<option value="${esc(r.key)}">${esc(r.label)}</option>`).join("");
        $("run-picker-label").hidden = info.runs.length < 2;
        await openRun(new HttpSource(info.runs[0].key), info.runs[0].key);
      }
    }
    api.ready = true;
  }

  // ---- what tests (and curious users) can read ----------------------------------
  const api = {
    ready: false,
    get errors() { return V.errors.slice(); },
    state() {
      const d = V.drawn;
      return { mode: V.mode, run: V.runKey, frame: V.frame, step: d ? d.step : null,
        n_frames: V.meta ? nFrames() : 0, colour_by: V.colourBy, playing: V.playing,
        robots: d ? d.robots : [], selected: V.selected, details: V.details,
        network: V.network ? { genome: V.network.genome, available: V.network.available,
          nodes: (V.network.nodes || []).length, edges: (V.network.edges || []).length } : null,
        cursor_step: V.cursorStep, live_status: V.live ? V.live.status : null };
    },
    seek(i) { return show(i); },
    screenOf(k) {
      const d = V.drawn, rect = $("arena").getBoundingClientRect(), r = d.robots[k];
      return { x: d.transform.x(r.x) / d.dpr, y: d.transform.y(r.y) / d.dpr, left: rect.left, top: rect.top };
    },
  };
  window.swarmkitViewer = api;
  window.addEventListener("DOMContentLoaded", () => start().catch((e) => { fail(e); api.ready = true; }));
})();

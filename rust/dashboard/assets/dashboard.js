// hetbo dashboard page: draws the JSON under /api/ with uPlot, follows
// /api/events (server-sent events) for runs being written.
//
// A run being written is followed without reloading it: the events carry
// the new journal lines, /api/runs/NAME/points/since gives only the
// points with new episodes, and the charts are given their data again
// (uPlot's setData), not rebuilt. Each kind of work is a job whose cost
// is measured and which is spaced so as to keep the page light (see
// SHARE); nothing runs while the tab is hidden.
"use strict";

const COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#7f7f7f", "#bcbd22"];
// The budget. Each job below is timed from its start to the page being
// laid out after it, less the time it waited on the network: the script,
// uPlot's drawing and the layout, that is the page's main thread; a
// surrogate the server fitted for the ask adds the fit's time. It runs
// again no sooner than its cost / SHARE after the last run: each job keeps
// the page busy at most SHARE of the time, the four periodic ones under
// 1 % together. `min` is a floor (no point redrawing faster), `max` a bound on
// staleness that wins over the share: the line table's 1 s keeps a new
// journal line on the page within 2 s, whatever it costs.
const SHARE = 0.0025;
const JOBS = {
  live: { min: 250, max: 1000 },       // the line table, progress, run list
  overview: { min: 2000, max: 15000 }, // status, methods, best so far, fit failures
  points: { min: 2000, max: 15000 },   // the points' chart and table (only new points fetched)
  surrogate: { min: 15000, max: 60000 }, // the GP, when new observations arrived
  compare: { min: 3000, max: 15000 },
};
const SOURCES = ["start", "design", "model", "fallback", "safe"];
const SOURCE_COLORS = { start: "#000000", design: "#7f7f7f", model: "#1f77b4", fallback: "#d62728", safe: "#ff7f0e" };

const st = {
  runs: [],          // /api/runs
  selected: null,    // run name
  overview: null,
  points: null,
  surrogate: null,
  method: "all",
  lastLine: 0,       // episode number of the newest line shown
  pending: new Map(),// lines not shown yet, by episode number
  cursor: 0,         // episodes the points were fetched at
  epoch: null,       // the journal reading the cursor holds in
  sgInput: null,     // the observations of the surrogate shown
  charts: [],
  events: null,      // the EventSource, closed while the tab is hidden
  jobs: {},
  busyMs: 0,         // all jobs' time since t0
  t0: performance.now(),
};

// What a run's y is: "y" for the mean objective, else the objective's
// label (quantile(0.1), mean_minus_std(1)); every best-so-far and
// re-evaluated value of such a run is of it.
const objLabel = (o) => (o && o.risk && !o.risk.mean ? o.risk.objective : "y");

const $ = (sel, el = document) => el.querySelector(sel);
const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" }[c]));
function fmt(v, p = 4) {
  if (v === null || v === undefined || Number.isNaN(v)) return "–";
  if (typeof v !== "number") return esc(v);
  if (v !== 0 && (Math.abs(v) >= 1e5 || Math.abs(v) < 1e-3)) return v.toExponential(p - 1);
  return Number(v.toPrecision(p)).toString();
}
function fmtTime(s) {
  if (s === null || s === undefined) return "–";
  if (s < 90) return `${Math.round(s)} s`;
  if (s < 5400) return `${Math.round(s / 60)} min`;
  return `${(s / 3600).toFixed(1)} h`;
}
// `ctx`, a job's: the time spent waiting on the network is added to
// ctx.net (it is not the page's work), and a surrogate the server fitted
// for this ask adds its fit's time to ctx.server.
async function getJSON(url, ctx) {
  const t0 = performance.now();
  const r = await fetch(url, { cache: "no-store" });
  const text = await r.text();
  if (ctx) ctx.net += performance.now() - t0;
  // Parsed here, on the page's time.
  const body = JSON.parse(text);
  if (ctx) {
    if (r.headers.get("x-hetbo-fit") === "fitted" && typeof body.fit_ms === "number") ctx.server += body.fit_ms;
  }
  if (!r.ok) throw new Error(body.error || `${url}: HTTP ${r.status}`);
  return body;
}

// ---------- charts ----------

function chartWidth() {
  const w = document.documentElement.clientWidth || 1200;
  return Math.max(320, Math.min(600, w / 2 - 60));
}

// A chart whose DOM says what it holds: data-points counts the non-null
// values of its data series, data-series names them.
// A chart with the same series and axes as the one drawn is given the new
// data (setData) instead of being rebuilt.
function plot(el, opts, data) {
  const count = data.slice(1).reduce((n, s) => n + s.filter((v) => v !== null && v !== undefined && !Number.isNaN(v)).length, 0);
  const sig = JSON.stringify([opts.series.map((s) => s.label), (opts.axes || []).map((a) => a.label), opts.scales || null]);
  if (el._uplot && el._sig === sig && el.isConnected && el.contains(el._uplot.root)) {
    el._uplot.setData(data);
    el.dataset.points = String(count);
    return el._uplot;
  }
  if (el._uplot) { el._uplot.destroy(); st.charts = st.charts.filter((c) => c !== el._uplot); }
  el.innerHTML = "";
  el._sig = sig;
  el.dataset.points = String(count);
  el.dataset.series = opts.series.slice(1).map((s) => s.label).join("|");
  const o = Object.assign({ width: chartWidth(), height: 260, legend: { live: false } }, opts);
  o.scales = Object.assign({ x: { time: false } }, opts.scales || {});
  o.scales.x.time = false;
  const u = new uPlot(o, data, el);
  // The ±2 std bands' edges are series too; the legend names the curves.
  const edges = new Set(opts.series.filter((x) => x.edge).map((x) => x.label));
  for (const row of el.querySelectorAll(".u-legend .u-series")) if (edges.has(row.textContent.trim())) row.style.display = "none";
  st.charts.push(u);
  el._uplot = u;
  return u;
}
const line = (label, color, extra = {}) => Object.assign({ label, stroke: color, width: 1.6, spanGaps: true, points: { show: false } }, extra);
const dots = (label, color, size = 6) => ({ label, stroke: color, fill: color, paths: () => null, points: { show: true, size, fill: color, stroke: color } });
const band = (label, color) => ({ label, edge: true, stroke: color + "55", width: 0.5, spanGaps: true, points: { show: false } });

function axes(xl, yl, xlog) {
  return [{ label: xl, values: xlog ? (u, v) => v.map((x) => fmt(x, 2)) : undefined }, { label: yl, size: 70 }];
}

// Sort rows of [x, ...ys] by x (uPlot wants ascending x).
function columns(rows, n) {
  rows.sort((a, b) => a[0] - b[0]);
  const cols = [];
  for (let i = 0; i < n; i++) cols.push(rows.map((r) => (r[i] === undefined ? null : r[i])));
  return cols;
}

// ---------- heatmaps (2-D): a plain canvas ----------

function heatColor(t) {
  // viridis-like ramp
  const stops = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
  t = Math.max(0, Math.min(1, t)) * (stops.length - 1);
  const i = Math.min(stops.length - 2, Math.floor(t)), f = t - i;
  const c = stops[i].map((a, k) => Math.round(a + f * (stops[i + 1][k] - a)));
  return `rgb(${c[0]},${c[1]},${c[2]})`;
}

function heatmap(el, title, xs, ys, values, pts, opts) {
  const nx = xs.length, ny = ys.length, W = 300, H = 240, pad = 40;
  const finite = values.filter((v) => v !== null && Number.isFinite(v));
  const tr = (v) => (opts.log ? Math.log10(Math.max(v, 1e-300)) : v);
  const lo = Math.min(...finite.map(tr)), hi = Math.max(...finite.map(tr));
  const wrap = document.createElement("div");
  wrap.className = "heat";
  wrap.dataset.cells = String(finite.length);
  wrap.dataset.points = String(pts.length);
  wrap.innerHTML = `<div class="note">${esc(title)} <span>[${fmt(opts.log ? 10 ** lo : lo)} … ${fmt(opts.log ? 10 ** hi : hi)}]</span></div>`;
  const cv = document.createElement("canvas");
  cv.width = W + pad; cv.height = H + pad;
  wrap.appendChild(cv);
  el.appendChild(wrap);
  const ctx = cv.getContext("2d");
  const cw = W / nx, ch = H / ny;
  for (let j = 0; j < ny; j++) for (let i = 0; i < nx; i++) {
    const v = values[j * nx + i];
    ctx.fillStyle = v === null || !Number.isFinite(v) ? "#eee" : heatColor(hi > lo ? (tr(v) - lo) / (hi - lo) : 0.5);
    ctx.fillRect(pad + i * cw, (ny - 1 - j) * ch, cw + 0.5, ch + 0.5);
  }
  const sx = opts.xlog ? Math.log10 : (v) => v, sy = opts.ylog ? Math.log10 : (v) => v;
  const x0 = sx(xs[0]), x1 = sx(xs[nx - 1]), y0 = sy(ys[0]), y1 = sy(ys[ny - 1]);
  ctx.strokeStyle = "#fff"; ctx.fillStyle = "#000";
  for (const p of pts) {
    const px = pad + ((sx(p[0]) - x0) / (x1 - x0 || 1)) * W, py = H - ((sy(p[1]) - y0) / (y1 - y0 || 1)) * H;
    ctx.beginPath(); ctx.arc(px, py, 3, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
  }
  ctx.fillStyle = "#333"; ctx.font = "11px sans-serif";
  ctx.fillText(`${opts.xl}: ${fmt(xs[0], 3)} … ${fmt(xs[nx - 1], 3)}`, pad, H + 16);
  ctx.save(); ctx.translate(12, H); ctx.rotate(-Math.PI / 2);
  ctx.fillText(`${opts.yl}: ${fmt(ys[0], 3)} … ${fmt(ys[ny - 1], 3)}`, 0, 0); ctx.restore();
}

// ---------- nav ----------

function renderNav() {
  const nav = $("#runs");
  const bs = nav.querySelectorAll("button");
  // The same runs: only their state and count change.
  if (bs.length === st.runs.length && st.runs.every((r, i) => bs[i].dataset.run === r.name)) {
    st.runs.forEach((r, i) => {
      bs[i].classList.toggle("sel", r.name === st.selected);
      const b = bs[i].querySelector(".badge"), e = bs[i].querySelector(".eps");
      if (b.textContent !== r.state) { b.textContent = r.state; b.className = `badge ${r.state}`; }
      if (e.textContent !== String(r.episodes)) e.textContent = String(r.episodes);
    });
    return;
  }
  nav.innerHTML = st.runs.map((r) =>
    `<button data-run="${esc(r.name)}" class="${r.name === st.selected ? "sel" : ""}">${esc(r.name)} <span class="badge ${r.state}">${esc(r.state)}</span> <span class="eps">${r.episodes}</span></button>`).join("");
  for (const b of nav.querySelectorAll("button")) b.onclick = () => { location.hash = "run=" + encodeURIComponent(b.dataset.run); };
}

// ---------- one run ----------

function runSkeleton(name) {
  $("#run").innerHTML = `
  <h2 id="run-title">${esc(name)}</h2>
  <div id="status"></div>
  <h3>Methods</h3><div id="methods"></div>
  <div class="charts">
    <div><h3>Best so far, with the re-evaluated recommendations</h3><div class="chart" id="chart-best"></div></div>
    <div><h3>Evaluated points (y ± the replicates' spread, by source)</h3><div class="chart" id="chart-points"></div></div>
  </div>
  <div id="grid"></div>
  <h3>GP mean and learnt noise σ<sub>ν</sub> over the search space</h3>
  <div>model of: <select id="method-pick"></select> <span class="note" id="surrogate-model"></span></div>
  <div id="surrogate"><p class="note">fitting…</p></div>
  <h3>Latest journal lines</h3>
  <div class="scroll"><table id="lines"><thead><tr><th>#</th><th class="l">method</th><th>seed</th><th>iter</th><th>point</th><th>rep</th><th class="l">x</th><th>return</th><th class="l">source</th><th>wall s</th></tr></thead><tbody></tbody></table></div>
  <h3>Evaluated points (newest 100)</h3>
  <div class="scroll"><table id="points-table"><thead></thead><tbody></tbody></table></div>
  <h3>Fit failures</h3><div id="fit-failures"></div>
  <h3>Cost path</h3><div id="cost-path" class="note"></div>`;
  // The line table is redrawn only while some of it is on screen: on a
  // fast run it is the page's costliest redraw, and nobody reads it
  // scrolled away. Scrolled to, it is brought up to date at once.
  if (st.linesSeen) st.linesSeen.disconnect();
  st.linesInView = false;
  st.linesSeen = new IntersectionObserver((es) => {
    st.linesInView = es.some((e) => e.isIntersecting);
    if (st.linesInView) want("live");
  });
  st.linesSeen.observe($("#lines"));
}

function renderStatus(o) {
  const el = $("#status");
  if (o.state === "not_a_run" || o.state === "broken") {
    el.innerHTML = `<p class="error" id="run-message">${esc(o.message)}</p>`;
    for (const id of ["#methods", "#chart-best", "#chart-points", "#surrogate", "#fit-failures", "#cost-path"]) { const e = $(id); if (e) e.innerHTML = ""; }
    return false;
  }
  const s = o.spec;
  const pct = Math.round(1000 * o.progress) / 10;
  let h = `<p><span class="badge ${o.state}" id="state">${esc(o.state)}</span>
    <b>${esc(s.name)}</b> (${esc(s.kind)}, plant ${esc(s.plant)}, ${s.methods.length} method(s) × ${s.seeds} seed(s), ${s.iterations} iterations × ${s.batch} point(s) × ${s.episodes} episode(s) of ${s.steps} steps)</p>
    <p><span class="bar"><span style="width:${pct}%"></span></span> <span id="progress">${o.episodes} / ${o.total} episodes (${pct} %)</span>
    · ETA <span id="eta">${o.state === "done" ? "done" : fmtTime(o.eta_s)}</span> <span class="note">(${esc(o.eta_basis)})</span></p>
    <p class="note">search space: ${s.dims.map((d) => `${esc(d.name)} ∈ [${fmt(d.lo)}, ${fmt(d.hi)}]${d.log ? " log" : ""}`).join(", ")} · files: ${o.files.map(esc).join(", ") || "journal only"} · ${esc(o.dir)}</p>`;
  if (o.risk) {
    const r = o.risk;
    if (!r.mean) h += `<p id="objective">objective: <b>${esc(r.objective_text)}</b> (<code>${esc(r.objective)}</code>): every best-so-far and re-evaluated value below is of it, and the points chart shows it beside each point's mean</p>`;
    if (r.safety) h += `<p id="safety">safety: an episode with return below <b>${fmt(r.safety.min_return)}</b> is a failure; ${r.safety.enforced ? `proposals predicted to fail with probability above ${fmt(r.safety.probability)} are refused` : "failures are counted, nothing is refused (probability 1)"}</p>`;
  }
  if (o.torn) h += `<p class="warn" id="torn">${esc(o.torn)}</p>`;
  if (o.cost_switches && o.cost_switches.length) h += `<p class="warn" id="cost-switch">the traced cost was switched to the per-state path: ${o.cost_switches.map(esc).join("; ")}</p>`;
  if (o.workers_lost.length) h += `<p class="warn">${o.workers_lost.length} worker(s) lost: ${o.workers_lost.map((w) => esc(`${w.plant}: ${w.reason}`)).join("; ")}</p>`;
  el.innerHTML = h;
  return true;
}

function renderMethods(o) {
  const sum = o.summary;
  const per = Object.fromEntries(o.per_method.map((m) => [m.method, m]));
  const obj = objLabel(o);
  const safety = o.risk && o.risk.safety;
  const fails = Object.fromEntries(((o.risk && o.risk.failures) || []).map((f) => [f.method, f]));
  const rows = sum.methods.map((m) => {
    const re = m.reevaluated.length ? m.reevaluated[m.reevaluated.length - 1] : null;
    // `safe` asks exist only with safety: listed where there are some.
    const src = SOURCES.filter((s) => s !== "safe" || m.sources[s]).map((s) => `${s} ${m.sources[s] || 0}`).join(", ");
    const f = fails[m.method];
    const failCell = !safety ? "" : `<td class="failures" data-total="${f ? f.total : 0}">${f ? `${f.total} (per seed: ${f.per_seed.join(", ") || "–"})` : "0"}</td>`;
    return `<tr><td class="l">${esc(m.method)}</td><td>${per[m.method].episodes} / ${per[m.method].total}</td><td>${m.seeds.length}</td>
      <td>${fmt(m.mean_best_y)} ± ${fmt(m.std_best_y, 2)}</td>
      <td>${re ? `${fmt(re.mean)} ± ${fmt(1.96 * re.se, 2)} (after ${re.checkpoint}, ${re.seeds} seeds)` : "–"}</td>
      <td class="l">${src}</td><td>${m.fit_failures}</td>${failCell}</tr>`;
  }).join("");
  const failHead = safety ? `<th>failed tuning episodes (return &lt; ${fmt(safety.min_return)}; total, per seed)</th>` : "";
  let h = `<table id="methods-table"><thead><tr><th class="l">method</th><th>episodes</th><th>seeds</th><th>best ${esc(obj)} (mean ± std over seeds)</th><th>re-evaluated ${obj === "y" ? "" : esc(obj) + " "}(±1.96 s.e.)</th><th class="l">points by source</th><th>fit failures</th>${failHead}</tr></thead><tbody>${rows}</tbody></table>`;
  if (sum.best) h += `<p class="note">best observation: ${esc(sum.best.method)} seed ${sum.best.seed}, x = (${sum.best.x.map((v) => fmt(v)).join(", ")}), ${sum.best.score !== undefined && sum.best.score !== null ? `${esc(obj)} = ${fmt(sum.best.score)} (mean ${fmt(sum.best.y)}, spread ${fmt(sum.best.std, 3)})` : `y = ${fmt(sum.best.y)} (spread ${fmt(sum.best.std, 3)})`}: observed y rises with the noise, the re-evaluated score does not.</p>`;
  $("#methods").innerHTML = h;
}

function renderBest(o) {
  const el = $("#chart-best");
  const ms = o.summary.methods;
  if (o.spec.kind === "grid") { el.innerHTML = `<p class="note">a grid run: no best-so-far curve (see the Q1 spread below)</p>`; return; }
  const n = Math.max(0, ...ms.map((m) => m.curve_mean.length), ...ms.flatMap((m) => m.reevaluated.map((c) => c.checkpoint)));
  if (n === 0) { el.innerHTML = `<p class="note">no iteration complete yet</p>`; el.dataset.points = "0"; return; }
  const xs = Array.from({ length: n }, (_, i) => i + 1);
  const series = [{ label: "iteration" }], data = [xs], bands = [];
  const obj = objLabel(o);
  ms.forEach((m, k) => {
    const c = COLORS[k % COLORS.length];
    const at = (arr) => xs.map((_, i) => (i < arr.length ? arr[i] : null));
    const mean = at(m.curve_mean), sd = at(m.curve_std);
    series.push(line(`${m.method} best ${obj}`, c));
    data.push(mean);
    series.push(band(`${m.method} +2 std`, c)); data.push(mean.map((v, i) => (v === null ? null : v + 2 * sd[i])));
    series.push(band(`${m.method} −2 std`, c)); data.push(mean.map((v, i) => (v === null ? null : v - 2 * sd[i])));
    bands.push({ series: [data.length - 2, data.length - 1], fill: c + "22" });
    if (m.reevaluated.length) {
      const re = xs.map(() => null);
      for (const cp of m.reevaluated) re[cp.checkpoint - 1] = cp.mean;
      series.push(dots(obj === "y" ? `${m.method} re-evaluated` : `${m.method} re-evaluated ${obj}`, c, 9)); data.push(re);
    }
  });
  plot(el, { series, bands, axes: axes("iteration", `best ${obj}`) }, data);
}

// The points chart's columns, kept between redraws: the points that
// changed (new ones, or older ones with another replicate) are written at
// their index, the rest stays.
function pointColumns(p, changed) {
  const pts = p.points;
  const srcs = SOURCES.filter((s) => pts.some((q) => q.source === s));
  const cols = [(q, i) => i + 1, ...srcs.map((s) => (q) => (q.source === s ? q.y : null))];
  if (p.objective && p.objective !== "mean") cols.push((q) => q.score);
  if (p.min_return !== null && p.min_return !== undefined) cols.push(() => p.min_return);
  const key = srcs.join("|") + "/" + cols.length;
  let c = st.pointCols;
  if (!c || c.key !== key || !changed) {
    c = st.pointCols = { key, srcs, data: cols.map(() => []) };
    changed = pts.map((_, i) => i);
  }
  for (const i of changed) cols.forEach((f, k) => { c.data[k][i] = f(pts[i], i); });
  return c;
}

function renderPoints(p, o, changed) {
  const el = $("#chart-points");
  const pts = p.points;
  if (!pts.length) {
    if (el._uplot) { el._uplot.destroy(); st.charts = st.charts.filter((c) => c !== el._uplot); el._uplot = null; }
    el.innerHTML = `<p class="note">no evaluated point yet</p>`; el.dataset.points = "0";
  }
  else {
    const c = pointColumns(p, changed);
    const series = [{ label: "point" }], data = c.data;
    for (const s of c.srcs) series.push(dots(s, SOURCE_COLORS[s], 5));
    // A risk objective: each point's statistic of its episodes, the
    // bad-day value the tuner aims at, beside its mean; the safety bound.
    if (p.objective && p.objective !== "mean") series.push(dots(`${p.objective} of the episodes`, "#9467bd", 7));
    if (p.min_return !== null && p.min_return !== undefined) series.push(line(`min_return ${fmt(p.min_return)}`, "#d62728", { dash: [6, 4], width: 1.2 }));
    // The points as they are when drawn (the array grows in place).
    const whiskers = (u) => {
      const ctx = u.ctx; ctx.save(); ctx.strokeStyle = "rgba(0,0,0,0.3)"; ctx.lineWidth = 1;
      (st.points ? st.points.points : pts).forEach((q, i) => {
        if (q.n < 2) return;
        const x = u.valToPos(i + 1, "x", true);
        ctx.beginPath(); ctx.moveTo(x, u.valToPos(q.y - q.std, "y", true)); ctx.lineTo(x, u.valToPos(q.y + q.std, "y", true)); ctx.stroke();
      });
      ctx.restore();
    };
    plot(el, { series, hooks: { draw: [whiskers] }, axes: axes(`evaluated point (journal order; whisker ±1 std of ${p.episodes_per_point} episodes)`, p.objective && p.objective !== "mean" ? `return: mean, ${p.objective}` : "y = mean return") }, data);
  }
  const dims = p.dims.map((d) => d.name);
  const risky = p.objective && p.objective !== "mean";
  $("#points-table thead").innerHTML = `<tr><th class="l">method</th><th>seed</th><th>iter</th>${dims.map((d) => `<th>${esc(d)}</th>`).join("")}<th>${risky ? "mean" : "y"}</th>${risky ? `<th>${esc(p.objective)}</th>` : ""}<th>std</th><th>n</th><th>min</th><th>max</th><th class="l">source</th></tr>`;
  const newest = pts.slice(-100).reverse();
  $("#points-table tbody").innerHTML = newest.map((q) => `<tr><td class="l">${esc(q.method)}</td><td>${q.seed}</td><td>${q.iter}</td>${q.x.map((v) => `<td>${fmt(v)}</td>`).join("")}<td>${fmt(q.y)}</td>${risky ? `<td>${fmt(q.score)}</td>` : ""}<td>${fmt(q.std, 3)}</td><td>${q.n}</td><td>${fmt(q.min)}</td><td>${fmt(q.max)}</td><td class="l">${esc(q.source)}</td></tr>`).join("");
}

function renderGrid(o, p) {
  const el = $("#grid");
  if (o.spec.kind !== "grid") { el.innerHTML = ""; return; }
  const h = o.summary.heteroscedasticity;
  let html = `<h3>Q1: the return's spread across the grid</h3>`;
  if (!h) html += `<p class="note" id="q1">no test yet: needs at least two cells with two or more episodes</p>`;
  else html += `<p id="q1"><b>${esc(h.verdict)}</b>: Brown–Forsythe F = ${fmt(h.brown_forsythe.f)} (p = ${fmt(h.brown_forsythe.p, 3)}), Levene F = ${fmt(h.levene.f)} (p = ${fmt(h.levene.p, 3)}) over ${h.cells} cells, ${h.episodes} episodes; per-cell std ${fmt(h.std_min, 3)} … ${fmt(h.std_max, 3)} (ratio ${fmt(h.std_ratio, 3)}; top half ${fmt(h.top_half_std_ratio, 3)})</p>`;
  el.innerHTML = html;
  if (p.dims.length === 2 && p.points.length) {
    const ax = (k) => [...new Set(p.points.map((q) => q.x[k]))].sort((a, b) => a - b);
    const xs = ax(0), ys = ax(1);
    const mean = new Array(xs.length * ys.length).fill(null), sd = mean.slice();
    for (const q of p.points) {
      const i = xs.indexOf(q.x[0]), j = ys.indexOf(q.x[1]);
      mean[j * xs.length + i] = q.y;
      if (q.n > 1) sd[j * xs.length + i] = q.std;
    }
    const box = document.createElement("div"); box.id = "grid-spread"; el.appendChild(box);
    const opt = { xl: p.dims[0].name, yl: p.dims[1].name, xlog: p.dims[0].log, ylog: p.dims[1].log };
    heatmap(box, "measured mean return per cell", xs, ys, mean, [], opt);
    heatmap(box, "std of one episode's return per cell (log colour)", xs, ys, sd, [], Object.assign({ log: true }, opt));
  }
}

function renderSurrogate(sg, p, o) {
  const el = $("#surrogate");
  $("#surrogate-model").textContent = sg.model + (sg.notes.length ? " — " + sg.notes.join("; ") : "");
  el.innerHTML = "";
  if (!sg.slices) { el.innerHTML = `<p class="note">nothing to fit yet</p>`; return; }
  const mine = p.points.filter((q) => sg.method === "all" || q.method === sg.method);
  const charts = document.createElement("div"); charts.className = "charts"; el.appendChild(charts);
  const more = sg.slices.length > 1 ? " (others at the best point)" : "";
  for (const sl of sg.slices) {
    const d = sl.dim, h = sl.heteroscedastic, m = sl.homoscedastic;
    // GP slice and the observations along this dimension, on one x axis.
    const rows = sl.x.map((x, i) => [x, h ? h.mean[i] : null, h ? h.hi[i] : null, h ? h.lo[i] : null, m ? m.mean[i] : null, null]);
    for (const q of mine) rows.push([q.x[d], null, null, null, null, q.y]);
    const cols = columns(rows, 6);
    const div = document.createElement("div");
    div.innerHTML = `<div class="note">GP along ${esc(sl.name)}${more}</div><div class="chart" id="chart-gp-${d}"></div>`;
    charts.appendChild(div);
    const series = [{ label: sl.name }, line("hetero mean", COLORS[0]), band("hetero +2σ", COLORS[0]), band("hetero −2σ", COLORS[0]), line("homo mean", COLORS[1], { dash: [5, 4] }), dots("observed y", "#000", 4)];
    plot($(`#chart-gp-${d}`, div), { series, bands: [{ series: [2, 3], fill: COLORS[0] + "22" }], scales: { x: { time: false, distr: sl.log ? 3 : 1 } }, axes: axes(sl.name, "expected return", sl.log) }, cols);
    // σ_ν along this dimension, with the measured spread at each point.
    const nrows = sl.x.map((x, i) => [x, h ? h.noise[i] : null, m ? m.noise[i] : null, null]);
    for (const q of mine) if (q.n > 1) nrows.push([q.x[d], null, null, q.std]);
    const ncols = columns(nrows, 4);
    const nd = document.createElement("div");
    nd.innerHTML = `<div class="note">learnt σ<sub>ν</sub> of one episode along ${esc(sl.name)}${more}</div><div class="chart" id="chart-noise-${d}"></div>`;
    charts.appendChild(nd);
    plot($(`#chart-noise-${d}`, nd), { series: [{ label: sl.name }, line("σ_ν hetero", COLORS[0]), line("σ_ν homo", COLORS[1], { dash: [5, 4] }), dots("measured std", "#000", 4)], scales: { x: { time: false, distr: sl.log ? 3 : 1 } }, axes: axes(sl.name, "σ_ν (return)", sl.log) }, ncols);
  }
  if (sg.heatmap) {
    const hm = document.createElement("div"); hm.id = "heatmaps"; el.appendChild(hm);
    const dims = o.spec.dims;
    const opt = { xl: dims[0].name, yl: dims[1].name, xlog: dims[0].log, ylog: dims[1].log };
    const pts = mine.map((q) => q.x);
    heatmap(hm, "heteroscedastic GP mean", sg.heatmap.x, sg.heatmap.y, sg.heatmap.mean, pts, opt);
    heatmap(hm, "learnt σ_ν (log colour)", sg.heatmap.x, sg.heatmap.y, sg.heatmap.noise, pts, Object.assign({ log: true }, opt));
  }
  // The noise the models learnt against what the replicates measured.
  const nvm = sg.noise_vs_measured || {};
  const rows = [];
  for (const [k, name] of [[1, "heteroscedastic"], [2, "homoscedastic"]]) for (const pr of nvm[name] || []) { const r = [pr[0], null, null, null]; r[k] = pr[1]; rows.push(r); }
  const div = document.createElement("div");
  div.innerHTML = `<div class="note">learnt σ<sub>ν</sub> against the std measured at each point (on the diagonal: the noise is right)</div><div class="chart" id="chart-noise-measured"></div>`;
  charts.appendChild(div);
  if (rows.length) {
    const hi = Math.max(...rows.flatMap((r) => [r[0], r[1] || 0, r[2] || 0]));
    rows.push([0, null, null, 0], [hi, null, null, hi]);
    plot($("#chart-noise-measured", div), { series: [{ label: "measured std" }, dots("hetero σ_ν", COLORS[0], 5), dots("homo σ_ν", COLORS[1], 5), line("equal", "#999", { dash: [3, 3] })], axes: axes("measured std", "learnt σ_ν") }, columns(rows, 4));
  } else $("#chart-noise-measured", div).innerHTML = `<p class="note">needs points with replicates and a fitted GP</p>`;
}

// The cells of a journal line in the line table, and the row's tooltip
// for x (the table shows it rounded).
function lineCells(e) {
  const src = `${e.source}${e.reeval !== null && e.reeval !== undefined ? " (re-evaluation)" : ""}${e.replay ? " (replay)" : ""}`;
  return [String(e.n), e.method, String(e.seed), String(e.iter), String(e.point), String(e.rep), `(${e.x.map((v) => fmt(v)).join(", ")})`, fmt(e.return), src, fmt(e.wall_s, 3)];
}
const LINE_LEFT = new Set([1, 6, 8]);

function lineRow(e, fresh) {
  const c = lineCells(e);
  return `<tr data-n="${e.n}" class="${fresh ? "fresh" : ""}">${c.map((v, i) => `<td${LINE_LEFT.has(i) ? ' class="l"' : ""}${i === 6 ? ` title="${esc(e.x.join(", "))}"` : ""}>${esc(v)}</td>`).join("")}</tr>`;
}

// The newest 200 lines, newest first. A few new lines (a slow run) are
// inserted on top and as many dropped below. Many (a fast run brings more
// than the table in a second) are written into the rows already there,
// cell by cell: replacing the 200 rows' HTML took about four times as long
// to the next frame drawn (scripts/bench/dashboard_bench.py table).
function addLines(lines, fresh) {
  const tb = $("#lines tbody");
  if (!tb) return;
  const add = lines.filter((e) => e.n > st.lastLine);
  if (!add.length) return;
  st.lastLine = add[add.length - 1].n;
  for (const r of tb.querySelectorAll("tr.fresh")) r.classList.remove("fresh");
  if (add.length < 50) {
    tb.insertAdjacentHTML("afterbegin", add.slice().reverse().map((e) => lineRow(e, fresh)).join(""));
    while (tb.rows.length > 200) tb.deleteRow(tb.rows.length - 1);
    return;
  }
  // The rows kept from before (below the new ones), then the new, newest first.
  const keep = [...tb.rows].slice(0, Math.max(0, 200 - add.length)).map((r) => ({ n: +r.dataset.n, cells: [...r.cells].map((c) => c.textContent), title: r.cells[6] ? r.cells[6].title : "", fresh: false }));
  const rows = add.slice(-200).reverse().map((e) => ({ n: e.n, cells: lineCells(e), title: e.x.join(", "), fresh })).concat(keep).slice(0, 200);
  while (tb.rows.length < rows.length) tb.insertAdjacentHTML("beforeend", `<tr>${Array.from({ length: 10 }, (_, i) => `<td${LINE_LEFT.has(i) ? ' class="l"' : ""}></td>`).join("")}</tr>`);
  rows.forEach((w, i) => {
    const r = tb.rows[i];
    r.dataset.n = w.n;
    r.className = w.fresh ? "fresh" : "";
    w.cells.forEach((v, k) => { if (r.cells[k].textContent !== v) r.cells[k].textContent = v; });
    if (r.cells[6].title !== w.title) r.cells[6].title = w.title;
  });
}

function renderFits(o) {
  const f = o.fit_failures;
  $("#fit-failures").innerHTML = f.length
    ? `<table id="fits-table"><thead><tr><th class="l">method</th><th>seed</th><th>iter</th><th class="l">reason (the ask was a fallback point)</th></tr></thead><tbody>${f.map((x) => `<tr><td class="l">${esc(x.method)}</td><td>${x.seed}</td><td>${x.iter}</td><td class="l">${esc(x.reason)}</td></tr>`).join("")}</tbody></table>`
    : `<p class="note" id="fits-none">none: every model-based ask had its model.</p>`;
  const cp = $("#cost-path");
  const kind = o.cost_path_traced === true ? "traced: the Lua cost compiled into a program evaluated in Rust"
    : o.cost_path_traced === false ? "per state in LuaJIT" : null;
  let h = kind ? `<p id="cost-path-kind"><b>${esc(kind)}</b></p>` : "";
  h += `<p id="cost-path-text">${esc(o.cost_path)}</p>`;
  if (o.cost_switches && o.cost_switches.length) h += `<p class="warn">switched to the per-state path during the run: ${o.cost_switches.map(esc).join("; ")}</p>`;
  cp.innerHTML = h;
}

function methodPicker(o) {
  const sel = $("#method-pick");
  const opts = ["all", ...o.spec.methods];
  if (sel.options.length !== opts.length) {
    sel.innerHTML = opts.map((m) => `<option value="${esc(m)}">${esc(m === "all" ? "all methods' points" : m)}</option>`).join("");
    sel.value = st.method;
    sel.onchange = () => { st.method = sel.value; st.sgInput = null; runNow("surrogate"); };
  }
}

// ---------- jobs under the budget ----------

// Resolves after the microtasks (uPlot draws in one) and a layout.
function settled() {
  return new Promise((res) => {
    const ch = new MessageChannel();
    ch.port1.onmessage = () => { void document.body.offsetHeight; res(); };
    ch.port2.postMessage(0);
  });
}

const hidden = () => document.visibilityState === "hidden";

function job(name) {
  if (!st.jobs[name]) st.jobs[name] = { due: false, urgent: false, waiters: [], timer: null, running: false, last: -Infinity, cost: 0, runs: 0, busy: 0 };
  return st.jobs[name];
}

// The spacing rule: cost / SHARE, within the job's floor and bound.
function gap(name) {
  const j = job(name), b = JOBS[name];
  return Math.min(b.max, Math.max(b.min, j.cost / SHARE));
}

// Something new for `name`: it runs once its gap since the last run is over.
function want(name) {
  const j = job(name);
  j.due = true;
  schedule(name);
}

function schedule(name) {
  const j = job(name);
  if (j.timer || j.running || !j.due || hidden()) return;
  const wait = j.urgent ? 0 : Math.max(0, j.last + gap(name) - performance.now());
  j.timer = setTimeout(() => { j.timer = null; runJob(name); }, wait);
}

// Runs `name` now, whatever its gap (a page being opened, a method
// picked), or right after the run under way; resolves once it has run.
function runNow(name) {
  const j = job(name);
  if (j.timer) { clearTimeout(j.timer); j.timer = null; }
  j.due = true; j.urgent = true;
  const done = new Promise((res) => j.waiters.push(res));
  if (!j.running) runJob(name);
  return done;
}

const JOB_FN = {};

async function runJob(name) {
  const j = job(name);
  if (j.running || hidden()) return;
  const waiters = j.waiters;
  j.due = false; j.urgent = false; j.waiters = []; j.running = true;
  const t0 = performance.now(), ctx = { net: 0, server: 0 };
  try { await JOB_FN[name](ctx); } catch (e) { showError(e); }
  await settled();
  const t1 = performance.now(), dt = Math.max(0, t1 - t0 - ctx.net) + ctx.server;
  // A moving mean: one slow run (a GC) does not stall a job. The first
  // run, the page's first drawing (script compiled, whole page laid out),
  // says little of the next ones: it does not count.
  j.cost = j.runs > 1 ? 0.6 * j.cost + 0.4 * dt : j.runs === 1 ? dt : 0;
  j.runs += 1; j.busy += dt; j.last = t1; j.running = false;
  st.busyMs += dt;
  for (const w of waiters) w();
  // What the page costs, for the tests and the overhead bench.
  const b = document.body.dataset;
  b.busy = (st.busyMs / Math.max(1, t1 - st.t0)).toFixed(5);
  b.jobs = Object.entries(st.jobs).map(([k, v]) => `${k}:${v.runs}:${v.busy.toFixed(1)}:${Math.round(gap(k))}`).join(" ");
  schedule(name);
}

// Pause while hidden: no job runs and the event stream is closed; on
// showing again, everything due catches up once.
document.addEventListener("visibilitychange", () => {
  if (hidden()) { if (st.events) { st.events.close(); st.events = null; } return; }
  if (!st.events && st.started) connect();
  for (const name of Object.keys(JOBS)) if (job(name).due) schedule(name);
});

// ---------- one run, followed ----------

const runUrl = (name, tail = "") => `/api/runs/${encodeURIComponent(name)}${tail}`;

JOB_FN.overview = async (ctx) => {
  const name = st.selected;
  if (!name) return;
  const o = await getJSON(runUrl(name), ctx);
  if (name !== st.selected) return;
  st.overview = o;
  if (!renderStatus(o)) return;
  renderMethods(o);
  renderFits(o);
  methodPicker(o);
  renderBest(o);
  mergeLines(o.recent);
  if (st.points) renderGrid(o, st.points);
  want("live");
};

JOB_FN.points = async (ctx) => {
  const name = st.selected;
  if (!name) return;
  const epoch = st.epoch === null ? "" : `&epoch=${st.epoch}`;
  const d = await getJSON(runUrl(name, `/points/since?episodes=${st.cursor}${epoch}`), ctx);
  if (name !== st.selected) return;
  if (d.state === "not_a_run" || d.state === "broken") { st.points = null; return; }
  if (d.reset || !st.points) {
    st.points = Object.assign({}, d, { points: [] });
    st.pointCols = null;
  }
  const pts = st.points.points, changed = [];
  for (const q of d.points) { pts[q.i] = q; changed.push(q.i); }
  st.cursor = d.episodes; st.epoch = d.epoch;
  // Every point numbered, none missing: else the cursor is not to be
  // trusted, and the next run fetches them all.
  let whole = pts.length === d.count && changed.length === new Set(changed).size;
  for (let i = 0; whole && i < pts.length; i++) whole = !!pts[i]; // `some` would skip holes
  if (!whole) {
    st.cursor = 0; st.epoch = null; st.points = null;
    want("points");
    return;
  }
  if (!changed.length && st.pointsDrawn) return;
  st.pointsDrawn = true;
  renderPoints(st.points, st.overview, d.reset ? null : changed);
  if (st.overview && st.overview.spec) renderGrid(st.overview, st.points);
  if (surrogateInput() !== st.sgInput) want("surrogate");
};

// The observations a surrogate of the picked method is fitted on, as
// the server counts them: points and their episodes.
function surrogateInput() {
  if (!st.points) return null;
  let n = 0, r = 0;
  for (const q of st.points.points) if (st.method === "all" || q.method === st.method) { n += 1; r += q.n; }
  return `${st.method}/${n}/${r}`;
}

JOB_FN.surrogate = async (ctx) => {
  const name = st.selected;
  if (!name || !st.overview || !st.overview.spec || !st.points) return;
  const want_ = surrogateInput();
  if (want_ === st.sgInput && st.surrogate) return;
  try {
    const sg = await getJSON(runUrl(name, `/surrogate?method=${encodeURIComponent(st.method)}`), ctx);
    if (name !== st.selected) return;
    st.surrogate = sg;
    // A fit the server held back (fewer points, younger than its refit
    // period) is shown, and asked for again after the gap.
    st.sgInput = sg.points === undefined || sg.method !== st.method ? null : want_;
    if (sg.points !== undefined) {
      const mine = st.points.points.filter((q) => st.method === "all" || q.method === st.method).length;
      if (sg.points !== mine) { st.sgInput = null; job("surrogate").due = true; }
    }
    renderSurrogate(sg, st.points, st.overview);
  } catch (e) { $("#surrogate").innerHTML = `<p class="error">${esc(e.message)}</p>`; }
};

// New journal lines, by episode number; the newest 400 are enough for a
// table of 200.
function mergeLines(lines) {
  for (const e of lines || []) if (e.n > st.lastLine) st.pending.set(e.n, e);
  if (st.pending.size > 400) {
    const ns = [...st.pending.keys()].sort((a, b) => a - b);
    for (const n of ns.slice(0, ns.length - 400)) st.pending.delete(n);
  }
}

JOB_FN.live = async (ctx) => {
  renderNav();
  const name = st.selected;
  const r = st.runs.find((x) => x.name === name);
  if (!r || !st.overview || !st.overview.spec) return;
  let top = r.episodes;
  for (const n of st.pending.keys()) top = Math.max(top, n);
  const p = $("#progress"), o = st.overview;
  const n = Math.max(r.episodes, st.lastLine);
  if (p && o.total && !p.textContent.startsWith(`${n} / `)) p.textContent = `${n} / ${o.total} episodes (${Math.round(1000 * n / o.total) / 10} %)`;
  if (!st.linesInView) return;
  // The table shows the newest 200 lines, all of them: an event carries
  // at most 50, and a hidden tab none; the rest is fetched.
  const from = Math.max(st.lastLine, top - 200);
  let missing = false;
  for (let n = from + 1; n <= top && !missing; n++) missing = !st.pending.has(n);
  if (missing) {
    const g = await getJSON(runUrl(name, `/episodes?from=${from}`), ctx);
    if (name !== st.selected) return;
    if (st.epoch !== null && g.epoch !== st.epoch) { reload(); return; }
    mergeLines(g.lines);
  }
  const add = [...st.pending.values()].filter((e) => e.n > from).sort((a, b) => a.n - b.n);
  st.pending.clear();
  addLines(add, true);
};

JOB_FN.compare = (ctx) => loadCompare(ctx);

// The journal was read again whole (replaced, cut by a resume): the page
// starts over on it.
function reload() {
  select().catch(showError);
}


// ---------- comparison ----------

async function loadCompare(ctx) {
  if (st.runs.length < 2) { $("#compare").hidden = true; return; }
  const c = await getJSON("/api/compare", ctx);
  $("#compare").hidden = false;
  const el = $("#chart-compare");
  const n = Math.max(0, ...c.series.map((s) => s.curve_mean.length));
  if (!c.series.length || n === 0) { el.innerHTML = `<p class="note">no run has a complete iteration yet</p>`; el.dataset.points = "0"; }
  else {
    const xs = Array.from({ length: n }, (_, i) => i + 1);
    const series = [{ label: "iteration" }], data = [xs], bands = [];
    c.series.forEach((s, k) => {
      const col = COLORS[k % COLORS.length];
      const mean = xs.map((_, i) => (i < s.curve_mean.length ? s.curve_mean[i] : null));
      series.push(line(s.label, col)); data.push(mean);
      series.push(band(`${s.label} +2 std`, col)); data.push(mean.map((v, i) => (v === null ? null : v + 2 * s.curve_std[i])));
      series.push(band(`${s.label} −2 std`, col)); data.push(mean.map((v, i) => (v === null ? null : v - 2 * s.curve_std[i])));
      bands.push({ series: [data.length - 2, data.length - 1], fill: col + "18" });
    });
    plot(el, { series, bands, axes: axes("iteration", "best y") }, data);
  }
  $("#compare-table tbody").innerHTML = c.series.map((s) => {
    const re = s.reevaluated.length ? s.reevaluated[s.reevaluated.length - 1] : null;
    return `<tr><td class="l">${esc(s.run)}</td><td class="l">${esc(s.method)}</td><td>${s.seeds}</td><td>${fmt(s.mean_best_y)}</td><td>${re ? `${fmt(re.mean)} ± ${fmt(1.96 * re.se, 2)} (after ${re.checkpoint})` : "–"}</td></tr>`;
  }).join("") + c.skipped.map((s) => `<tr><td class="l">${esc(s.name)}</td><td class="l" colspan="4">not compared: ${esc(s.state)}</td></tr>`).join("");
}

// ---------- live updates ----------

function onRunEvent(ev) {
  const e = JSON.parse(ev.data);
  const r = st.runs.find((x) => x.name === e.name);
  if (!r) return;
  const changed = r.state !== e.state || r.episodes !== e.episodes;
  r.state = e.state; r.episodes = e.episodes;
  if (e.name === st.selected) {
    if (st.epoch !== null && e.epoch !== undefined && e.epoch !== st.epoch) { reload(); return; }
    mergeLines(e.lines);
    if (changed) {
      // The new lines and the progress within a second; the views
      // follow at their own budgeted pace, on what is new.
      want("live");
      want("overview");
      want("points");
    }
  } else if (changed) want("live");
  if (changed && st.runs.length > 1) want("compare");
}

function connect() {
  const es = new EventSource("/api/events");
  st.events = es;
  const live = $("#live");
  es.onopen = () => { live.textContent = "live"; live.className = "on"; };
  es.onerror = () => { live.textContent = "disconnected (retrying)"; live.className = "off"; };
  es.addEventListener("run", onRunEvent);
}

function showError(e) {
  const el = $("#status") || $("#run");
  el.insertAdjacentHTML("afterbegin", `<p class="error">${esc(e.message || e)}</p>`);
}

async function select() {
  const m = /run=([^&]+)/.exec(location.hash);
  const want_ = m ? decodeURIComponent(m[1]) : null;
  st.selected = st.runs.some((r) => r.name === want_) ? want_ : (st.runs[0] || {}).name;
  st.overview = st.points = st.surrogate = st.pointCols = null;
  st.lastLine = 0; st.method = "all"; st.cursor = 0; st.epoch = null; st.sgInput = null;
  st.pointsDrawn = false;
  st.pending.clear();
  for (const u of st.charts) u.destroy();
  st.charts = [];
  renderNav();
  runSkeleton(st.selected);
  const name = st.selected;
  // Both at once: the points are not needed to draw the status and tables.
  const pts = runNow("points");
  await runNow("overview");
  await pts;
  if (name !== st.selected) return;
  if (st.overview && st.points) renderGrid(st.overview, st.points);
  if (!document.body.dataset.ready) document.body.dataset.readyMs = String(performance.now());
  document.body.dataset.ready = "1";
  await runNow("surrogate");
}

async function main() {
  st.runs = await getJSON("/api/runs");
  window.addEventListener("hashchange", () => select().catch(showError));
  st.started = true;
  if (!hidden()) connect();
  await select();
  if (st.runs.length > 1) await runNow("compare");
  else $("#compare").hidden = true;
}

main().catch(showError);

/* sea-opt study report: linked views of one design-sweep results folder.
   Data: the JSON in #report-data (sea_opt/report/data.py). The curves of a clicked design are
   the closed forms of sea_opt.model (eqs 5, 6, 16 with B_emf), evaluated here. */
"use strict";

const NUM = (v) => (v === "inf" ? Infinity : v === "-inf" ? -Infinity
  : v === "nan" || v === null || v === undefined ? NaN : v);
const PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
  "#7f7f7f", "#bcbd22", "#17becf", "#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173",
  "#3182bd", "#e6550d", "#31a354", "#756bb1", "#636363"];
const CONFIG = { displaylogo: false, responsive: true, displayModeBar: false };
const FREQ_HZ = Array.from({ length: 400 }, (_, i) => 0.1 * Math.pow(1e4, i / 399));

// A grid index is an integer of up to 16 digits: written whole, never rounded.
function indexText(x) {
  return Number.isFinite(x) ? String(Math.round(x)) : fmt(x);
}

function fmt(x, digits = 6) {
  if (typeof x === "string") return x;
  if (x === null || x === undefined || Number.isNaN(x)) return "";
  if (!Number.isFinite(x)) return x > 0 ? "inf" : "-inf";
  return Number(x.toPrecision(digits)).toString();
}

/* Closed-loop |G_cl|, phase, |Z| and F_l,max of one design (pareto.csv columns), eqs 5, 6, 16. */
function designCurves(p) {
  const m = p.m_m, b = p.b_m, k = p.k_s, Kp = p.K_p, Kd = p.K_d, Fs = p.F_sat, Vs = p.V_sat;
  const wn = Math.sqrt(k / m);
  const Bemf = (b + Fs / Vs) * wn / k;
  const out = { f_hz: FREQ_HZ, gcl: [], phase_deg: [], z: [], lfb: [] };
  for (const f of FREQ_HZ) {
    const w = 2 * Math.PI * f;
    // s = j w: s^2 = -w^2.
    const denRe = -(m / k) * w * w + (Kp + 1), denIm = ((b + k * Kd) / k) * w;
    const numRe = Kp + 1, numIm = Kd * w;
    const d2 = denRe * denRe + denIm * denIm;
    const gRe = (numRe * denRe + numIm * denIm) / d2, gIm = (numIm * denRe - numRe * denIm) / d2;
    out.gcl.push(Math.hypot(gRe, gIm));
    out.phase_deg.push(Math.atan2(gIm, gRe) * 180 / Math.PI);
    // Z = -(m s^2 + b s)/den: numerator m w^2 - j b w.
    out.z.push(Math.hypot(m * w * w, b * w) / Math.sqrt(d2));
    const W = w / wn;
    out.lfb.push(Fs / Math.sqrt((1 - W * W) ** 2 + (Bemf * W) ** 2));
  }
  return out;
}

function main(D) {
  const U = D.rotary
    ? { force: "N m", stiff: "N m/rad", mass: "kg m²", damp: "N m s/rad", speed: "rad/s",
        f: "N_m", k: "N_m_per_rad", ms: "kg_m2", b: "N_m_s_per_rad", v: "rad_per_s" }
    : { force: "N", stiff: "N/m", mass: "kg", damp: "N s/m", speed: "m/s",
        f: "N", k: "N_per_m", ms: "kg", b: "N_s_per_m", v: "m_per_s" };
  const F = {};
  for (const c of D.columns) F[c] = D.front[c].map((v) => (typeof v === "string" && !["inf", "-inf", "nan"].includes(v) ? v : NUM(v)));
  const nFront = D.front[D.columns[0]].length;
  const col = (name) => F[name] || new Array(nFront).fill(NaN);
  const design = (r) => ({
    // the plant's stiffness: the spring in series with the transmission (older folders: k_s)
    m_m: F["m_m_" + U.ms][r], b_m: F["b_m_" + U.b][r], k_s: (F["k_effective_" + U.k] || F["k_s_" + U.k])[r],
    F_sat: F["F_sat_" + U.f][r], V_sat: F["V_sat_" + U.v][r], K_p: F.K_p[r], K_d: F.K_d_s[r],
  });
  // (motor, transmission) → colour.
  const pairKey = (m, t) => m + " / " + t;
  const pairNames = (D.pairs.length ? D.pairs.map((p) => pairKey(p[0], p[1])) : []);
  const pairIndex = new Map(pairNames.map((n, i) => [n, i]));
  const frontPair = [];
  for (let r = 0; r < nFront; r++) {
    const key = pairKey(F.motor[r], F.transmission[r]);
    if (!pairIndex.has(key)) { pairIndex.set(key, pairNames.length); pairNames.push(key); }
    frontPair.push(pairIndex.get(key));
  }
  const usedPairs = [...new Set(frontPair)];
  const colourOf = new Map(usedPairs.map((p, i) => [p, PALETTE[i % PALETTE.length]]));
  const pairColour = (p) => colourOf.get(p) || "#9ecae1";
  const cloud = D.cloud;
  const cloudIdx = cloud ? new Map(cloud.objectives.map((n, j) => [n, j])) : new Map();

  // ---- filters ------------------------------------------------------------------------
  const objs = D.objectives;
  const filters = [];
  for (const o of objs) {
    const v = col(o.column).filter(Number.isFinite);
    const j = cloudIdx.get(o.name);
    if (cloud && j !== undefined) cloud.f[j].forEach((x, i) => { if (cloud.feasible[i] && x !== null) v.push(x); });
    filters.push({ id: "obj:" + o.name, label: `${o.name.replace(/_/g, " ")} [${o.unit}]`, column: o.column,
      cloud: j, lo: Math.min(...v), hi: Math.max(...v), log: o.log && Math.min(...v) > 0, twoSided: true });
  }
  for (const g of D.margins) {
    const v = col(g).filter(Number.isFinite);
    if (!v.length) continue;
    filters.push({ id: "g:" + g, label: g + " (margin ≤, 0 = requirement)", column: g, cloud: undefined,
      lo: Math.min(...v), hi: Math.max(...v), log: false, twoSided: false });
  }
  for (const f of filters) { f.min = f.lo; f.max = f.hi; }
  const active = (f) => f.lo > f.min || f.hi < f.max;
  const frontPasses = (r) => filters.every((f) => {
    if (!active(f)) return true;
    const x = col(f.column)[r];
    if (f.twoSided) return x >= f.lo && x <= f.hi;
    return x <= f.hi;  // a margin: -inf (bound not active) passes any upper limit
  });
  const cloudPasses = (i) => filters.every((f) => {
    if (!active(f)) return true;
    if (!f.twoSided) {  // a margin: known for the feasible set when the sweep kept it
      const g = cloud.g && cloud.g[f.column];
      const x = g ? NUM(g[i]) : NaN;
      return !Number.isNaN(x) && x <= f.hi;
    }
    if (f.cloud === undefined) return false;  // no value for it (a rollout objective)
    const x = cloud.f[f.cloud][i];
    return x !== null && x >= f.lo && x <= f.hi;
  });
  const panel = document.getElementById("filters");
  const toValue = (f, u) => (f.log ? Math.pow(10, Math.log10(f.min) + u * (Math.log10(f.max) - Math.log10(f.min)))
    : f.min + u * (f.max - f.min));
  for (const f of filters) {
    const row = document.createElement("div");
    row.className = "filter";
    row.dataset.filter = f.id;
    row.innerHTML = `<div class="flabel">${f.label}</div>` +
      (f.twoSided ? `<input type="range" class="lo" min="0" max="1000" value="0" aria-label="${f.id} lower">` : "") +
      `<input type="range" class="hi" min="0" max="1000" value="1000" aria-label="${f.id} upper">` +
      `<div class="fvalue"></div>`;
    panel.appendChild(row);
    const show = () => { row.querySelector(".fvalue").textContent = f.twoSided ? `${fmt(f.lo, 4)} … ${fmt(f.hi, 4)}` : `≤ ${fmt(f.hi, 4)}`; };
    const lo = row.querySelector(".lo"), hi = row.querySelector(".hi");
    const upd = () => {
      const a = lo ? Number(lo.value) / 1000 : 0, b = Number(hi.value) / 1000;
      f.lo = a <= 0 ? f.min : toValue(f, Math.min(a, b));
      f.hi = b >= 1 ? f.max : toValue(f, Math.max(a, b));
      show(); redraw();
    };
    if (lo) lo.addEventListener("input", upd);
    hi.addEventListener("input", upd);
    show();
  }
  document.getElementById("reset").addEventListener("click", () => {
    for (const f of filters) { f.lo = f.min; f.hi = f.max; }
    panel.querySelectorAll("input.lo").forEach((e) => { e.value = 0; });
    panel.querySelectorAll("input.hi").forEach((e) => { e.value = 1000; });
    panel.querySelectorAll(".filter").forEach((e, i) => { const f = filters[i]; e.querySelector(".fvalue").textContent = f.twoSided ? `${fmt(f.lo, 4)} … ${fmt(f.hi, 4)}` : `≤ ${fmt(f.hi, 4)}`; });
    redraw();
  });

  // ---- hover text -----------------------------------------------------------------------
  const gainText = (r) => ("omega_c_hz" in F ? `ω_c ${fmt(F.omega_c_hz[r], 4)} Hz, ζ_c ${fmt(F.zeta_c[r], 3)}<br>` : "") +
    `K_p ${fmt(F.K_p[r], 4)}, K_d ${fmt(F.K_d_s[r], 4)} s`;
  const hover = [];
  for (let r = 0; r < nFront; r++) {
    let t = `<b>${F.motor[r]} / ${F.transmission[r]}</b><br>k_s ${fmt(F["k_s_" + U.k][r], 5)} ${U.stiff}<br>` + gainText(r) +
      `<br>m_m ${fmt(F["m_m_" + U.ms][r], 4)} ${U.mass}, F_sat ${fmt(F["F_sat_" + U.f][r], 4)} ${U.force}`;
    for (const o of objs) t += `<br>${o.name.replace(/_/g, " ")}: ${fmt(col(o.column)[r], 4)} ${o.unit}`;
    if ("rollout_verdict" in F) t += `<br>time domain: ${F.rollout_verdict[r]}`;
    hover.push(t + `<br><i>pareto.csv row ${r + 1}: click for details</i>`);
  }

  // ---- pairwise views -------------------------------------------------------------------
  const pairs = [];
  for (let i = 0; i < objs.length; i++) for (let j = i + 1; j < objs.length; j++) pairs.push([i, j]);
  const grid = document.getElementById("pairs");
  const state = { selected: null, pinned: null };
  const axisRange = (o, vals) => {
    const v = vals.filter((x) => Number.isFinite(x) && (!o.log || x > 0));
    if (!v.length) return undefined;
    let a = Math.min(...v), b = Math.max(...v);
    if (o.log) { a = Math.log10(a); b = Math.log10(b); }
    const pad = (b - a) * 0.06 || 0.5;
    return [a - pad, b + pad];
  };
  const views = pairs.map(([i, j], q) => {
    const div = document.createElement("div");
    div.className = "view";
    div.id = "pair-" + q;
    grid.appendChild(div);
    return { div, i, j };
  });
  function frontRows() {
    const rows = [];
    for (let r = 0; r < nFront; r++) if (frontPasses(r)) rows.push(r);
    return rows;
  }
  function cloudRows(feasible) {
    const rows = [];
    if (!cloud) return rows;
    for (let i = 0; i < cloud.pair.length; i++) if (!!cloud.feasible[i] === feasible && cloudPasses(i)) rows.push(i);
    return rows;
  }
  function drawView(v, rows, feas, infeas) {
    const ox = objs[v.i], oy = objs[v.j];
    const X = col(ox.column), Y = col(oy.column);
    const cx = cloudIdx.get(ox.name), cy = cloudIdx.get(oy.name);
    const hasCloud = cloud && cx !== undefined && cy !== undefined;
    const traces = [];
    // Hover and click belong to the front: the background clouds never take them.
    // WebGL for the background clouds (up to 10^4 points per view), SVG for the front.
    if (hasCloud) {
      traces.push({ type: "scattergl", mode: "markers", name: "infeasible (sample)", x: infeas.map((k) => cloud.f[cx][k]),
        y: infeas.map((k) => cloud.f[cy][k]), hoverinfo: "skip",
        marker: { size: 3, color: "#bbbbbb", opacity: 0.25 } });
      traces.push({ type: "scattergl", mode: "markers", name: "feasible, colour = pair",
        x: feas.map((k) => cloud.f[cx][k]), y: feas.map((k) => cloud.f[cy][k]),
        hoverinfo: "skip", marker: { size: 4, color: feas.map((k) => pairColour(cloud.pair[k])), opacity: 0.45 } });
    }
    traces.push({ type: "scatter", mode: "markers", name: `Pareto front (${rows.length} shown of ${nFront})`, uid: "front",
      x: rows.map((r) => X[r]), y: rows.map((r) => Y[r]), customdata: rows, text: rows.map((r) => hover[r]),
      hoverinfo: "text", marker: { size: 8, color: rows.map((r) => pairColour(frontPair[r])), line: { color: "#08306b", width: 1 } } });
    for (const [key, sym, name] of [["pinned", "diamond-open", "pinned"], ["selected", "star", "selected"]]) {
      const r = state[key];
      traces.push({ type: "scatter", mode: "markers", name, x: r === null ? [] : [X[r]], y: r === null ? [] : [Y[r]],
        customdata: r === null ? [] : [r], hoverinfo: "skip", marker: { size: 16, symbol: sym, color: "#000", line: { width: 2 } } });
    }
    const shapes = [], ann = [];
    for (const [o, ax] of [[ox, "x"], [oy, "y"]]) {
      if (o.requirement === null || o.requirement === undefined) continue;
      const line = { type: "line", line: { color: "#b2182b", dash: "dash", width: 1.5 } };
      if (ax === "x") Object.assign(line, { xref: "x", yref: "paper", x0: o.requirement, x1: o.requirement, y0: 0, y1: 1 });
      else Object.assign(line, { xref: "paper", yref: "y", y0: o.requirement, y1: o.requirement, x0: 0, x1: 1 });
      shapes.push(line);
      ann.push({ xref: ax === "x" ? "x" : "paper", yref: ax === "x" ? "paper" : "y", x: ax === "x" ? o.requirement : 1,
        y: ax === "x" ? 1 : o.requirement, text: `requirement ${fmt(o.requirement, 4)}`, showarrow: false,
        font: { size: 9, color: "#b2182b" }, xanchor: ax === "x" ? "left" : "right", yanchor: "bottom" });
    }
    // Axes span the front and the feasible sample: the infeasible cloud is drawn behind.
    const xs = [...X], ys = [...Y];
    if (hasCloud) cloud.feasible.forEach((ok, k) => { if (ok) { xs.push(cloud.f[cx][k]); ys.push(cloud.f[cy][k]); } });
    const axis = (o, vals) => ({ title: { text: `${o.name.replace(/_/g, " ")} [${o.unit}] (${o.sense === "min" ? "lower" : "higher"} is better)`, font: { size: 11 } },
      type: o.log ? "log" : "linear", range: axisRange(o, vals), automargin: true, nticks: 6, gridcolor: "#eee",
      dtick: o.log ? "D2" : undefined });
    const layout = { margin: { l: 60, r: 10, t: 10, b: 50 }, height: 340, showlegend: false, xaxis: axis(ox, xs), yaxis: axis(oy, ys),
      shapes, annotations: ann, hovermode: "closest", uirevision: "keep" };
    return Plotly.react(v.div, traces, layout, CONFIG);
  }
  let drawn = Promise.resolve();
  function redraw() {
    const rows = frontRows(), feas = cloudRows(true), infeas = cloudRows(false);
    state.visible = rows;
    document.getElementById("count").textContent =
      `${rows.length} of ${nFront} front designs pass the filters` + (cloud ? `; sample: ${feas.length} feasible, ${infeas.length} infeasible shown` : "");
    drawn = Promise.all(views.map((v) => drawView(v, rows, feas, infeas))).then(drawIntervals);
    return drawn;
  }

  // ---- details of one design ------------------------------------------------------------
  const detailKeys = [
    ["motor", "motor", ""], ["transmission", "transmission", ""], ["k_s_" + U.k, "k_s (spring)", U.stiff],
    ["k_effective_" + U.k, "k_effective (spring + transmission)", U.stiff],
    ["omega_c_hz", "ω_c target", "Hz"], ["zeta_c", "ζ_c target", ""], ["K_p", "K_p", "-"], ["K_d_s", "K_d", "s"],
    ["m_m_" + U.ms, "m_m", U.mass], ["b_m_" + U.b, "b_m", U.damp], ["F_sat_" + U.f, "F_sat", U.force],
    ["V_sat_" + U.v, "V_sat", U.speed], ["actuator_mass_kg", "actuator mass", "kg"], ["omega_n_hz", "ω_n", "Hz"],
    ["lfb_hz", "large-force bandwidth", "Hz"], ["cl_bandwidth_hz", "closed-loop bandwidth", "Hz"],
    ["cl_peak", "closed-loop peak", "-"], ["impedance_max_" + U.k, "max impedance", U.stiff],
    ["stiction_error_" + U.f, "stiction error", U.force], ["rollout_verdict", "time-domain verdict", ""],
    ["rollout_static_error_" + U.f, "rollout static error", U.force], ["rollout_step_overshoot", "rollout step overshoot", "-"],
  ].filter(([c]) => c in F);
  function table(r) {
    if (r === null) return "<p class='hint'>click a front design</p>";
    let h = `<table><tr><th>pareto.csv row</th><td data-key="row">${r + 1}</td><td></td></tr>` +
      `<tr><th>index</th><td data-key="index">${indexText(F.index[r])}</td><td></td></tr>`;
    for (const [c, name, unit] of detailKeys) h += `<tr><th>${name}</th><td data-key="${c}">${fmt(F[c][r])}</td><td>${unit}</td></tr>`;
    return h + "</table>";
  }
  /* The design file of a front row: the keys `sea-opt simulate --design` reads. With the
     design-file format ([design] table, rotary keys) when this sea-opt has it. */
  function designToml(r) {
    const p = design(r);
    const num = (x) => { const s = String(x); return /[.eE]/.test(s) || !Number.isFinite(x) ? s : s + ".0"; };
    const q = (x) => '"' + String(x).replace(/\\/g, "\\\\").replace(/"/g, '\\"') + '"';
    const full = D.design_format === "design-file";
    const rot = full && D.rotary;
    const k = rot ? { m: "m_m_kg_m2", b: "b_m_N_m_s_per_rad", s: "k_s_N_m_per_rad", f: "F_sat_N_m", v: "V_sat_rad_per_s", c: "coulomb_N_m", st: "stiction_N_m" }
      : { m: "m_m_kg", b: "b_m_N_s_per_m", s: "k_s_N_per_m", f: "F_sat_N", v: "V_sat_m_per_s", c: "coulomb_N", st: "stiction_N" };
    const where = `study ${D.study}, pareto.csv row ${r + 1}` + (Number.isFinite(F.index[r]) ? ` (index ${indexText(F.index[r])})` : "");
    let t = `# sea-opt design file\n# exported from report.html: ${where}\n# ${F.motor[r]} / ${F.transmission[r]}, spring k_s = ${fmt(F["k_s_" + U.k][r])} ${U.stiff}; the plant's k_s below is the spring in series with the transmission\n` +
      "# run: sea-opt simulate --design design.toml --scenario step --amplitude-N 100 --out traj.csv\n";
    if (D.rotary && !full) t += "# rotary study: rotary values (kg m², N m s/rad, N m/rad, N m, rad/s) under the linear key names\n";
    if (full) t += `[design]\nunits = ${q(D.rotary ? "rotary" : "linear")}\nmotor = ${q(F.motor[r])}\ntransmission = ${q(F.transmission[r])}\nsource = ${q("report.html: " + where)}\n\n`;
    t += `[plant]\n${k.m} = ${num(p.m_m)}\n${k.b} = ${num(p.b_m)}\n${k.s} = ${num(p.k_s)}\n${k.f} = ${num(p.F_sat)}\n${k.v} = ${num(p.V_sat)}\n`;
    t += `\n[gains]\nK_p = ${num(p.K_p)}\nK_d_s = ${num(p.K_d)}\n`;
    if (D.friction && D.friction.coulomb !== null && D.friction.coulomb !== undefined) {
      t += `\n[friction]\n${k.c} = ${num(D.friction.coulomb)}\n`;
      if (D.friction.stiction !== null && D.friction.stiction !== undefined) t += `${k.st} = ${num(D.friction.stiction)}\n`;
    }
    return t;
  }
  function showDetails() {
    document.getElementById("detail-selected").innerHTML = table(state.selected);
    document.getElementById("detail-pinned").innerHTML = table(state.pinned);
    const toml = document.getElementById("design-toml");
    toml.textContent = state.selected === null ? "" : designToml(state.selected);
    document.getElementById("export").disabled = state.selected === null;
    document.getElementById("pin").disabled = state.selected === null;
    drawCurves();
    drawRollouts();
  }
  function curveTraces(key, field, dash) {
    const r = state[key];
    if (r === null) return [];
    const c = designCurves(design(r));
    return [{ x: c.f_hz, y: c[field], mode: "lines", name: `${key}: ${F.motor[r]} / ${F.transmission[r]} / k_s ${fmt(F["k_s_" + U.k][r], 4)}`,
      line: { dash, width: 2, color: key === "selected" ? "#d62728" : "#1f77b4" } }];
  }
  function drawCurves() {
    const L = (title, ytitle, logy, extra = {}) => Object.assign({ margin: { l: 60, r: 10, t: 30, b: 45 }, height: 280,
      title: { text: title, font: { size: 12 } }, xaxis: { type: "log", title: { text: "frequency [Hz]" }, dtick: "D2" },
      yaxis: { type: logy ? "log" : "linear", title: { text: ytitle }, dtick: logy ? "D2" : undefined }, legend: { font: { size: 9 }, orientation: "h", y: -0.3 } }, extra);
    const both = (f) => [...curveTraces("selected", f, "solid"), ...curveTraces("pinned", f, "dash")];
    const req = D.requirements;
    Plotly.react("bode-mag", both("gcl"), L("closed loop |F_l/F_d| (eq 5)", "|G_cl| [-]", true,
      { shapes: [{ type: "line", xref: "paper", x0: 0, x1: 1, y0: Math.SQRT1_2, y1: Math.SQRT1_2, line: { dash: "dot", color: "#888" } }] }), CONFIG);
    Plotly.react("bode-phase", both("phase_deg"), L("closed loop phase (eq 5)", "phase [deg]", false), CONFIG);
    const zs = [];
    if (req.impedance_band_hz) zs.push({ type: "line", yref: "paper", x0: req.impedance_band_hz, x1: req.impedance_band_hz, y0: 0, y1: 1, line: { dash: "dash", color: "#888" } });
    if (req.impedance_max) zs.push({ type: "line", xref: "paper", x0: 0, x1: 1, y0: req.impedance_max, y1: req.impedance_max, line: { dash: "dash", color: "#b2182b" } });
    Plotly.react("impedance", both("z"), L("output impedance |F_l/x_l| (eq 6)", `|Z| [${U.stiff}]`, true, { shapes: zs }), CONFIG);
    const ls = [];
    if (req.force_required) ls.push({ type: "line", xref: "paper", x0: 0, x1: 1, y0: req.force_required, y1: req.force_required, line: { dash: "dash", color: "#b2182b" } });
    if (req.operational_bandwidth_hz) ls.push({ type: "line", yref: "paper", x0: req.operational_bandwidth_hz, x1: req.operational_bandwidth_hz, y0: 0, y1: 1, line: { dash: "dot", color: "#444" } });
    Plotly.react("lfb", both("lfb"), L(`large-force capability F_l,max (eq 16, B_emf); F_req ${fmt(req.force_required, 4)} ${U.force}, f_o ${fmt(req.operational_bandwidth_hz, 3)} Hz`,
      `F_l,max [${U.force}]`, true, { shapes: ls }), CONFIG);
  }
  function drawRollouts() {
    const box = document.getElementById("rollouts");
    const verdict = document.getElementById("verdict");
    if (!D.time_domain) { verdict.textContent = "time-domain stage not run (no [verify] section)"; box.style.display = "none"; return; }
    const r = state.selected;
    if (r === null) { verdict.textContent = ""; box.style.display = "none"; return; }
    const failing = D.margins.filter((g) => g.startsWith("g_rollout_") && !(col(g)[r] <= 0)).map((g) => g.slice(10));
    verdict.textContent = `time-domain verdict: ${F.rollout_verdict[r]}` + (failing.length ? ` (failing: ${failing.join(", ")})` : "");
    const TR = D.trajectories || {};
    const T = (TR.designs || {})[String(F.index[r])];
    if (!T) { box.style.display = "none"; verdict.textContent += " — trajectories not stored for this design (the report keeps the first 200 grid designs of the front)"; return; }
    box.style.display = "";
    const W = D.windows, I = D.scenario_info, tm = TR.time, cmd = TR.command;
    const win = (n) => (W[n] ? [{ type: "rect", xref: "x", yref: "paper", x0: W[n][0] * 1e3, x1: W[n][1] * 1e3, y0: 0, y1: 1,
      fillcolor: "rgba(44,160,44,0.12)", line: { width: 0 } }] : []);
    const L = (title, xt, yt, shapes) => ({ margin: { l: 55, r: 10, t: 30, b: 40 }, height: 250, title: { text: title, font: { size: 11 } },
      xaxis: { title: { text: xt } }, yaxis: { title: { text: yt } }, shapes, showlegend: false });
    const ms = (a) => a.map((t) => t * 1e3);
    const lineOf = (x, y, name, dash = "solid", color = "#d62728") => ({ x, y, name, mode: "lines", line: { dash, color, width: 1.5 } });
    const plot = (id, scen, make) => {
      const el = document.getElementById(id);
      if (!T[scen]) { Plotly.purge(el); el.textContent = `${scen}: not run`; return; }
      const [traces, title, xt, yt, shapes] = make();
      Plotly.react(el, traces, L(title, xt, yt, shapes), CONFIG);
    };
    plot("roll-step", "step", () => [[lineOf(ms(tm.step), cmd.step, "F_d", "dash", "#000"), lineOf(ms(tm.step), T.step, "F_l")],
      `step ${fmt(I.step_amplitude, 4)} ${U.force}: F_d dashed, F_l (shaded: judged)`, "time [ms]", `F_l [${U.force}]`, win("step")]);
    plot("roll-sine", "sine", () => [[lineOf(ms(tm.sine), cmd.sine, "F_d", "dash", "#000"), lineOf(ms(tm.sine), T.sine, "F_l")],
      `sine ${fmt(I.sine_amplitude, 4)} ${U.force} at ${fmt(I.sine_frequency_hz, 3)} Hz (shaded: judged window)`, "time [ms]", `F_l [${U.force}]`, win("sine")]);
    plot("roll-impedance", "impedance", () => {
      const k0 = Math.max(0, tm.impedance.findIndex((t) => t >= W.impedance[0]));
      const xs = cmd.impedance.slice(k0).map((x) => x * (D.rotary ? 180 / Math.PI : 1e3));
      return [[lineOf(xs, T.impedance.slice(k0), "F_l")], `impedance test at ${fmt(I.impedance_frequency_hz, 3)} Hz, F_d = 0 (judged window only)`,
        `imposed x_l [${D.rotary ? "deg" : "mm"}]`, `F_l [${U.force}]`, []];
    });
    plot("roll-stiction", "stiction", () => {
      const e = cmd.stiction.map((d, k) => d - T.stiction[k]);
      const sh = win("stiction");
      if (I.static_error_max) for (const s of [1, -1]) sh.push({ type: "line", xref: "paper", x0: 0, x1: 1, y0: s * I.static_error_max, y1: s * I.static_error_max, line: { dash: "dash", color: "#b2182b" } });
      return [[lineOf(ms(tm.stiction), e, "F_d - F_l")], `stiction ramp ${fmt(I.ramp_rate, 4)} ${U.force}/s: error (shaded: judged; dashed: limit)`,
        "time [ms]", `F_d - F_l [${U.force}]`, sh];
    });
  }
  function select(r) { state.selected = r; showDetails(); redraw(); }
  document.getElementById("pin").addEventListener("click", () => { state.pinned = state.selected; showDetails(); redraw(); });
  document.getElementById("unpin").addEventListener("click", () => { state.pinned = null; showDetails(); redraw(); });
  document.getElementById("export").addEventListener("click", () => {
    if (state.selected === null) return;
    const a = document.createElement("a");
    a.href = URL.createObjectURL(new Blob([designToml(state.selected)], { type: "application/toml" }));
    a.download = `${D.study}-row${state.selected + 1}.toml`;
    document.body.appendChild(a); a.click(); a.remove();
  });

  // ---- k_s intervals -------------------------------------------------------------------
  function drawIntervals() {
    const rows = D.intervals.filter((b) => !b.empty);
    const div = document.getElementById("intervals");
    if (!D.intervals.length) { div.textContent = "no k_s intervals (gains on a K_p/K_d grid do not scale with k_s)"; return; }
    const sel = state.selected === null ? null : pairKey(F.motor[state.selected], F.transmission[state.selected]);
    const label = (b) => `${b.motor} / ${b.transmission} (${fmt(b.omega_c_hz, 3)} Hz, ζ ${fmt(b.zeta_c, 2)})`;
    const X = [], Y = [], Xs = [], Ys = [];
    for (const b of rows) {
      const on = sel === pairKey(b.motor, b.transmission);
      (on ? Xs : X).push(b.k_min, b.k_max, null); (on ? Ys : Y).push(label(b), label(b), null);
    }
    const traces = [{ x: X, y: Y, mode: "lines", line: { width: 9, color: "#4393c3" }, name: "open k_s interval", hoverinfo: "x+y" },
      { x: Xs, y: Ys, mode: "lines", line: { width: 9, color: "#d62728" }, name: "selected design's pair", hoverinfo: "x+y" },
      { x: rows.map((b) => b.k_min), y: rows.map(label), mode: "text", text: rows.map((b) => b.binding_lower + " "), textposition: "middle left",
        textfont: { size: 9, color: "#555" }, hoverinfo: "skip", name: "binds the lower end" },
      { x: rows.map((b) => b.k_max), y: rows.map(label), mode: "text", text: rows.map((b) => " " + b.binding_upper), textposition: "middle right",
        textfont: { size: 9, color: "#555" }, hoverinfo: "skip", name: "binds the upper end" }];
    if (state.selected !== null) traces.push({ x: [F["k_s_" + U.k][state.selected]], y: [label(rows.find((b) => pairKey(b.motor, b.transmission) === sel) || rows[0] || {})],
      mode: "markers", marker: { symbol: "star", size: 14, color: "#000" }, name: "selected k_s" });
    const shapes = D.reference_k_s ? [{ type: "line", yref: "paper", x0: D.reference_k_s, x1: D.reference_k_s, y0: 0, y1: 1, line: { dash: "dash" } }] : [];
    const lo = Math.min(...rows.map((b) => b.k_min)), hi = Math.max(...rows.map((b) => b.k_max));
    const nEmpty = D.intervals.length - rows.length;
    return Plotly.react(div, traces, { height: 120 + 26 * Math.max(rows.length, 1), margin: { l: 10, r: 10, t: 30, b: 50 },
      title: { text: `open k_s interval per (motor, transmission), widest over the gain targets; ${nEmpty} further pairs empty` +
        (D.reference_k_s ? `; dashed: reference k_s ${fmt(D.reference_k_s, 4)} ${U.stiff}` : ""), font: { size: 12 } },
      xaxis: { type: "log", title: { text: `k_s [${U.stiff}]` }, range: rows.length ? [Math.log10(lo) - 0.8, Math.log10(hi) + 0.8] : undefined },
      yaxis: { automargin: true, autorange: "reversed", tickfont: { size: 9 } }, showlegend: false, shapes }, CONFIG);
  }

  // ---- wiring ---------------------------------------------------------------------------
  redraw().then(() => {
    for (const v of views) {
      v.div.on("plotly_click", (ev) => {
        const pt = ev.points.find((p) => p.data.uid === "front");
        if (pt) select(pt.customdata);
      });
    }
    showDetails();
    const T = window.seaReport.timings;
    T.drawn_ms = performance.now();  // since navigation start: parse, unpack, every view drawn
    window.seaReport.ready = true;
  });
  window.seaReport = {
    ready: false, nFront, filters, data: D, select: (r) => { select(r); return drawn; },
    visibleFront: () => state.visible.slice(), curves: (r) => designCurves(design(r)),
    designToml, drawn: () => drawn, timings: BOOT,
  };
}

const BOOT = { script_ms: performance.now() };
/* Text of a gzip + base64 block of the page (sea_opt.report.page.pack). */
async function unpack(id) {
  const bin = atob(document.getElementById(id).textContent.trim());
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return new Response(new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"))).text();
}
(async function boot() {
  const D = JSON.parse(await unpack("report-data"));
  BOOT.data_parsed_ms = performance.now();
  const js = await unpack("plotly-gz");
  const s = document.createElement("script");
  s.textContent = js;
  document.head.appendChild(s);
  BOOT.plotly_loaded_ms = performance.now();
  main(D);
})().catch((e) => {
  console.error(e);
  document.getElementById("count").textContent = "report failed to start: " + e;
});

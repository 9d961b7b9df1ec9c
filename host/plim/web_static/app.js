// plim web: the commissioning page (served by plim.webapp; no outside scripts).
"use strict";

const TOKEN = document.querySelector('meta[name="plim-token"]').content;
const POLL_MS = 250;           // live reading
const CHART_S = 60;            // seconds of history in the chart
const SVGNS = "http://www.w3.org/2000/svg";

const state = {
  info: null, registers: [], config: null, reading: null, snapshot: null,
  history: [], posts: 0, pollFailures: 0,
};
window.plimState = state;      // for the browser tests and for curious users

const $ = (id) => document.getElementById(id);

function el(tag, attrs = {}, text) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}

function svg(tag, attrs = {}) {
  const e = document.createElementNS(SVGNS, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  return e;
}

function say(text, ok = true) {
  const box = $("message");
  box.replaceChildren(el("div", { class: ok ? "ok" : "error" }, text));
  clearTimeout(say.timer);
  say.timer = setTimeout(() => box.replaceChildren(), ok ? 6000 : 15000);
}

// ---------------------------------------------------------------- requests

async function api(method, path, body) {
  const opts = { method, headers: {}, credentials: "same-origin" };
  if (method === "POST") {
    opts.headers["Content-Type"] = "application/json";
    opts.headers["X-PLIM-Token"] = TOKEN;
    opts.body = JSON.stringify(body || {});
    state.posts += 1;
  }
  const rsp = await fetch(path, opts);
  const type = rsp.headers.get("Content-Type") || "";
  const data = type.includes("json") ? await rsp.json() : await rsp.text();
  if (!rsp.ok) {
    const err = new Error((data && data.error) || `${rsp.status} ${rsp.statusText}`);
    err.status = rsp.status;
    err.data = data;
    throw err;
  }
  return data;
}

// ---------------------------------------------------------------- live reading

function fmt(v, digits) {
  return v === null || v === undefined ? "-" : Number(v).toFixed(digits);
}

const WARN_BITS = new Set(["no_tape", "weak", "saturated", "bad_frame", "config_lost", "jump",
                           "source_ended", "unsaved", "held"]);

function buildStatusBits() {
  const box = $("status-bits");
  box.replaceChildren();
  for (const b of state.info.status_bits) {
    const cls = "bit" + (b.name === "valid" || b.name === "tracking" ? " good" :
                         WARN_BITS.has(b.name) ? " warn" : "");
    box.append(el("span", { class: cls, id: "bit-" + b.name, title: `status bit ${b.bit}` },
                  b.name));
  }
}

function showReading(r) {
  const decimals = { "0.001mm": 3, "0.01mm": 2, "0.1mm": 1, "1mm": 0 }[r.unit] ?? 3;
  $("r-position").textContent = r.position === null ? "not valid" : r.position.toFixed(decimals);
  $("r-velocity").textContent = fmt(r.velocity, decimals);
  $("r-quality").textContent = r.quality;
  $("r-sigma").textContent = r.valid ? fmt(r.sigma, 2) : "-";
  $("r-bits").textContent = r.bits;
  $("r-errors").textContent = r.errors;
  $("r-ppb").textContent = fmt(r.ppb, 2);
  $("r-error").textContent = r.error;
  $("r-frame").textContent = r.frame;
  for (const b of state.info.status_bits) {
    $("bit-" + b.name).classList.toggle("on", r.status.includes(b.name));
  }
  $("lock-state").textContent = r.status.includes("read_only") ? "read-only (every write refused)" :
      r.status.includes("locked") ? "locked (command Unlock first)" :
      (state.config && state.config.text.write_lock === "on") ? "write lock on, unlocked" : "off";
}

async function poll() {
  try {
    const r = await api("GET", "/api/reading");
    state.reading = r;
    state.pollFailures = 0;
    $("linkstate").textContent = "connected";
    $("linkstate").className = "state ok";
    showReading(r);
    const now = performance.now() / 1000;
    state.history.push({ t: now, pos: r.position, q: r.quality });
    while (state.history.length && state.history[0].t < now - CHART_S) state.history.shift();
    drawChart();
    updateGauges();
  } catch (e) {
    state.pollFailures += 1;
    $("linkstate").textContent = e.status === 503 ? "busy (scan)" : "no reply";
    $("linkstate").className = "state bad";
    $("linkstate").title = e.message;
  }
  setTimeout(poll, POLL_MS);
}

function niceRange(lo, hi) {
  if (!isFinite(lo) || !isFinite(hi)) return [0, 1];
  if (hi - lo < 1e-6) { lo -= 0.5; hi += 0.5; }
  const pad = (hi - lo) * 0.08;
  return [lo - pad, hi + pad];
}

function drawChart() {
  const c = $("chart");
  const ctx = c.getContext("2d");
  const W = c.width, H = c.height, L = 70, R = 40, T = 10, B = 24;
  ctx.clearRect(0, 0, W, H);
  const h = state.history;
  const now = h.length ? h[h.length - 1].t : 0;
  const xs = (t) => L + (W - L - R) * (1 - (now - t) / CHART_S);
  const valid = h.filter((p) => p.pos !== null).map((p) => p.pos);
  const [plo, phi] = niceRange(Math.min(...valid), Math.max(...valid));
  const yp = (v) => T + (H - T - B) * (1 - (v - plo) / (phi - plo));
  const yq = (v) => T + (H - T - B) * (1 - v / 100);
  ctx.strokeStyle = "#ddd"; ctx.fillStyle = "#555"; ctx.font = "11px sans-serif";
  ctx.lineWidth = 1;
  for (let i = 0; i <= 4; i++) {
    const y = T + (H - T - B) * i / 4;
    ctx.beginPath(); ctx.moveTo(L, y); ctx.lineTo(W - R, y); ctx.stroke();
    ctx.textAlign = "right";
    ctx.fillText((phi - (phi - plo) * i / 4).toFixed(2), L - 4, y + 4);
    ctx.textAlign = "left";
    ctx.fillText(String(100 - 25 * i), W - R + 4, y + 4);
  }
  ctx.textAlign = "center";
  for (let s = 0; s <= CHART_S; s += 10) ctx.fillText(`-${CHART_S - s} s`, xs(now - CHART_S + s), H - 6);
  const line = (key, y, color) => {
    ctx.strokeStyle = color; ctx.lineWidth = 1.5; ctx.beginPath();
    let pen = false;
    for (const p of h) {
      if (p[key] === null) { pen = false; continue; }
      const X = xs(p.t), Y = y(p[key]);
      if (pen) ctx.lineTo(X, Y); else ctx.moveTo(X, Y);
      pen = true;
    }
    ctx.stroke();
  };
  line("q", yq, "#ef6c00");
  line("pos", yp, "#1565c0");
}

// ---------------------------------------------------------------- snapshot

async function takeSnapshot() {
  try {
    const s = await api("POST", "/api/snapshot");
    state.snapshot = s;
    $("snap-none").hidden = true;
    $("snap-plot").style.display = "";
    $("snap-thumb").style.display = "";
    drawSnapshot(s);
    updateGauges();
  } catch (e) {
    if (e.status === 404) {
      $("snap-none").textContent = e.message;
      $("snap-none").hidden = false;
      $("snap-plot").style.display = "none";
      $("snap-thumb").style.display = "none";
      $("snap-auto").checked = false;
    } else {
      say("snapshot: " + e.message, false);
    }
  }
}

function drawSnapshot(s) {
  const plot = $("snap-plot");
  plot.replaceChildren();
  const n = s.n || (s.profile ? s.profile.length : 0) || 1;
  const X = (x) => (x / n) * 1000;
  const prof = s.profile || [];
  let lo = Math.min(...prof), hi = Math.max(...prof);
  if (!isFinite(lo)) { lo = 0; hi = 1; }
  if (hi - lo < 1) hi = lo + 1;
  const Y = (v) => 215 - 200 * (v - lo) / (hi - lo);
  plot.append(svg("line", { class: "axis", x1: 0, x2: 1000, y1: 230, y2: 230 }));
  for (const e of s.edges || []) {
    plot.append(svg("line", { class: "edge", x1: X(e), x2: X(e), y1: 10, y2: 230 }));
  }
  if (prof.length) {
    const step = (s.decimation || 1);
    const pts = prof.map((v, i) => `${X((i + 0.5) * step).toFixed(2)},${Y(v).toFixed(2)}`);
    plot.append(svg("polyline", { class: "profile", points: pts.join(" ") }));
  }
  for (const c of s.cells || []) {
    const cls = ["bar", c.bit ? "b1" : "b0"];
    if (c.erased) cls.push("erased");
    if (c.error) cls.push("error");
    const r = svg("rect", { class: cls.join(" "), x: X(c.x0), width: Math.max(0.5, X(c.x1) - X(c.x0)),
                            y: 240, height: 50, "data-x0": c.x0, "data-x1": c.x1,
                            "data-bit": c.bit ? 1 : 0 });
    const t = svg("title");
    t.textContent = `bit ${c.bit}${c.erased ? " (erased)" : ""}${c.error ? " (disagrees with the tape)" : ""}, samples ${Number(c.x0).toFixed(1)}..${Number(c.x1).toFixed(1)}`;
    r.append(t);
    plot.append(r);
  }
  plot.append(svg("line", { class: "ref", x1: 500, x2: 500, y1: 0, y2: 300 }));
  const meta = [`frame ${s.frame}`, s.valid ? `valid, ${Number(s.position_mm).toFixed(3)} mm` : `not valid (${s.error_code})`,
                `${(s.cells || []).length} cells`, `${(s.edges || []).length} edges`];
  if (s.grid) meta.push(`${Number(s.grid.ppb).toFixed(2)} px/bit`);
  if (s.window) meta.push(`bits ${s.window.offset}..+${s.window.bits}`);
  $("snap-meta").textContent = meta.join(", ");
  const facts = [];
  if (s.evidence !== undefined && s.evidence !== null)
    facts.push(`evidence: ${Number(s.evidence).toFixed(1)} bits (-log2 of the bound on a false reading)`);
  if (s.sigma_um !== undefined && s.sigma_um !== null) facts.push(`sigma: ${Number(s.sigma_um).toFixed(2)} µm`);
  const cells = s.cells || [];
  facts.push(`cells: ${cells.length}, erased ${cells.filter((c) => c.erased).length}, ` +
             `disagreeing with the tape ${cells.filter((c) => c.error).length}`);
  if (s.grid) facts.push(`grid: ${Number(s.grid.ppb).toFixed(3)} px per bit, phase ${Number(s.grid.phase).toFixed(3)}`);
  if (s.band) facts.push(`band: ${s.band.rows} rows at y ${Number(s.band.y_px).toFixed(1)} px, ` +
                         `${Number(s.band.angle_deg).toFixed(2)}°, lateral ${Number(s.band.lateral_px).toFixed(1)} px`);
  $("snap-evidence").textContent = facts.join("\n");
  drawThumbnail(s.thumbnail, s.band);
}

function drawThumbnail(th, band) {
  const c = $("snap-thumb");
  const ctx = c.getContext("2d");
  if (!th) {
    c.width = 320; c.height = 40;
    ctx.clearRect(0, 0, c.width, c.height);
    ctx.fillStyle = "#777"; ctx.font = "12px sans-serif";
    ctx.fillText("no frame thumbnail (line profiles)", 10, 24);
    return;
  }
  // the thumbnail scaled up by a whole factor, pixels kept square and sharp
  const k = Math.max(1, Math.floor(640 / th.w));
  const img = new ImageData(th.w, th.h);
  for (let i = 0; i < th.w * th.h; i++) {
    const v = th.pixels[i];
    img.data[4 * i] = img.data[4 * i + 1] = img.data[4 * i + 2] = v;
    img.data[4 * i + 3] = 255;
  }
  const small = document.createElement("canvas");
  small.width = th.w; small.height = th.h;
  small.getContext("2d").putImageData(img, 0, 0);
  c.width = th.w * k; c.height = th.h * k;
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(small, 0, 0, c.width, c.height);
  if (band) {
    // the band of rows the profile was taken from: its centre line through
    // (thumb_x, thumb_y) at slope tan, rows high (frame px; thumbnail: / step)
    const step = th.step || 1;
    const half = (band.rows || 0) / step / 2;
    const cx = band.thumb_x ?? th.w / 2, cy = band.thumb_y ?? th.h / 2, tan = band.tan || 0;
    const yAt = (x, dy) => k * (cy + dy + (x - cx) * tan);
    ctx.lineWidth = 1.5;
    for (const [dy, color] of [[0, "#ff1744"], [-half, "#00e676"], [half, "#00e676"]]) {
      if (dy !== 0 && half === 0) continue;
      ctx.strokeStyle = color;
      ctx.setLineDash(dy === 0 ? [6, 4] : []);
      ctx.beginPath(); ctx.moveTo(0, yAt(0, dy)); ctx.lineTo(c.width, yAt(th.w, dy)); ctx.stroke();
    }
    ctx.setLineDash([]);
  }
}

// ---------------------------------------------------------------- alignment

function gaugeDefs() {
  const r = state.reading, lim = state.info.limits, s = state.snapshot;
  const n = s && s.n ? s.n : null;
  const ppbHi = n ? Math.min(lim.ppb[1], n / lim.min_bits_in_view) : lim.ppb[1];
  const defs = [
    { id: "ppb", title: "pixels per bit", unit: "px", value: r ? r.ppb : null, range: [lim.ppb[0], ppbHi],
      note: `${lim.ppb[0]}..${lim.ppb[1]} px per bit` + (n ? `, and at least ${lim.min_bits_in_view} bits in ${n} samples` : "") },
    { id: "angle", title: "angle", unit: "deg", value: r ? r.angle : null, range: lim.angle_deg,
      note: "the tape along the rows, within ±3° (frames only; 0 for line profiles)" },
    { id: "lateral", title: "lateral offset", unit: "px", value: r ? r.lateral : null, range: lim.lateral_px,
      note: lim.lateral_px ? "the tape's centre line from the frame centre" :
        "the tape's centre line from the frame centre; range: give plim web --frame-height" },
  ];
  // the stand-off of the pinhole camera of plim render (plim.frames.perspective,
  // untilted): ppb = focal_px * pitch_mm / standoff_mm
  const opt = state.info.optics;
  const pitch = state.config ? state.config.raw.pitch : null;   // um
  const u = (ppb) => opt.focal_px * (pitch / 1000) / ppb;
  if (opt && pitch) {
    defs.push({ id: "standoff", title: "stand-off (implied)", unit: "mm",
                value: r && r.ppb > 0 ? u(r.ppb) : null, range: [u(ppbHi), u(lim.ppb[0])],
                note: `lens to tape, focal length ${opt.focal_px} px, pitch ${pitch} µm: focal_px · pitch / ppb` });
  } else {
    defs.push({ id: "standoff", title: "stand-off (implied)", unit: "mm", value: null, range: null,
                note: "give plim web --focal-px (the lens's focal length in pixels) to see it" });
  }
  if (r) defs.push({ id: "bits", title: "bits in view", unit: "bits", value: r.bits,
                     range: [state.config ? state.config.raw.min_bits : lim.min_bits_in_view, Infinity],
                     note: "decoded bits; at least min_bits for a valid reading" });
  return defs;
}

function updateGauges() {
  if (!state.info) return;
  const box = $("gauges");
  for (const g of gaugeDefs()) {
    let div = $("gauge-" + g.id);
    if (!div) {
      div = el("div", { class: "gauge", id: "gauge-" + g.id });
      div.append(el("span", { class: "title" }, g.title), el("span", { class: "value" }),
                 svg("svg", { viewBox: "0 0 300 40", preserveAspectRatio: "none" }),
                 el("div", { class: "note" }));
      box.append(div);
    }
    const [lo, hi] = g.range || [null, null];
    const inside = g.value !== null && g.range && g.value >= lo && g.value <= hi;
    div.classList.toggle("out", g.value !== null && g.range !== null && !inside);
    div.dataset.inside = g.value === null || !g.range ? "" : String(inside);
    div.querySelector(".value").textContent = g.value === null ? "-" :
        `${Number(g.value).toFixed(g.unit === "bits" ? 0 : 2)} ${g.unit}`;
    div.querySelector(".note").textContent = g.note;
    const s = div.querySelector("svg");
    s.replaceChildren();
    s.append(svg("rect", { class: "track", x: 0, y: 8, width: 300, height: 14 }));
    if (g.range) {
      const fhi = isFinite(hi) ? hi : Math.max(lo * 2, (g.value || lo) * 1.2);
      const span = fhi - lo;
      const a = lo - span * 0.5, b = fhi + span * 0.5;
      const X = (v) => 300 * (Math.min(b, Math.max(a, v)) - a) / (b - a);
      s.append(svg("rect", { class: "allowed", x: X(lo), y: 8, width: X(fhi) - X(lo), height: 14 }));
      const tl = svg("text", { x: X(lo), y: 36, "text-anchor": "middle" });
      tl.textContent = Number(lo).toFixed(1);
      s.append(tl);
      if (isFinite(hi)) {
        const th = svg("text", { x: X(hi), y: 36, "text-anchor": "middle" });
        th.textContent = Number(hi).toFixed(1);
        s.append(th);
      }
      if (g.value !== null) s.append(svg("rect", { class: "marker", x: X(g.value) - 2, y: 2, width: 4, height: 26 }));
    }
  }
}

// ---------------------------------------------------------------- configuration

function rangeText(reg) {
  if (reg.choices) return reg.choices.join(", ");
  return `${reg.min}..${reg.max}`;
}

/** Why TEXT is not a value register REG takes (the page's check; the
 *  server checks again against the map), or null. */
function invalidReason(reg, text) {
  const t = String(text).trim();
  if (reg.choices) return reg.choices.includes(t) ? null : `${reg.name}: one of ${reg.choices.join(", ")}`;
  if (!/^[+-]?(0x[0-9a-fA-F]+|[0-9]+)$/.test(t)) return `${reg.name}: ${JSON.stringify(t)} is not an integer`;
  const neg = t.startsWith("-");
  const body = t.replace(/^[+-]/, "");
  const v = (neg ? -1 : 1) * (body.toLowerCase().startsWith("0x") ? parseInt(body, 16) : parseInt(body, 10));
  if (v < reg.min || v > reg.max) return `${reg.name}=${t} is out of range ${reg.min}..${reg.max}${reg.unit ? " " + reg.unit : ""}`;
  return null;
}

function buildForm() {
  const body = $("config-table").querySelector("tbody");
  body.replaceChildren();
  for (const reg of state.registers) {
    const tr = el("tr", { id: "row-" + reg.name });
    let input;
    if (reg.choices) {
      input = el("select", { id: "cfg-" + reg.name, name: reg.name });
      for (const c of reg.choices) input.append(el("option", { value: c }, c));
    } else {
      input = el("input", { id: "cfg-" + reg.name, name: reg.name, type: "text", inputmode: "numeric",
                            "data-min": reg.min, "data-max": reg.max });
    }
    input.addEventListener("input", () => { checkField(reg); markChanged(reg); });
    input.addEventListener("change", () => { checkField(reg); markChanged(reg); });
    const vcell = el("td");
    vcell.append(input, el("span", { class: "err", id: "err-" + reg.name }));
    tr.append(el("td", {}, reg.name), vcell, el("td", {}, reg.unit),
              el("td", {}, rangeText(reg)), el("td", {}, reg.default),
              el("td", { id: "cur-" + reg.name }, "-"),
              el("td", { class: "doc" }, reg.doc + (reg.at_restart ? " " : "")));
    body.append(tr);
  }
}

function checkField(reg) {
  const input = $("cfg-" + reg.name);
  const why = invalidReason(reg, input.value);
  input.classList.toggle("invalid", why !== null);
  $("err-" + reg.name).textContent = why || "";
  return why;
}

function markChanged(reg) {
  const cur = state.config ? state.config.text[reg.name] : undefined;
  $("row-" + reg.name).classList.toggle("changed", $("cfg-" + reg.name).value.trim() !== cur);
}

function showConfig(cfg, overwrite = true) {
  state.config = cfg;
  for (const reg of state.registers) {
    $("cur-" + reg.name).textContent = cfg.text[reg.name];
    if (overwrite) $("cfg-" + reg.name).value = cfg.text[reg.name];
    checkField(reg);
    markChanged(reg);
  }
  updateGauges();
}

async function loadConfig() {
  try {
    showConfig(await api("GET", "/api/config"));
  } catch (e) {
    say("reading the configuration: " + e.message, false);
  }
}

async function writeConfig(ev) {
  ev.preventDefault();
  const values = {}, errors = [];
  for (const reg of state.registers) {
    const text = $("cfg-" + reg.name).value.trim();
    if (state.config && text === state.config.text[reg.name]) continue;
    const why = checkField(reg);
    if (why) errors.push(why);
    values[reg.name] = text;
  }
  if (errors.length) {
    $("config-result").textContent = "nothing written: " + errors.join("; ");
    say("nothing written: " + errors.join("; "), false);
    return;
  }
  if (!Object.keys(values).length) {
    $("config-result").textContent = "nothing changed";
    return;
  }
  try {
    const r = await api("POST", "/api/config", { values });
    showConfig(r);
    const names = Object.keys(r.written);
    const later = names.filter((n) => ["slave", "baud", "parity", "stop"].includes(n));
    $("config-result").textContent = "written: " + names.map((n) => `${n}=${r.written[n]}`).join(", ");
    say("written, not saved (Save on the sensor keeps it)" +
        (later.length ? `; ${later.join(", ")} take effect at restart` : ""));
  } catch (e) {
    $("config-result").textContent = e.message;
    if (e.data && e.data.errors) {
      for (const [name, msg] of Object.entries(e.data.errors)) {
        if ($("err-" + name)) $("err-" + name).textContent = msg;
      }
    }
    say(e.message, false);
    loadConfig();
  }
}

async function command(name) {
  try {
    await api("POST", "/api/command", { name });
    say({ save: "saved on the sensor", defaults: "defaults restored (not saved: Save keeps them)",
          unlock: "unlocked: writes are served until unlock_s pass without one",
          lock: "locked" }[name]);
    loadConfig();
  } catch (e) {
    say(`${name}: ${e.message}`, false);
  }
}

async function preset() {
  const t = $("preset-um").value.trim();
  let position = null;
  if (t !== "") {
    const [lo, hi] = state.info.preset_range;
    if (!/^[+-]?[0-9]+$/.test(t) || Number(t) < lo || Number(t) > hi) {
      say(`preset: ${JSON.stringify(t)} is not an integer in ${lo}..${hi} µm; nothing written`, false);
      return;
    }
    position = Number(t);
  }
  try {
    const r = await api("POST", "/api/preset", { position_um: position });
    say(`preset: offset=${r.text} µm`);
    loadConfig();
  } catch (e) {
    say("preset: " + e.message, false);
  }
}

// ---------------------------------------------------------------- files

async function backup() {
  try {
    const rsp = await fetch("/api/backup", { credentials: "same-origin" });
    if (!rsp.ok) throw new Error((await rsp.json()).error);
    const text = await rsp.text();
    const cd = rsp.headers.get("Content-Disposition") || "";
    const name = (cd.match(/filename=([^;]+)/) || [null, "plim-config.txt"])[1];
    const a = el("a", { href: URL.createObjectURL(new Blob([text], { type: "text/plain" })), download: name });
    document.body.append(a);
    a.click();
    a.remove();
    $("files-result").textContent = `backup: ${name}\n` + text;
  } catch (e) {
    say("backup: " + e.message, false);
  }
}

function readFile(input) {
  return new Promise((resolve, reject) => {
    const f = input.files[0];
    if (!f) { reject(new Error("choose a file first")); return; }
    const r = new FileReader();
    r.onload = () => resolve({ name: f.name, text: r.result });
    r.onerror = () => reject(r.error);
    r.readAsText(f);
  });
}

async function restore() {
  try {
    const f = await readFile($("restore-file"));
    const r = await api("POST", "/api/restore", { name: f.name, text: f.text, save: $("restore-save").checked });
    showConfig(r);
    $("files-result").textContent = `restored ${r.restored} registers from ${f.name}` + (r.saved ? " and saved" : " (not saved)");
    say($("files-result").textContent);
  } catch (e) {
    $("files-result").textContent = "restore: " + e.message;
    say("restore: " + e.message, false);
  }
}

async function applyManifest() {
  try {
    const f = await readFile($("manifest-file"));
    const r = await api("POST", "/api/manifest", { name: f.name, text: f.text });
    showConfig(r);
    $("files-result").textContent = `tape ${r.tape} written from ${f.name} (not saved)`;
    say($("files-result").textContent);
  } catch (e) {
    $("files-result").textContent = "manifest: " + e.message;
    say("manifest: " + e.message, false);
  }
}

// ---------------------------------------------------------------- scan

function showScan(s) {
  $("scan-progress").max = Math.max(1, s.total);
  $("scan-progress").value = s.done;
  $("scan-at").textContent = s.running ? `${s.at || ""}  ${s.done}/${s.total}` :
      (s.took_s !== undefined ? `done: ${s.found.length} sensor(s), ${s.took_s} s` : "");
  const body = $("scan-table").querySelector("tbody");
  body.replaceChildren();
  for (const f of s.found) {
    const tr = el("tr", { class: "found" });
    const use = el("button", {}, "use");
    use.addEventListener("click", () => useSensor(f));
    const td = el("td");
    td.append(use);
    tr.append(el("td", {}, f.slave), el("td", {}, f.target || `${f.baud} 8${f.parity}${f.stop}`),
              el("td", {}, f.map_version), td);
    body.append(tr);
  }
  $("scan-notes").textContent = s.notes.join("\n");
  $("scan-start").disabled = s.running;
}

async function startScan() {
  try {
    showScan(await api("POST", "/api/scan", {
      baud: $("scan-baud").value, parity: $("scan-parity").value,
      slaves: $("scan-slaves").value, timeout: Number($("scan-timeout").value) }));
    followScan();
  } catch (e) {
    say("scan: " + e.message, false);
  }
}

async function followScan() {
  const s = await api("GET", "/api/scan");
  showScan(s);
  if (s.running) setTimeout(followScan, 300);
}

async function useSensor(f) {
  try {
    const r = await api("POST", "/api/connect", { slave: Number(f.slave), baud: f.baud ? Number(f.baud) : null,
                                                  parity: f.parity || null });
    $("link").textContent = r.link;
    say("now: " + r.link);
    loadConfig();
  } catch (e) {
    say("use: " + e.message, false);
  }
}

// ---------------------------------------------------------------- start

// The bus scan needs no answer from the sensor (it is how one finds a
// sensor whose address or line settings are not known): it works from the
// first moment, before the rest of the page, once.
function startScanControls() {
  if (startScanControls.done) return;
  startScanControls.done = true;
  $("scan-start").addEventListener("click", startScan);
  followScan();
}

async function start() {
  startScanControls();
  try {
    state.info = await api("GET", "/api/info");
  } catch (e) {
    $("link").textContent = "no sensor: " + e.message;
    setTimeout(start, 2000);
    return;
  }
  state.registers = state.info.registers;
  $("link").textContent = state.info.link + ` (register map ${state.info.settings.map_version}, firmware ${state.info.settings.firmware_version})`;
  if (state.info.kind === "tcp") $("scan-slaves").value = "1";
  buildStatusBits();
  buildForm();
  $("config-form").addEventListener("submit", writeConfig);
  $("config-reload").addEventListener("click", loadConfig);
  for (const c of state.info.commands) $("cmd-" + c).addEventListener("click", () => command(c));
  $("cmd-preset").addEventListener("click", preset);
  $("backup").addEventListener("click", backup);
  $("restore").addEventListener("click", restore);
  $("manifest").addEventListener("click", applyManifest);
  $("snap-take").addEventListener("click", takeSnapshot);
  setInterval(() => { if ($("snap-auto").checked) takeSnapshot(); }, 1000);
  await loadConfig();
  poll();
  takeSnapshot();
  document.body.dataset.ready = "1";
}

start();

// Interactive report of one laksa-ocp run: a 3-D scene (orthographic, drawn on a canvas),
// a time slider with a play button, and time series linked to the slider. No network,
// no libraries: the data sit in the page as base64 little-endian float32 arrays.
(function () {
  "use strict";
  const DATA = JSON.parse(document.getElementById("report-data").textContent);

  function floats(b64) {
    const bin = atob(b64);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Float32Array(bytes.buffer);
  }

  // ---- data -------------------------------------------------------------------------
  const scene = DATA.scene;
  const frameT = floats(scene.t);
  const nFrames = frameT.length;
  const parts = scene.parts.map((p) => ({ ...p, xyz: floats(p.data) }));
  const focus = floats(scene.focus);
  const path = floats(scene.path);
  const series = DATA.series;
  const seriesT = floats(series.t);
  const signals = {};
  for (const s of series.signals) signals[s.name] = { unit: s.unit, y: floats(s.data) };

  // bounding box of everything drawn
  let lo = [0, 0, 0], hi = [0, 0, 0];
  function grow(a) {
    for (let i = 0; i + 2 < a.length; i += 3) {
      for (let k = 0; k < 3; k++) {
        const v = a[i + k];
        if (Number.isFinite(v)) { if (v < lo[k]) lo[k] = v; if (v > hi[k]) hi[k] = v; }
      }
    }
  }
  parts.forEach((p) => grow(p.xyz));
  grow(path);
  const centre = [0, 1, 2].map((k) => 0.5 * (lo[k] + hi[k]));
  const radius = Math.max(1e-3, 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]));

  // ---- state --------------------------------------------------------------------------
  const view = { az: -0.6, el: 0.35, zoom: 1.0, follow: false };
  let frame = 0, playing = false, speed = 1.0, lastStamp = null, playTime = frameT[0];
  const stats = { drawnParts: 0, partCentres: {}, focusScreen: [NaN, NaN], draws: 0 };

  // ---- 3-D projection -------------------------------------------------------------------
  const canvas = document.getElementById("scene");
  const ctx = canvas.getContext("2d");

  function fitCanvas(c) {
    const r = c.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(10, Math.round(r.width * dpr)), h = Math.max(10, Math.round(r.height * dpr));
    if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
    return dpr;
  }

  // a view: the rectangle of the canvas it fills and whether it follows the vehicle
  function camera(vp, follow) {
    const c = follow ? [focus[3 * frame], focus[3 * frame + 1], focus[3 * frame + 2]] : centre;
    const half = follow ? scene.close_up : radius;
    const scale = (0.5 * Math.min(vp.w, vp.h) / half) * (follow === view.follow ? view.zoom : 1);
    const ca = Math.cos(view.az), sa = Math.sin(view.az), ce = Math.cos(view.el), se = Math.sin(view.el);
    const cx = vp.x + vp.w / 2, cy = vp.y + vp.h / 2;
    return function (x, y, z) {
      const dx = x - c[0], dy = y - c[1], dz = z - c[2];
      const u = ca * dx - sa * dy; // screen right
      const v = sa * dx + ca * dy; // into the screen before tilting
      const sy = ce * dz - se * v; // screen up
      const depth = se * dz + ce * v;
      return [cx + scale * u, cy - scale * sy, depth];
    };
  }

  function niceStep(raw) {
    const p = Math.pow(10, Math.floor(Math.log10(raw)));
    const m = raw / p;
    return (m < 2 ? 1 : m < 5 ? 2 : 5) * p;
  }

  function drawGround(P, follow) {
    const span = follow ? 3 * scene.close_up : 0.7 * Math.max(hi[0] - lo[0], hi[1] - lo[1], 1);
    const step = niceStep(span / 5);
    const cx = follow ? focus[3 * frame] : centre[0], cy = follow ? focus[3 * frame + 1] : centre[1];
    const x0 = Math.floor((cx - span) / step) * step, y0 = Math.floor((cy - span) / step) * step;
    ctx.strokeStyle = "rgba(90,120,90,0.22)";
    ctx.lineWidth = 1;
    ctx.beginPath();
    for (let x = x0; x <= cx + span; x += step) {
      const a = P(x, y0, 0), b = P(x, cy + span, 0);
      ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
    }
    for (let y = y0; y <= cy + span; y += step) {
      const a = P(x0, y, 0), b = P(cx + span, y, 0);
      ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
    }
    ctx.stroke();
    const o = P(0, 0, 0);
    ctx.fillStyle = "#333";
    ctx.beginPath(); ctx.arc(o[0], o[1], 3, 0, 2 * Math.PI); ctx.fill();
  }

  function drawView(vp, follow, dpr) {
    ctx.save();
    ctx.beginPath(); ctx.rect(vp.x, vp.y, vp.w, vp.h); ctx.clip();
    const P = camera(vp, follow);
    drawGround(P, follow);
    // trace of the vehicle
    ctx.strokeStyle = "rgba(44,127,184,0.3)";
    ctx.lineWidth = dpr;
    ctx.beginPath();
    for (let i = 0; i + 2 < path.length; i += 3) {
      const s = P(path[i], path[i + 1], path[i + 2]);
      if (i === 0) ctx.moveTo(s[0], s[1]); else ctx.lineTo(s[0], s[1]);
    }
    ctx.stroke();
    // parts, far ones first
    const items = [];
    for (const p of parts) {
      const base = frame * p.n * 3, pts = [];
      let depth = 0;
      for (let j = 0; j < p.n; j++) {
        const s = P(p.xyz[base + 3 * j], p.xyz[base + 3 * j + 1], p.xyz[base + 3 * j + 2]);
        pts.push(s);
        depth += s[2];
      }
      items.push({ p, pts, depth: depth / p.n });
    }
    items.sort((a, b) => b.depth - a.depth);
    let drawn = 0;
    const centres = {};
    for (const { p, pts } of items) {
      if (pts.some((s) => !Number.isFinite(s[0]) || !Number.isFinite(s[1]))) continue;
      drawn++;
      centres[p.name] = [pts.reduce((a, s) => a + s[0], 0) / pts.length / dpr, pts.reduce((a, s) => a + s[1], 0) / pts.length / dpr];
      ctx.lineWidth = p.width * dpr;
      ctx.strokeStyle = p.color;
      ctx.fillStyle = p.color;
      if (p.kind === "points") {
        for (const s of pts) { ctx.beginPath(); ctx.arc(s[0], s[1], p.width * dpr, 0, 2 * Math.PI); ctx.fill(); }
        continue;
      }
      ctx.beginPath();
      pts.forEach((s, j) => (j === 0 ? ctx.moveTo(s[0], s[1]) : ctx.lineTo(s[0], s[1])));
      if (p.kind === "surface") {
        ctx.closePath();
        ctx.globalAlpha = 0.45; ctx.fill(); ctx.globalAlpha = 1.0;
      }
      ctx.stroke();
    }
    ctx.restore();
    return { drawn, centres, focus: P(focus[3 * frame], focus[3 * frame + 1], focus[3 * frame + 2]) };
  }

  function drawScene() {
    const dpr = fitCanvas(canvas);
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    const main = { x: 0, y: 0, w: canvas.width, h: canvas.height };
    const res = drawView(main, view.follow, dpr);
    // inset: the other view (close-up of the vehicle, or the whole system when following)
    const iw = Math.round(0.32 * canvas.width), ih = Math.round(0.36 * canvas.height);
    const inset = { x: canvas.width - iw - 8 * dpr, y: 8 * dpr, w: iw, h: ih };
    ctx.fillStyle = "rgba(255,255,255,0.85)";
    ctx.fillRect(inset.x, inset.y, inset.w, inset.h);
    drawView(inset, !view.follow, dpr);
    ctx.strokeStyle = "#999"; ctx.lineWidth = dpr;
    ctx.strokeRect(inset.x, inset.y, inset.w, inset.h);
    ctx.fillStyle = "#666"; ctx.font = `${11 * dpr}px sans-serif`;
    ctx.fillText(view.follow ? "whole system" : "close-up", inset.x + 6 * dpr, inset.y + inset.h - 6 * dpr);
    stats.drawnParts = res.drawn;
    stats.partCentres = res.centres; // screen centre [CSS px] of each part drawn in the main view
    stats.focusScreen = [res.focus[0] / dpr, res.focus[1] / dpr];
    stats.draws++;
  }

  // ---- time series ------------------------------------------------------------------------
  const palette = ["#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#666666"];
  const charts = [];

  function nearestFrame(t) {
    let a = 0, b = nFrames - 1;
    while (b - a > 1) { const m = (a + b) >> 1; if (frameT[m] <= t) a = m; else b = m; }
    return Math.abs(frameT[a] - t) <= Math.abs(frameT[b] - t) ? a : b;
  }

  function valueAt(y, t) {
    let a = 0, b = seriesT.length - 1;
    if (t <= seriesT[0]) return y[0];
    if (t >= seriesT[b]) return y[b];
    while (b - a > 1) { const m = (a + b) >> 1; if (seriesT[m] <= t) a = m; else b = m; }
    const w = (t - seriesT[a]) / (seriesT[b] - seriesT[a] || 1);
    return y[a] + w * (y[b] - y[a]);
  }

  function addChart(title, names) {
    names = names.filter((n) => n in signals);
    if (!names.length) return;
    const box = document.createElement("div");
    box.className = "chart";
    const c = document.createElement("canvas");
    const rm = document.createElement("button");
    rm.className = "remove"; rm.textContent = "remove";
    box.append(c, rm);
    document.getElementById("charts").append(box);
    const chart = { title, names, canvas: c, box };
    charts.push(chart);
    rm.onclick = () => { box.remove(); charts.splice(charts.indexOf(chart), 1); };
    const pick = (ev) => {
      const r = c.getBoundingClientRect();
      const x = (ev.clientX - r.left) / r.width;
      const t0 = seriesT[0], t1 = seriesT[seriesT.length - 1];
      const left = chart.plotLeft, right = chart.plotRight;
      const t = t0 + ((x * r.width - left) / Math.max(1, right - left)) * (t1 - t0);
      setFrame(nearestFrame(t));
    };
    c.addEventListener("mousedown", (ev) => { pick(ev); c.onmousemove = pick; });
    window.addEventListener("mouseup", () => { c.onmousemove = null; });
    drawChart(chart);
  }

  function drawChart(ch) {
    const c = ch.canvas, g = c.getContext("2d");
    const dpr = fitCanvas(c);
    const W = c.width / dpr, H = c.height / dpr;
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, W, H);
    const L = 58, R = W - 10, T = 20, B = H - 22;
    ch.plotLeft = L; ch.plotRight = R;
    const t0 = seriesT[0], t1 = seriesT[seriesT.length - 1];
    let ymin = Infinity, ymax = -Infinity;
    for (const n of ch.names) for (const v of signals[n].y) if (Number.isFinite(v)) { ymin = Math.min(ymin, v); ymax = Math.max(ymax, v); }
    if (!Number.isFinite(ymin)) { ymin = -1; ymax = 1; }
    if (ymax - ymin < 1e-12) { ymin -= 1; ymax += 1; }
    const pad = 0.05 * (ymax - ymin); ymin -= pad; ymax += pad;
    const X = (t) => L + ((t - t0) / (t1 - t0 || 1)) * (R - L);
    const Y = (v) => B - ((v - ymin) / (ymax - ymin)) * (B - T);
    g.strokeStyle = "#ccc"; g.lineWidth = 1; g.strokeRect(L, T, R - L, B - T);
    g.fillStyle = "#666"; g.font = "11px sans-serif";
    g.textAlign = "right";
    for (let k = 0; k <= 4; k++) {
      const v = ymin + (k / 4) * (ymax - ymin);
      g.fillText(v.toPrecision(4), L - 4, Y(v) + 4);
    }
    g.textAlign = "center";
    for (let k = 0; k <= 5; k++) { const t = t0 + (k / 5) * (t1 - t0); g.fillText(t.toFixed(2), X(t), H - 6); }
    const now = frameT[frame];
    let legendX = L;
    g.textAlign = "left";
    ch.names.forEach((n, i) => {
      const s = signals[n];
      g.strokeStyle = palette[i % palette.length]; g.lineWidth = 1.4;
      g.beginPath();
      let started = false;
      for (let j = 0; j < seriesT.length; j++) {
        const v = s.y[j];
        if (!Number.isFinite(v)) { started = false; continue; }
        if (!started) { g.moveTo(X(seriesT[j]), Y(v)); started = true; } else g.lineTo(X(seriesT[j]), Y(v));
      }
      g.stroke();
      const label = `${n} = ${valueAt(s.y, now).toPrecision(5)} ${s.unit}`;
      g.fillStyle = palette[i % palette.length];
      g.fillText(label, legendX, 13);
      legendX += g.measureText(label).width + 14;
    });
    g.strokeStyle = "#b2182b"; g.lineWidth = 1.2;
    g.beginPath(); g.moveTo(X(now), T); g.lineTo(X(now), B); g.stroke();
  }

  // ---- controls -----------------------------------------------------------------------------
  const slider = document.getElementById("slider");
  const timeLabel = document.getElementById("time");
  const playButton = document.getElementById("play");
  slider.max = String(nFrames - 1);

  function setFrame(i) {
    frame = Math.max(0, Math.min(nFrames - 1, i | 0));
    slider.value = String(frame);
    if (!playing) playTime = frameT[frame];
    timeLabel.textContent = `t = ${frameT[frame].toFixed(3)} s`;
    drawScene();
    charts.forEach(drawChart);
  }

  slider.addEventListener("input", () => setFrame(parseInt(slider.value, 10)));
  playButton.addEventListener("click", () => {
    playing = !playing;
    playButton.textContent = playing ? "Pause" : "Play";
    if (playing) {
      if (frame >= nFrames - 1) setFrame(0);
      playTime = frameT[frame]; lastStamp = null;
      requestAnimationFrame(tick);
    }
  });
  function tick(stamp) {
    if (!playing) return;
    if (lastStamp !== null) playTime += ((stamp - lastStamp) / 1000) * speed;
    lastStamp = stamp;
    if (playTime >= frameT[nFrames - 1]) { playTime = frameT[nFrames - 1]; playing = false; playButton.textContent = "Play"; }
    setFrame(nearestFrame(playTime));
    if (playing) requestAnimationFrame(tick);
  }
  document.getElementById("speed").addEventListener("change", (ev) => { speed = parseFloat(ev.target.value); });
  document.getElementById("follow").addEventListener("change", (ev) => { view.follow = ev.target.checked; view.zoom = 1; drawScene(); });
  document.getElementById("reset").addEventListener("click", () => { view.az = -0.6; view.el = 0.35; view.zoom = 1; drawScene(); });

  let drag = null;
  canvas.addEventListener("pointerdown", (ev) => { drag = [ev.clientX, ev.clientY]; canvas.setPointerCapture(ev.pointerId); });
  canvas.addEventListener("pointermove", (ev) => {
    if (!drag) return;
    view.az -= (ev.clientX - drag[0]) * 0.01;
    view.el = Math.max(-1.55, Math.min(1.55, view.el + (ev.clientY - drag[1]) * 0.01));
    drag = [ev.clientX, ev.clientY];
    drawScene();
  });
  canvas.addEventListener("pointerup", () => { drag = null; });
  canvas.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    view.zoom = Math.max(0.05, Math.min(200, view.zoom * Math.exp(-ev.deltaY * 0.0015)));
    drawScene();
  }, { passive: false });
  window.addEventListener("resize", () => { drawScene(); charts.forEach(drawChart); });

  // ---- page ---------------------------------------------------------------------------------
  document.getElementById("legend").innerHTML = DATA.legend
    .map(([color, label]) => `<span><i style="background:${color}"></i>${label}</span>`)
    .join("");
  const table = document.getElementById("summary");
  for (const [k, v] of DATA.summary) {
    const tr = table.insertRow();
    tr.insertCell().textContent = k;
    tr.insertCell().textContent = v;
  }
  const warn = document.getElementById("warnings");
  for (const w of DATA.warnings) { const li = document.createElement("li"); li.textContent = w; warn.append(li); }
  if (!DATA.warnings.length) warn.outerHTML = '<p class="hint">No warnings.</p>';
  const add = document.getElementById("add");
  for (const s of series.signals) { const o = document.createElement("option"); o.value = s.name; o.textContent = `${s.name} [${s.unit}]`; add.append(o); }
  add.addEventListener("change", () => { if (add.value) addChart(add.value, [add.value]); add.value = ""; });
  for (const panel of series.panels) addChart(panel.title, panel.signals);
  setFrame(0);

  // for tests and scripting
  window.laksaReport = {
    nFrames,
    get frame() { return frame; },
    setFrame,
    time: () => frameT[frame],
    stats,
    charts: () => charts.length,
  };
})();

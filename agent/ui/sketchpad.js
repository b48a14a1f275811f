// The sketch pad: draw a CoM path, ask /api/query as the stroke changes, run it with /api/run.
"use strict";

const PX_PER_M = 100;  // the 400 px pad spans 4 m
const MAX_RUN_S = 120;
const $ = (id) => document.getElementById(id);
const pad = $("pad"), plot = $("plot");
const state = {stroke: [], drawing: false, classes: {}, inFlight: false, pending: false,
               secondsEdited: false};

function padPoint(event) {
  const rect = pad.getBoundingClientRect();
  return [(event.clientX - rect.left) * pad.width / rect.width,
          (event.clientY - rect.top) * pad.height / rect.height];
}

function metres(point) {  // x right, y up the page
  return [point[0] / PX_PER_M, (pad.height - point[1]) / PX_PER_M];
}

function drawPad() {
  const ctx = pad.getContext("2d");
  ctx.fillStyle = "#fff";
  ctx.fillRect(0, 0, pad.width, pad.height);
  for (let k = 0; k * PX_PER_M / 2 <= pad.width; k++) {
    const at = Math.round(k * PX_PER_M / 2) + 0.5;
    ctx.strokeStyle = k % 2 ? "#eee" : "#d6d6d6";
    ctx.beginPath();
    ctx.moveTo(at, 0); ctx.lineTo(at, pad.height);
    ctx.moveTo(0, pad.height - at); ctx.lineTo(pad.width, pad.height - at);
    ctx.stroke();
  }
  if (!state.stroke.length) return;
  ctx.strokeStyle = "#1f5fa8"; ctx.lineWidth = 4; ctx.lineJoin = ctx.lineCap = "round";
  ctx.beginPath();
  state.stroke.forEach(([x, y], k) => (k ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
  ctx.stroke();
  ctx.lineWidth = 1;
  ctx.fillStyle = "#2a9d3a";
  ctx.beginPath();
  ctx.arc(state.stroke[0][0], state.stroke[0][1], 7, 0, 2 * Math.PI);
  ctx.fill();
}

function sketch() {
  const env = {env_class: $("env-class").value};
  for (const name of ["friction", "flatness", "slope_rad"]) env[name] = Number($(name).value);
  return {points: state.stroke.map(metres), speed_mps: Number($("speed").value), env};
}

function problems(answer) {  // a 422's fields and messages, or any other error's text
  if (Array.isArray(answer.detail)) {
    return answer.detail.map((d) => `${d.loc.slice(1).join(".") || "body"}: ${d.msg}`)
      .join("; ");
  }
  return String(answer.detail || answer);
}

function requestQuery() {
  if (state.stroke.length < 2) return;
  if (state.inFlight) { state.pending = true; return; }
  sendQuery();
}

async function sendQuery() {
  state.inFlight = true;
  state.pending = false;
  try {
    const response = await fetch("/api/query", {method: "POST", body: JSON.stringify(
      {...sketch(), k: 5}), headers: {"Content-Type": "application/json"}});
    const answer = await response.json();
    if (response.ok) showAnswer(answer);
    else $("error").textContent = problems(answer);
  } catch (err) {
    $("error").textContent = String(err);
  } finally {
    state.inFlight = false;
    if (state.pending) sendQuery();
  }
}

function cell(row, text) {
  const td = row.insertCell();
  td.textContent = text;
  return td;
}

function showAnswer(answer) {
  $("error").textContent = "";
  const body = $("ranked");
  body.replaceChildren();
  for (const r of answer.ranked) {
    const row = body.insertRow();
    cell(row, r.skill);
    for (const v of [r.score, r.score_task, r.score_env]) cell(row, v.toFixed(3));
  }
  $("mode").textContent = answer.mode;
  $("mode").className = answer.mode;
  plotProfile(answer.profile_times_s, answer.profile);
  if (!state.secondsEdited) $("seconds").value = Math.min(answer.walk_s, MAX_RUN_S).toFixed(1);
  $("run").disabled = false;
  $("run-state").textContent = "ready";
}

function plotProfile(times, rows) {
  const ctx = plot.getContext("2d"), w = plot.width, h = plot.height;
  const left = 44, right = 10, top = 22, bottom = 30;
  const series = [
    {name: "speed |v| (m/s)", color: "#1f5fa8", values: rows.map((r) => r[3])},
    {name: "yaw rate (rad/s)", color: "#d1495b", values: rows.map((r) => (r[4] - r[5]) * r[6])}];
  const extent = Math.max(0.5, ...series.flatMap((s) => s.values.map(Math.abs)));
  const yMax = Math.ceil(extent * 1.1 * 2) / 2;
  const x = (t) => left + (t - times[0]) / (times.at(-1) - times[0]) * (w - left - right);
  const y = (v) => top + (yMax - v) / (2 * yMax) * (h - top - bottom);
  ctx.fillStyle = "#fff";
  ctx.fillRect(0, 0, w, h);
  ctx.font = "11px system-ui, sans-serif";
  ctx.fillStyle = "#555";
  ctx.strokeStyle = "#ddd";
  ctx.textAlign = "right";
  for (const v of [-yMax, -yMax / 2, 0, yMax / 2, yMax]) {
    ctx.beginPath(); ctx.moveTo(left, y(v)); ctx.lineTo(w - right, y(v)); ctx.stroke();
    ctx.fillText(v.toFixed(2), left - 4, y(v) + 4);
  }
  ctx.textAlign = "center";
  for (const t of times.filter((_, k) => k % 2 === 0)) ctx.fillText(t.toFixed(1), x(t), h - 14);
  ctx.fillText("time after the start (s)", (left + w - right) / 2, h - 2);
  series.forEach((s, k) => {
    ctx.strokeStyle = ctx.fillStyle = s.color;
    ctx.lineWidth = 2;
    ctx.beginPath();
    s.values.forEach((v, i) => (i ? ctx.lineTo(x(times[i]), y(v)) : ctx.moveTo(x(times[i]), y(v))));
    ctx.stroke();
    s.values.forEach((v, i) => ctx.fillRect(x(times[i]) - 2, y(v) - 2, 5, 5));
    ctx.textAlign = "left";
    ctx.fillText(s.name, left + 8 + k * 170, 12);
  });
  ctx.lineWidth = 1;
}

function showSlider(name) {
  const slider = $(name);
  slider.parentElement.querySelector("output").textContent = Number(slider.value).toFixed(3);
}

function pickClass() {
  const ranges = state.classes[$("env-class").value];
  for (const name of ["friction", "flatness", "slope_rad"]) {
    const [low, high] = ranges[name], slider = $(name);
    slider.min = low; slider.max = high;
    slider.step = high > low ? (high - low) / 100 : 1;
    slider.value = (low + high) / 2;
    slider.disabled = !(high > low);
    showSlider(name);
  }
  requestQuery();
}

async function loadTerrains() {
  const classes = await (await fetch("/api/terrains")).json();
  const select = $("env-class");
  for (const c of classes) {
    state.classes[c.name] = c;
    select.add(new Option(c.name, c.name, c.name === "Indoor Floor", c.name === "Indoor Floor"));
  }
  pickClass();
}

function describe(record) {  // a decision log line's skill, or what else it says
  if (record.skill) return `${record.mode ? record.mode + ": " : ""}${record.skill}`;
  const rest = Object.entries(record).filter(([k]) => !["t_s", "event", "x_m"].includes(k));
  return rest.map(([k, v]) => `${k} ${JSON.stringify(v)}`).join(", ");
}

function showRun(run) {
  const p = run.progress;
  $("run-progress").value = p ? Math.min(1, p.t_s / run.seconds) : 0;
  const where = p ? `: t ${p.t_s.toFixed(1)} of ${run.seconds.toFixed(1)} s, x ${p.x_m.toFixed(2)}`
    + ` m, ${p.mode} ${p.skill}, falls ${p.falls}` : "";
  $("run-state").textContent = run.state + where + (run.error ? `: ${run.error}` : "");
  if (run.state !== "done") return;
  const s = run.summary;
  $("summary").textContent = `walked ${s.distance_m} m in ${s.sim_s} simulated s `
    + `(${s.wall_s} s of wall time), falls ${s.falls}, modes ${s.modes_used.join(", ")}`;
  const body = $("decisions").tBodies[0];
  body.replaceChildren();
  for (const record of run.decisions) {
    const row = body.insertRow();
    [record.t_s, record.event, record.x_m ?? "", describe(record)].forEach((v) => cell(row, v));
  }
  if (run.video) {
    $("video").src = run.video;
    $("video").play().catch(() => {});  // a browser that refuses autoplay shows the controls
  }
}

async function poll(id) {
  try {
    const response = await fetch(`/api/run/${id}`);
    const run = await response.json();
    if (!response.ok) throw new Error(problems(run));
    showRun(run);
    if (run.state === "queued" || run.state === "running") {
      setTimeout(() => poll(id), 400);
      return;
    }
  } catch (err) {
    $("run-state").textContent = String(err);
  }
  $("run").disabled = false;
}

async function startRun() {
  $("run").disabled = true;
  const body = {...sketch(), seconds: Number($("seconds").value), pushes: $("pushes").checked};
  const response = await fetch("/api/run", {method: "POST", body: JSON.stringify(body),
                                            headers: {"Content-Type": "application/json"}});
  const run = await response.json();
  if (!response.ok) {
    $("run-state").textContent = problems(run);
    $("run").disabled = false;
    return;
  }
  showRun(run);
  poll(run.id);
}

pad.addEventListener("pointerdown", (event) => {
  pad.setPointerCapture(event.pointerId);
  state.drawing = true;
  state.stroke = [padPoint(event)];
  drawPad();
});
pad.addEventListener("pointermove", (event) => {
  if (!state.drawing) return;
  const point = padPoint(event), last = state.stroke.at(-1);
  if (Math.hypot(point[0] - last[0], point[1] - last[1]) < 2) return;
  state.stroke.push(point);
  drawPad();
  requestQuery();
});
for (const name of ["pointerup", "pointercancel"]) {
  pad.addEventListener(name, () => { state.drawing = false; requestQuery(); });
}
$("clear").addEventListener("click", () => { state.stroke = []; drawPad(); });
$("speed").addEventListener("input", requestQuery);
$("env-class").addEventListener("change", pickClass);
for (const name of ["friction", "flatness", "slope_rad"]) {
  $(name).addEventListener("input", () => { showSlider(name); requestQuery(); });
}
$("seconds").addEventListener("input", () => { state.secondsEdited = true; });
$("run").addEventListener("click", startRun);
drawPad();
loadTerrains();

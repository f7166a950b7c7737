// evoctf dashboard: small, dependency-free. Pages are rendered on the
// server; this script keeps them live through /api/events (server-sent
// events) and drives the buttons.
"use strict";

const token = () => localStorage.getItem("evoctf-token") || "";

async function api(method, url, body) {
  const headers = { "content-type": "application/json" };
  if (token()) headers.authorization = "Bearer " + token();
  const r = await fetch(url, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  const text = await r.text();
  let json = null;
  try { json = JSON.parse(text); } catch (_) { /* not JSON */ }
  // A read refused (reads are private and the session ended): log in
  // again, and come back here.
  if (r.status === 401 && method === "GET") {
    window.location.href = "/login?next=" + encodeURIComponent(window.location.pathname + window.location.search);
  }
  if (!r.ok) throw new Error(json && json.error ? json.error.message : r.status + " " + r.statusText);
  return json;
}

function say(message, bad) {
  const el = document.getElementById("message");
  if (!el) return;
  el.textContent = message;
  el.className = bad ? "bad" : "good";
}

function events(handler) {
  const source = new EventSource("/api/events");
  source.onmessage = (e) => handler(JSON.parse(e.data));
  return source;
}

// --- the runs page -------------------------------------------------------

function tagLinks(tags) {
  return (tags || []).map((t) => `<a class="tag" href="/?tag=${encodeURIComponent(t)}">${escapeHtml(t)}</a>`).join(" ");
}

async function refreshRuns() {
  const table = document.getElementById("runs");
  if (!table) return;
  const tag = table.dataset.tag;
  const runs = await api("GET", "/api/runs" + (tag ? `?tag=${encodeURIComponent(tag)}` : ""));
  const body = table.querySelector("tbody");
  body.innerHTML = "";
  for (const r of runs.items) {
    const tr = document.createElement("tr");
    tr.dataset.run = r.id;
    const pct = Math.round((100 * r.generations_done) / r.generations);
    const ticked = picked.has(r.id) ? " checked" : "";
    tr.innerHTML =
      `<td><input class="pick" type="checkbox" value="${r.id}"${ticked}></td><td><a href="/runs/${r.id}">${r.id}</a></td><td>${escapeHtml(r.name)}</td><td class="tags">${tagLinks(r.tags)}</td>` +
      `<td class="status ${r.status}">${r.status}</td>` +
      `<td><progress max="${r.generations}" value="${r.generations_done}"></progress> ${r.generations_done}/${r.generations} (${pct}%)</td>` +
      `<td class="rate" data-run="${r.id}"></td><td></td>`;
    const actions = tr.lastElementChild;
    if (r.status === "running" || r.status === "paused") {
      const b = document.createElement("button");
      b.textContent = r.status === "running" ? "pause" : "resume";
      b.onclick = () => api("POST", `/api/runs/${r.id}/${b.textContent}`).then(refreshRuns, (e) => say(e.message, true));
      actions.appendChild(b);
    }
    if (r.status !== "running") {
      // A running run is paused first (the API refuses it otherwise).
      const d = document.createElement("button");
      d.textContent = "delete";
      d.className = "delete";
      d.onclick = () => {
        if (!confirm(`Delete run ${r.id} (${r.name}) and everything stored of it? This cannot be undone.`)) return;
        api("DELETE", `/api/runs/${r.id}`).then((done) => {
          say(`run ${r.id} deleted: ${done.games} games, ${done.genomes} genomes, ${Math.round(done.bytes_freed / 1024)} KiB given back`);
          refreshRuns();
        }, (e) => say(e.message, true));
      };
      actions.appendChild(d);
    }
    body.appendChild(tr);
  }
}

const seen = {};
function rate(run) {
  // Generations per second over the last events seen.
  const now = performance.now();
  const s = (seen[run] = seen[run] || []);
  s.push(now);
  while (s.length > 20) s.shift();
  return s.length > 1 ? ((s.length - 1) * 1000) / (now - s[0]) : null;
}

// Runs ticked for comparison (kept across the table's refreshes).
const picked = new Set();

function initRuns() {
  const compare = document.getElementById("compare");
  const table = document.getElementById("runs");
  const sync = () => { compare.disabled = picked.size < 2 || picked.size > 6; };
  table.addEventListener("change", (e) => {
    if (!e.target.classList.contains("pick")) return;
    const id = Number(e.target.value);
    if (e.target.checked) picked.add(id); else picked.delete(id);
    sync();
  });
  compare.onclick = () => { window.location.href = `/compare?runs=${Array.from(picked).sort((a, b) => a - b).join(",")}`; };
  refreshRuns().catch((e) => say(e.message, true));
  const form = document.getElementById("create");
  form.onsubmit = async (e) => {
    e.preventDefault();
    const f = new FormData(form);
    const config = {};
    for (const [k, v] of f.entries()) {
      if (v === "" || k === "token") continue;
      config[k] = ["population", "generations", "seed"].includes(k) ? Number(v) : v;
    }
    if (f.get("token")) localStorage.setItem("evoctf-token", f.get("token"));
    try {
      const run = await api("POST", "/api/runs", config);
      say(`run ${run.id} created`);
      refreshRuns();
    } catch (err) {
      say(err.message, true);
    }
  };
  let pending = null;
  events((e) => {
    if (e.type === "generation") {
      const r = rate(e.run);
      const cell = document.querySelector(`.rate[data-run="${e.run}"]`);
      if (cell && r) cell.textContent = r.toFixed(1) + " gen/s";
    }
    // Coalesce bursts of events into one refresh.
    if (!pending) pending = setTimeout(() => { pending = null; refreshRuns(); }, 250);
  });
}

// --- a run's page --------------------------------------------------------

// How the charts are looked at: the smoothing and the generations shown
// (the page's controls), as the charts' query.
function chartQuery() {
  const q = new URLSearchParams();
  const smooth = Number(document.getElementById("smooth").value);
  if (smooth > 1) q.set("smooth", smooth);
  for (const end of ["from", "to"]) {
    const v = document.getElementById(end).value;
    if (v !== "") q.set(end, v);
  }
  const s = q.toString();
  return s ? "?" + s : "";
}

// The hover readout: each generation's statistics are read when the
// pointer first comes to it, one row (a long run's history is not read
// whole), and kept until a rollback changes them.
const readouts = new Map();
// The run's last finished generation (-1: none yet).
let lastGeneration = -1;
// The generation under the pointer, and whether a read is on its way.
let pointed = -1;
let reading = false;

function showReadout(g, h) {
  document.getElementById("readout").textContent = h
    ? `generation ${g}: best ${h.best.toFixed(3)}, mean ${h.mean.toFixed(3)}, poorest ${h.poorest.toFixed(3)}, ${h.wins} won, ${h.positive} positive`
    : "";
}

// Reads the generation under the pointer, then the next one it moved to
// meanwhile: one request at a time, however fast the pointer moves.
function readPointed(id) {
  const g = pointed;
  if (reading || g < 0 || readouts.has(g)) return;
  reading = true;
  api("GET", `/api/runs/${id}/generations?offset=${g}&limit=1`)
    .then((page) => {
      const h = page.items[0];
      if (h && h.generation === g) readouts.set(g, h);
      if (pointed === g) showReadout(g, readouts.get(g));
    })
    .catch(() => {})
    .finally(() => {
      reading = false;
      if (pointed !== g) readPointed(id);
    });
}

// The generation under the pointer on a chart: its plot spans x 50..630 of
// the chart's 640, from the first generation shown to the last.
function readout(id, e) {
  const svg = e.currentTarget.querySelector("svg");
  if (!svg || lastGeneration < 0) return;
  const box = svg.getBoundingClientRect();
  const x = ((e.clientX - box.left) * 640) / box.width;
  const from = Number(document.getElementById("from").value || 0);
  const lastShown = Number(document.getElementById("to").value || lastGeneration);
  const to = Math.max(from + 1, Math.min(lastShown, lastGeneration));
  const g = Math.round(from + ((x - 50) / 580) * (to - from));
  pointed = g >= 0 && g <= lastGeneration ? g : -1;
  if (pointed < 0) return showReadout(g, null);
  if (readouts.has(g)) return showReadout(g, readouts.get(g));
  readPointed(id);
}

async function refreshRun(id) {
  const view = chartQuery();
  const [run, fitness, wins] = await Promise.all([
    api("GET", `/api/runs/${id}`),
    fetch(`/api/runs/${id}/charts/fitness.svg${view}`).then((r) => r.text()),
    fetch(`/api/runs/${id}/charts/wins.svg${view}`).then((r) => r.text()),
  ]);
  document.getElementById("status").textContent = run.status;
  document.getElementById("status").className = "status " + run.status;
  document.getElementById("run-error").textContent = run.error ? ` (${run.error})` : "";
  document.getElementById("done").textContent = run.generations_done;
  lastGeneration = run.generations_done - 1;
  document.getElementById("fitness").innerHTML = fitness;
  document.getElementById("wins").innerHTML = wins;
  const button = document.getElementById("toggle");
  if (button) {
    button.hidden = !(run.status === "running" || run.status === "paused");
    button.textContent = run.status === "running" ? "pause" : "resume";
  }
}

async function refreshChampion(id) {
  const r = await fetch(`/api/runs/${id}/champion.svg`);
  if (r.ok) document.getElementById("network").innerHTML = await r.text();
}

async function refreshWorkers() {
  const w = await api("GET", "/api/workers");
  const el = document.getElementById("workers");
  if (!el) return;
  // Throughput: results accepted per second between joining and last seen.
  const rate = (x) => {
    const s = (Date.parse(x.last_seen) - Date.parse(x.joined_at)) / 1000;
    return s > 0 ? (x.games / s).toFixed(1) + " games/s" : "";
  };
  const trust = (x) => x.trust === "quarantined"
    ? `<span class="status failed" title="${escapeHtml(x.quarantine_reason || "")}">quarantined</span>`
    : escapeHtml(x.trust || "");
  // Agreed: its results another worker agreed with (this process);
  // checks passed: checks of its results it passed since it was trusted
  // (this process); credential: the one it joined with (none: the shared
  // token).
  const count = (v) => v === null || v === undefined ? "" : String(v);
  el.innerHTML = `<p>${w.connected} connected</p><table><tr><th>worker</th><th>credential</th><th>threads</th><th>games</th><th>throughput</th><th>trust</th><th>agreed</th><th title="checks of its results passed since it was trusted">checks passed</th><th>last seen</th></tr>` +
    w.items.slice(0, 20).map((x) => `<tr><td>${escapeHtml(x.name)} <small>${escapeHtml(x.id)}</small></td><td>${escapeHtml(x.credential || "")}</td><td>${x.threads}</td><td>${x.games}</td><td>${rate(x)}</td><td>${trust(x)}</td><td>${count(x.agreed)}</td><td>${count(x.checks_passed)}</td><td>${escapeHtml(x.last_seen)}</td></tr>`).join("") +
    "</table>";
}

// --- replays (Fig. 6) and the sensor view (Fig. 4b) ----------------------

// The arena is drawn once, by the server (GET /api/runs/{id}/replay.svg,
// dashboard::draw::replay_svg); playing it only moves its marks: inside
// its g.world the units are the replay's own (millimetres, y up), so a
// tick's pose is written as the replay stores it.
const viewer = { replay: null, tick: 0, timer: null };
const CLASS_COLOURS = ["#555555", "#2e86c1", "#e67e22", "#f1c40f", "#8e44ad"];
const CLASS_NAMES = ["wall", "teammate", "opponent", "own goal", "opponent goal"];

async function loadReplay(id) {
  const index = document.getElementById("replay-index").value;
  const r = await fetch(`/api/runs/${id}/replay?index=${index}`);
  if (!r.ok) return;
  // The drawing of the very replay read (a newer one may be stored meanwhile).
  const generation = r.headers.get("x-evoctf-generation");
  const [replay, drawing] = await Promise.all([
    r.json(),
    fetch(`/api/runs/${id}/replay.svg?index=${index}&generation=${generation}`).then((d) => (d.ok ? d.text() : null)),
  ]);
  if (drawing === null) return;
  viewer.replay = replay;
  document.getElementById("replay-arena").innerHTML = drawing;
  const slider = document.getElementById("replay-tick");
  slider.max = viewer.replay.outcome.ticks;
  viewer.tick = viewer.replay.outcome.ticks;
  slider.value = viewer.tick;
  drawReplay();
}

function drawReplay() {
  const rp = viewer.replay;
  const arena = document.querySelector("#replay-arena svg");
  if (!rp || !arena) return;
  const t = viewer.tick;
  rp.robots.forEach((r, i) => {
    const n = Math.min(t, r.x_mm.length - 1);
    let pts = "";
    for (let k = 0; k <= n; k++) pts += `${r.x_mm[k]},${r.y_mm[k]} `;
    arena.querySelector(`.path[data-robot="${i}"]`).setAttribute("points", pts.trimEnd());
    const degrees = ((r.heading_mrad[n] / 1000) * 180) / Math.PI;
    arena.querySelector(`.robot[data-robot="${i}"]`).setAttribute("transform", `translate(${r.x_mm[n]} ${r.y_mm[n]}) rotate(${degrees.toFixed(1)})`);
  });
  const o = rp.outcome;
  document.getElementById("replay-info").textContent = `tick ${t} of ${o.ticks}; ${o.winner === "draw" ? "draw" : o.winner + " wins"}`;
  drawSensor();
}

function drawSensor() {
  const rp = viewer.replay;
  const el = document.getElementById("replay-sensor");
  if (!rp || !rp.sensor || rp.sensor.readings.length === 0) { el.innerHTML = ""; return; }
  const s = rp.sensor;
  const frame = s.readings[Math.max(0, Math.min(viewer.tick, s.readings.length) - 1)];
  const R = 180, C = 200, fov = (s.field_of_view * Math.PI) / 180, width = fov / s.sectors;
  let svg = `<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 420 260" width="420" height="260"><text x="10" y="16">robot ${s.robot}'s view (heading up)</text>`;
  for (let k = 0; k < s.sectors; k++) {
    // Sector k spans, right to left, -fov/2 + k·w … -fov/2 + (k+1)·w.
    let best = -1, near = 0;
    for (let c = 0; c < 5; c++) { const p = frame[k * 5 + c] / 255; if (p > near) { near = p; best = c; } }
    const r = best < 0 ? R : (1 - near) * R;
    const a0 = -fov / 2 + k * width, a1 = a0 + width;
    // Heading up; positive angles to the left.
    const p = (a, rr) => `${(C - rr * Math.sin(a)).toFixed(1)},${(240 - rr * Math.cos(a)).toFixed(1)}`;
    svg += `<path class="sector" d="M${C},240 L${p(a0, r)} L${p(a1, r)} Z" fill="${best < 0 ? "#eeeeee" : CLASS_COLOURS[best]}" fill-opacity="${best < 0 ? 0.6 : 0.85}" stroke="#fff" stroke-width="0.5"/>`;
  }
  CLASS_NAMES.forEach((n, i) => { svg += `<rect x="310" y="${30 + i * 16}" width="10" height="10" fill="${CLASS_COLOURS[i]}"/><text x="325" y="${39 + i * 16}" font-size="11">${n}</text>`; });
  svg += "</svg>";
  el.innerHTML = svg;
}

function initReplay(id) {
  const slider = document.getElementById("replay-tick");
  const button = document.getElementById("replay-play");
  slider.oninput = () => { viewer.tick = Number(slider.value); drawReplay(); };
  document.getElementById("replay-index").onchange = () => loadReplay(id);
  button.onclick = () => {
    if (viewer.timer) { clearInterval(viewer.timer); viewer.timer = null; button.textContent = "play"; return; }
    if (!viewer.replay) return;
    if (viewer.tick >= viewer.replay.outcome.ticks) viewer.tick = 0;
    button.textContent = "pause";
    viewer.timer = setInterval(() => {
      viewer.tick = Math.min(viewer.tick + 2, viewer.replay.outcome.ticks);
      slider.value = viewer.tick;
      drawReplay();
      if (viewer.tick >= viewer.replay.outcome.ticks) { clearInterval(viewer.timer); viewer.timer = null; button.textContent = "play"; }
    }, 40);
  };
  loadReplay(id);
}

// A new run with this run's configuration whose first controller is the
// current champion (it is stored already: its id is in the export's meta).
async function continueFromChampion(id) {
  const [run, champion] = await Promise.all([api("GET", `/api/runs/${id}`), api("GET", `/api/runs/${id}/champion`)]);
  const config = Object.assign({}, run.config, { name: `${run.name} (from run ${id}'s champion)`, seed_genomes: [champion.meta.id] });
  const created = await api("POST", "/api/runs", config);
  say(`run ${created.id} started from the champion`);
  window.location.href = `/runs/${created.id}`;
}

function initRun(id) {
  initReplay(id);
  const smooth = document.getElementById("smooth");
  const redraw = () => {
    const k = Number(smooth.value);
    document.getElementById("smooth-value").textContent = k > 1 ? `moving average of ${k}` : "off";
    refreshRun(id).catch((err) => say(err.message, true));
  };
  for (const control of ["smooth", "from", "to"]) document.getElementById(control).onchange = redraw;
  smooth.oninput = () => { document.getElementById("smooth-value").textContent = Number(smooth.value) > 1 ? `moving average of ${smooth.value}` : "off"; };
  lastGeneration = Number(document.getElementById("done").textContent) - 1;
  for (const chart of ["fitness", "wins"]) document.getElementById(chart).onmousemove = (e) => readout(id, e);
  const fork = document.getElementById("fork-form");
  if (fork) fork.onsubmit = (e) => {
    e.preventDefault();
    const body = { generation: Number(document.getElementById("fork-generation").value) };
    const changes = document.getElementById("fork-config").value.trim();
    try {
      if (changes !== "") body.config = JSON.parse(changes);
    } catch (err) {
      say(`the changes are not JSON: ${err.message}`, true);
      return;
    }
    api("POST", `/api/runs/${id}/fork`, body).then((run) => { window.location.href = `/runs/${run.id}`; }, (err) => say(err.message, true));
  };
  const annotate = document.getElementById("annotate-form");
  if (annotate) annotate.onsubmit = (e) => {
    e.preventDefault();
    const tags = document.getElementById("tags-input").value.split(",").map((t) => t.trim()).filter((t) => t !== "");
    const note = document.getElementById("note-input").value;
    // The page renders the note's markdown: load it again.
    api("PATCH", `/api/runs/${id}`, { tags, note }).then(() => window.location.reload(), (err) => say(err.message, true));
  };
  const cont = document.getElementById("continue");
  if (cont) cont.onclick = () => continueFromChampion(id).catch((e) => say(e.message, true));
  const button = document.getElementById("toggle");
  if (button) button.onclick = () => api("POST", `/api/runs/${id}/${button.textContent}`).then(() => refreshRun(id), (e) => say(e.message, true));
  refreshWorkers().catch(() => {});
  let charts = null;
  let champion = null;
  let replay = null;
  events((e) => {
    if (e.run !== id) return;
    if (e.type === "generation") lastGeneration = Math.max(lastGeneration, e.generation);
    if (e.type === "rollback") readouts.clear();
    if (!charts) charts = setTimeout(() => { charts = null; refreshRun(id).catch((err) => say(err.message, true)); }, 100);
    if (e.type === "generation" && !champion) champion = setTimeout(() => {
      champion = null;
      refreshChampion(id);
      refreshWorkers().catch(() => {});
    }, 1000);
    // The champion's replays are stored after its generation closes: show
    // the new one when it is there, but not while one plays.
    if (e.type === "replay" && !viewer.timer && !replay) replay = setTimeout(() => {
      replay = null;
      loadReplay(id);
    }, 200);
    if (e.type === "absolute") {
      fetch(`/api/runs/${id}/charts/absolute.svg`).then((r) => r.text()).then((t) => { document.getElementById("absolute").innerHTML = t; });
    }
  });
}

// --- an experiment's page -------------------------------------------------

// The page is drawn by the server; live, its parts are fetched again (at
// most every two seconds) when one of its runs moves on.
async function refreshExperiment(id) {
  const r = await fetch(`/experiments/${id}${window.location.search}`);
  if (!r.ok) return;
  const fresh = new DOMParser().parseFromString(await r.text(), "text/html");
  for (const part of ["finished", "arms", "best", "mean", "wins", "absolute", "fig8"]) {
    const now = document.getElementById(part);
    const next = fresh.getElementById(part);
    if (now && next) now.innerHTML = next.innerHTML;
  }
}

function initExperiment(id) {
  const act = (what) => api("POST", `/api/experiments/${id}/${what}`).then(() => { say(`experiment ${id}: ${what}d`); refreshExperiment(id); }, (e) => say(e.message, true));
  document.getElementById("pause-all").onclick = () => act("pause");
  document.getElementById("resume-all").onclick = () => act("resume");
  const del = document.getElementById("delete-experiment");
  del.onclick = () => {
    if (!confirm(`Delete experiment ${id} (${del.dataset.name}) and every run of it, with everything stored of them? This cannot be undone.`)) return;
    api("DELETE", `/api/experiments/${id}`).then((done) => {
      say(`experiment ${id} deleted: ${done.runs} runs, ${done.games} games, ${Math.round(done.bytes_freed / 1024)} KiB given back`);
      setTimeout(() => { window.location.href = "/"; }, 1500);
    }, (e) => say(e.message, true));
  };
  const runs = () => new Set(Array.from(document.querySelectorAll("#arms a[href^='/runs/']")).map((a) => Number(a.getAttribute("href").slice(6))));
  let pending = null;
  events((e) => {
    if (!runs().has(e.run) || pending) return;
    pending = setTimeout(() => { pending = null; refreshExperiment(id).catch(() => {}); }, 2000);
  });
}

function escapeHtml(s) {
  return String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
}

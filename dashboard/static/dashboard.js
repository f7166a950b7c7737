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

async function refreshRuns() {
  const runs = await api("GET", "/api/runs");
  const body = document.querySelector("#runs tbody");
  if (!body) return;
  body.innerHTML = "";
  for (const r of runs) {
    const tr = document.createElement("tr");
    tr.dataset.run = r.id;
    const pct = Math.round((100 * r.generations_done) / r.generations);
    tr.innerHTML =
      `<td><a href="/runs/${r.id}">${r.id}</a></td><td>${escapeHtml(r.name)}</td>` +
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

function initRuns() {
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

async function refreshRun(id) {
  const [run, fitness, wins] = await Promise.all([
    api("GET", `/api/runs/${id}`),
    fetch(`/api/runs/${id}/charts/fitness.svg`).then((r) => r.text()),
    fetch(`/api/runs/${id}/charts/wins.svg`).then((r) => r.text()),
  ]);
  document.getElementById("status").textContent = run.status;
  document.getElementById("status").className = "status " + run.status;
  document.getElementById("done").textContent = run.generations_done;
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
  el.innerHTML = `<p>${w.connected} connected</p><table><tr><th>worker</th><th>threads</th><th>games</th><th>last seen</th></tr>` +
    w.workers.slice(0, 20).map((x) => `<tr><td>${escapeHtml(x.name)} <small>${x.id}</small></td><td>${x.threads}</td><td>${x.games}</td><td>${x.last_seen}</td></tr>`).join("") +
    "</table>";
}

function initRun(id) {
  const button = document.getElementById("toggle");
  if (button) button.onclick = () => api("POST", `/api/runs/${id}/${button.textContent}`).then(() => refreshRun(id), (e) => say(e.message, true));
  refreshWorkers().catch(() => {});
  let charts = null;
  let champion = null;
  events((e) => {
    if (e.run !== id) return;
    if (!charts) charts = setTimeout(() => { charts = null; refreshRun(id).catch((err) => say(err.message, true)); }, 100);
    if (e.type === "generation" && !champion) champion = setTimeout(() => { champion = null; refreshChampion(id); refreshWorkers().catch(() => {}); }, 1000);
  });
}

function escapeHtml(s) {
  return String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
}

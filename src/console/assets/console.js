// The dyret console page: live status over the WebSocket, prompts as buttons, the e-stop,
// experiment progress, the event list and the 3-D replay (replay.js).
import { Replay } from '/assets/replay.js';

const $ = (id) => document.getElementById(id);

// The access token: from the URL once (?token=…), then kept for this tab.
const urlToken = new URLSearchParams(location.search).get('token');
if (urlToken) sessionStorage.setItem('dyret-token', urlToken);
const token = sessionStorage.getItem('dyret-token');

let client = null;        // this page's number, from the server's welcome
let prompt = null;        // the pending prompt
let answering = null;     // the seq being answered (buttons disabled meanwhile)
let highestSeq = 0;       // prompts are numbered upwards: an older one is never shown again
const answered = new Set(); // prompts known to be answered (here or elsewhere)
let experimentId = null;  // the running (or last) experiment
let lastEvaluations = -1;
const replay = new Replay($('replay-canvas'), {
  play: $('replay-play'), scrub: $('replay-scrub'), speed: $('replay-speed'),
  time: $('replay-time'), status: $('replay-status'),
});

function headers(json) {
  const h = {};
  if (json) h['Content-Type'] = 'application/json';
  if (token) h['Authorization'] = 'Bearer ' + token;
  const ua = /Mobi/.test(navigator.userAgent) ? 'phone' : 'desktop';
  h['X-Dyret-Client'] = `client-${client ?? '?'} ${ua}`;
  return h;
}

async function api(path, body) {
  const opts = body === undefined
    ? { headers: headers(false) }
    : { method: 'POST', headers: headers(true), body: JSON.stringify(body) };
  const r = await fetch(path, opts);
  let data = null;
  try { data = await r.json(); } catch (_) { /* not JSON */ }
  return { ok: r.ok, status: r.status, data };
}

// ---- live connection -------------------------------------------------------------------------
function connect() {
  const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
  const q = token ? '?token=' + encodeURIComponent(token) : '';
  const ws = new WebSocket(`${proto}//${location.host}/ws${q}`);
  ws.onopen = () => ws.send(JSON.stringify({ type: 'hello', name: navigator.userAgent.slice(0, 60) }));
  ws.onmessage = (m) => {
    let msg;
    try { msg = JSON.parse(m.data); } catch (_) { return; }
    if (msg.type === 'welcome') client = msg.client;
    else if (msg.type === 'status') renderStatus(msg.status);
    else if (msg.type === 'event') onEvent(msg.event);
    else if (msg.type === 'link') renderLink(msg.connected, msg.detail);
    else if (msg.type === 'lagged') logLine(`(missed ${msg.missed} updates)`, 'policy');
  };
  ws.onclose = () => { renderLink(false, 'console connection lost; reconnecting…'); setTimeout(connect, 1000); };
}

function renderLink(connected, detail) {
  $('link').textContent = connected ? detail : `daemon not reachable: ${detail}`;
  $('link').style.color = connected ? '' : '#fda29b';
}

// ---- status ----------------------------------------------------------------------------------
const fmt = (v, d = 1) => (v === null || v === undefined || Number.isNaN(v)) ? '–' : Number(v).toFixed(d);
const deg = (r) => fmt(r * 180 / Math.PI, 1);

function renderStatus(s) {
  const st = $('state');
  st.textContent = s.state.replace('_', ' ') + (s.estopped ? ' (e-stop latched)' : '');
  st.className = 'badge ' + s.state;
  st.dataset.state = s.state;
  $('reason').textContent = s.reason ?? '';
  $('warnings').textContent = (s.warnings || []).join(' · ');
  const t = s.timing;
  $('timing').textContent = `${fmt(t.rate_hz, 0)} Hz, ${t.ticks} ticks, period ${fmt(t.period_mean_ms, 2)} ms, jitter p99 ${fmt(t.jitter_p99_us, 0)} µs, ${t.overruns} overruns, busy ${fmt(t.busy_mean_us, 0)} µs`;
  $('imu').textContent = s.imu
    ? `roll ${deg(s.imu.orientation_rad[0])}°, pitch ${deg(s.imu.orientation_rad[1])}°, yaw ${deg(s.imu.orientation_rad[2])}°, ${s.imu.samples} samples, age ${fmt(s.imu.age_ms, 0)} ms`
    : 'no IMU reading';
  $('actuators').textContent = s.actuator_lengths_mm ? s.actuator_lengths_mm.map((v) => fmt(v, 1)).join(', ') + ' mm' : 'not read';
  const p = s.position;
  if (p) {
    const pose = p.pose ? `at (${fmt(p.pose.position_m[0], 3)}, ${fmt(p.pose.position_m[1], 3)}) m, heading ${fmt(p.heading_deg, 1)}°` : 'no pose';
    const m = p.mocap ? `, motion capture ${JSON.stringify(p.mocap)}` : '';
    const lat = p.latency_ms !== undefined ? `, latency ${fmt(p.latency_ms, 1)} ms` : '';
    const lost = p.untracked_ms !== undefined ? `, untracked ${fmt(p.untracked_ms, 0)} ms` : '';
    $('position').textContent = `${p.source}: ${pose}${lat}${lost}${m}`;
  } else {
    $('position').textContent = 'no position source';
  }
  const body = $('servos').tBodies[0];
  body.replaceChildren(...(s.servos || []).map((v) => {
    const tr = document.createElement('tr');
    const cells = [v.id, v.joint, deg(v.position_rad), fmt(v.current_a, 2), fmt(v.temperature_c, 0),
      v.voltage_v === undefined ? '–' : fmt(v.voltage_v, 1), v.torque_on ? 'on' : 'off', v.hardware_error || ''];
    cells.forEach((c, i) => {
      const td = document.createElement('td');
      td.textContent = c;
      if ((i === 4 && v.temperature_c >= 60) || (i === 7 && v.hardware_error)) td.className = 'hot';
      tr.appendChild(td);
    });
    return tr;
  }));
  // The prompt: the status is authoritative (a prompt pending when this page opened).
  // A status polled just before an answer still carries the answered prompt: skip it.
  const fresh = s.prompt && !answered.has(s.prompt.seq) && s.prompt.seq >= highestSeq;
  if (fresh) { if (!prompt || prompt.seq !== s.prompt.seq) showPrompt(s.prompt); else if (s.prompt.start_offset) showOffset(s.prompt); }
  else if (!s.prompt && prompt && answering === null) hidePrompt('');
  const e = s.experiment;
  if (e) {
    if (experimentId !== e.id) { experimentId = e.id; refreshExperiments(); }
    $('exp-progress').textContent = `${e.id}: ${e.evaluations}/${e.budget} evaluations, generation ${e.generation}, ${e.attempts} attempts, ${e.faults} faults, ${e.discarded} discarded, hypervolume ${fmt(e.hypervolume, 4)} (${e.status})`;
    $('exp-progress').dataset.evaluations = e.evaluations;
    $('exp-progress').dataset.budget = e.budget;
    if (e.evaluations !== lastEvaluations) { lastEvaluations = e.evaluations; refreshProgress(); }
  }
}

// ---- prompts ---------------------------------------------------------------------------------
const LABELS = { continue: 'Continue', retry: 'Retry', discard: 'Discard', cool_down: 'Cool down', restart_servos: 'Restart servos', rehome_actuators: 'Re-home', pause: 'Pause', resume: 'Resume', abort: 'Abort' };

function showOffset(p) {
  const o = p.start_offset;
  $('prompt-offset').textContent = o ? `from the first start pose: ${fmt(o.distance_m, 3)} m (${fmt(o.forward_m, 3)} ahead, ${fmt(o.lateral_m, 3)} right), heading ${fmt(o.heading_deg, 1)}°` : '';
}

function showPrompt(p) {
  if (answered.has(p.seq) || p.seq < highestSeq) return;
  highestSeq = p.seq;
  prompt = p;
  answering = null;
  $('prompt-panel').classList.remove('hidden');
  $('prompt-panel').dataset.seq = p.seq;
  $('prompt-seq').textContent = `#${p.seq} (${p.kind.replace('_', ' ')})`;
  $('prompt-message').textContent = p.message;
  showOffset(p);
  $('prompt-distance').classList.toggle('hidden', !p.wants_distance);
  $('prompt-note').textContent = '';
  $('prompt-actions').replaceChildren(...p.actions.map((a) => {
    const b = document.createElement('button');
    b.type = 'button';
    b.dataset.action = a;
    b.textContent = LABELS[a] ?? a;
    b.onclick = () => answer(p.seq, a);
    return b;
  }));
}

function hidePrompt(note) {
  prompt = null;
  answering = null;
  $('prompt-panel').classList.add('hidden');
  $('prompt-panel').dataset.seq = '';
  if (note) logLine(note, 'action');
}

async function answer(seq, action) {
  if (answering !== null) return; // a double click answers once
  answering = seq;
  for (const b of $('prompt-actions').querySelectorAll('button')) b.disabled = true;
  const body = { action, prompt: seq };
  if (prompt && prompt.wants_distance && action === 'continue') {
    const d = parseFloat($('distance').value);
    if (!Number.isFinite(d)) { $('prompt-note').textContent = 'Enter the distance walked first.'; answering = null; for (const b of $('prompt-actions').querySelectorAll('button')) b.disabled = false; return; }
    body.distance_m = d;
  }
  const r = await api('/api/operator', body);
  if (r.ok) {
    answered.add(seq);
    if (prompt && prompt.seq === seq) hidePrompt('');
  } else {
    $('prompt-note').textContent = r.data?.message ?? `refused (${r.status})`;
    answering = null;
    if (r.status === 409) hidePrompt(`prompt ${seq}: ${r.data?.message ?? 'answered elsewhere'}`);
    else for (const b of $('prompt-actions').querySelectorAll('button')) b.disabled = false;
  }
}

// ---- events ----------------------------------------------------------------------------------
function logLine(text, cls) {
  const li = document.createElement('li');
  li.textContent = `${new Date().toLocaleTimeString()} ${text}`;
  if (cls) li.className = cls;
  const list = $('events');
  list.prepend(li);
  while (list.children.length > 500) list.lastChild.remove();
}

function onEvent(e) {
  switch (e.event) {
    case 'prompt': showPrompt(e); break;
    case 'prompt_answered':
      answered.add(e.seq);
      logLine(`prompt ${e.seq} answered ${e.action}${e.origin ? ' by ' + e.origin : ''}`, 'action');
      if (prompt && prompt.seq === e.seq) hidePrompt('');
      break;
    case 'state': logLine(`${e.from} → ${e.to}: ${e.reason} (tick ${e.tick})`); break;
    case 'fault': logLine(`fault ${e.fault}: ${e.detail}${e.evaluation_invalidated ? ' (evaluation invalidated)' : ''} (tick ${e.tick})`, 'fault'); break;
    case 'estop': logLine(`e-stop from ${e.source}: seen at tick ${e.requested_tick}, torque off at tick ${e.effective_tick}`, 'fault'); break;
    case 'warning': logLine(`warning: ${e.detail}`, 'policy'); break;
    case 'walk_ended': logLine(`walk ended (${e.reason}) after ${fmt(e.elapsed_s, 1)} s${e.distance_m !== undefined ? ', ' + fmt(e.distance_m, 3) + ' m' : ''}`); break;
    case 'evaluation': logLine(`${e.evaluations}/${e.budget}: ${e.detail}`, /fault/.test(e.detail) ? 'fault' : ''); refreshHistory(); break;
    case 'action': logLine(`${e.by}: ${e.detail}`, e.by); refreshHistory(); break;
    case 'experiment_ended': logLine(`experiment ${e.view.id} ${e.reason}: ${e.view.evaluations}/${e.view.budget}, hypervolume ${fmt(e.view.hypervolume, 4)}`); $('exp-progress').dataset.ended = e.reason; refreshProgress(); refreshHistory(); break;
    case 'lagged': logLine(`(the console missed ${e.missed} daemon events)`, 'policy'); break;
    default: break;
  }
}

// ---- controls --------------------------------------------------------------------------------
$('estop').onclick = async () => {
  const t0 = performance.now();
  const r = await api('/api/estop', { clicked_at_unix_ms: Date.now() });
  // Click to the daemon's answer (torque off), ms: shown, and read by the browser test.
  $('estop').dataset.answeredMs = (performance.now() - t0).toFixed(1);
  $('command-note').textContent = r.ok ? `e-stop: ${r.data.message} (tick ${r.data.tick}, ${$('estop').dataset.answeredMs} ms after the click)` : `E-STOP FAILED: ${r.data?.message ?? r.status} — use the hardware switch`;
};
for (const b of document.querySelectorAll('button[data-command]')) {
  b.onclick = async () => {
    const r = await api('/api/command', { cmd: b.dataset.command });
    $('command-note').textContent = r.ok ? r.data.message : `refused: ${r.data?.message ?? r.status}`;
  };
}
$('start-form').onsubmit = async (ev) => {
  ev.preventDefault();
  const r = await api('/api/experiment', {
    complexity: parseFloat($('exp-complexity').value),
    evaluations: parseInt($('exp-evaluations').value, 10),
    seed: parseInt($('exp-seed').value, 10),
  });
  $('exp-note').textContent = r.ok ? `started ${r.data.id ?? ''}` : `refused: ${r.data?.message ?? r.status}`;
  if (r.ok && r.data.id) { experimentId = r.data.id; delete $('exp-progress').dataset.ended; refreshExperiments(); }
};

// ---- experiment charts and history -----------------------------------------------------------
function axes(ctx, w, h) {
  ctx.clearRect(0, 0, w, h);
  ctx.strokeStyle = '#98a2b3';
  ctx.beginPath(); ctx.moveTo(40, 10); ctx.lineTo(40, h - 25); ctx.lineTo(w - 10, h - 25); ctx.stroke();
}

function drawHv(values, budget) {
  const c = $('hv-chart'); const ctx = c.getContext('2d'); const w = c.width; const h = c.height;
  axes(ctx, w, h);
  if (!values.length) return;
  const max = Math.max(...values, 1e-9); const n = Math.max(budget, values.length);
  ctx.fillStyle = '#475467'; ctx.font = '11px sans-serif';
  ctx.fillText(fmt(max, 2), 2, 16); ctx.fillText('0', 28, h - 25); ctx.fillText(String(n), w - 30, h - 10);
  ctx.strokeStyle = '#2e90fa'; ctx.lineWidth = 2; ctx.beginPath();
  values.forEach((v, i) => { const x = 40 + (w - 50) * (i + 1) / n; const y = h - 25 - (h - 35) * v / max; if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y); });
  ctx.stroke();
}

function drawFront(front) {
  const c = $('front-chart'); const ctx = c.getContext('2d'); const w = c.width; const h = c.height;
  axes(ctx, w, h);
  if (!front.length) return;
  const xs = front.map((p) => p[0]); const ys = front.map((p) => p[1]);
  const pad = (a, b) => (b - a) * 0.05 || 0.05;
  const x0 = Math.min(0, ...xs); const x1 = Math.max(...xs) + pad(Math.min(...xs), Math.max(...xs));
  const y0 = Math.min(...ys) - pad(Math.min(...ys), Math.max(...ys)); const y1 = Math.max(...ys) + pad(Math.min(...ys), Math.max(...ys));
  ctx.fillStyle = '#475467'; ctx.font = '11px sans-serif';
  ctx.fillText(fmt(y1, 2), 2, 16); ctx.fillText(fmt(y0, 2), 2, h - 28); ctx.fillText(fmt(x0, 1), 36, h - 10); ctx.fillText(fmt(x1, 1), w - 30, h - 10);
  ctx.fillStyle = '#c8102e';
  for (const [x, y] of front) {
    const px = 40 + (w - 50) * (x - x0) / ((x1 - x0) || 1); const py = h - 25 - (h - 35) * (y - y0) / ((y1 - y0) || 1);
    ctx.beginPath(); ctx.arc(px, py, 4, 0, 2 * Math.PI); ctx.fill();
  }
}

async function refreshProgress() {
  if (!experimentId) return;
  const r = await api(`/api/experiments/${encodeURIComponent(experimentId)}/progress`);
  if (r.ok) { drawHv(r.data.hypervolume, r.data.budget); drawFront(r.data.front); }
}

async function refreshExperiments() {
  const r = await api('/api/experiments');
  const sel = $('history-experiment');
  const ids = r.ok && r.data.experiments ? r.data.experiments.map((e) => e.id) : [];
  if (experimentId && !ids.includes(experimentId)) ids.push(experimentId);
  const keep = sel.value || experimentId;
  sel.replaceChildren(...ids.map((id) => { const o = document.createElement('option'); o.value = id; o.textContent = id; return o; }));
  sel.value = experimentId && (keep === experimentId || !keep) ? experimentId : keep;
  refreshHistory();
}
$('history-experiment').onchange = () => refreshHistory();

let historyBusy = false;
async function refreshHistory() {
  const id = $('history-experiment').value;
  if (!id || historyBusy) return;
  historyBusy = true;
  try {
    const r = await api(`/api/experiments/${encodeURIComponent(id)}/history`);
    if (!r.ok) return;
    const body = $('history').tBodies[0];
    body.replaceChildren(...r.data.slice().reverse().map((l) => {
      const tr = document.createElement('tr');
      tr.className = l.kind;
      for (const c of [l.attempt ?? '', l.kind, l.candidate, l.text]) { const td = document.createElement('td'); td.textContent = c; tr.appendChild(td); }
      const td = document.createElement('td');
      if (l.replayable && l.kind === 'result') {
        const b = document.createElement('button');
        b.type = 'button'; b.className = 'replay'; b.dataset.attempt = l.attempt; b.textContent = 'Replay';
        b.onclick = () => openReplay(id, l.attempt);
        td.appendChild(b);
      }
      tr.appendChild(td);
      return tr;
    }));
  } finally { historyBusy = false; }
}

async function openReplay(id, attempt) {
  $('replay-title').textContent = `${id}, attempt ${attempt}`;
  $('replay-status').textContent = 'loading…';
  const r = await api(`/api/experiments/${encodeURIComponent(id)}/replay/${attempt}`);
  if (!r.ok) { $('replay-status').textContent = r.data?.message ?? `no replay (${r.status})`; return; }
  replay.load(r.data);
  $('replay-panel').scrollIntoView({ block: 'start' });
}

connect();
refreshExperiments();

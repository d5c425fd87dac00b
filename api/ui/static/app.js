/* relocate dashboard: plain JavaScript, no library, nothing fetched but this server.
 *
 * Views (chosen by the URL's hash): #/jobs (list), #/job/<id>, #/compare?ids=a,b,
 * #/submit, and #/methods/<id> (a compare job's methods, methods.js). Every call carries "Authorization: Bearer <token>" when a token is stored
 * (sessionStorage, or localStorage when "remember" was ticked); a 401 shows the token
 * form. Charts are SVG drawn here (chart()).
 */
'use strict';

const BASE = location.pathname.replace(/\/ui\/?$/, '');
const TOKEN_KEY = 'relocate.token';
const STATES = ['queued', 'running', 'succeeded', 'failed', 'cancelled'];
const ACTIVE = new Set(['queued', 'running']);
const JOB_ID = /^[0-9a-f]{32}$/;   // the store's ids (uuid4, hex)
const SVGNS = 'http://www.w3.org/2000/svg';
let token = sessionStorage.getItem(TOKEN_KEY) || localStorage.getItem(TOKEN_KEY) || '';
let cleanups = [];          // stop timers and streams of the current view
let loginShown = false;
const main = document.getElementById('main');

/* ------------------------------------------------------------------ DOM helpers */
function h(tag, attrs, ...children) {
  const el = document.createElement(tag);
  setAttrs(el, attrs);
  for (const c of children.flat()) if (c !== null && c !== undefined && c !== false)
    el.append(c instanceof Node ? c : String(c));
  return el;
}
function svg(tag, attrs, ...children) {
  const el = document.createElementNS(SVGNS, tag);
  setAttrs(el, attrs);
  for (const c of children.flat()) if (c !== null && c !== undefined)
    el.append(c instanceof Node ? c : String(c));
  return el;
}
function setAttrs(el, attrs) {
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k.startsWith('on')) el.addEventListener(k.slice(2), v);
    else if (k === 'text') el.textContent = v;
    else el.setAttribute(k, v === true ? '' : v);
  }
}
function onCleanup(fn) { cleanups.push(fn); }

/* ------------------------------------------------------------------ formatting */
function mm(f) {
  if (f === null || f === undefined || !isFinite(f)) return '–';
  return `${Number((f * 1000).toPrecision(4))} mm`;
}
function num(x, digits = 5) {
  if (x === null || x === undefined) return '–';
  if (typeof x !== 'number') return String(x);
  return String(Number(x.toPrecision(digits)));
}
function when(iso) {
  if (!iso) return '–';
  const d = new Date(iso);
  return isNaN(d) ? iso : d.toLocaleString(undefined, {dateStyle: 'short', timeStyle: 'medium'});
}
function short(id) { return id.slice(0, 8); }
function verdictText(v) { return v ? String(v).replace(/_/g, ' ') : '–'; }
function progressEl(job) {
  const p = job.progress || {};
  const n = p.iterations || (job.status === 'succeeded' ? 1 : 0);
  const k = p.iterations ? p.iteration : (job.status === 'succeeded' ? 1 : 0);
  const label = p.iterations ? `${p.iteration} / ${p.iterations}` : (job.kind === 'invert'
    ? (job.status === 'succeeded' ? 'done' : job.status) : '–');
  const bar = h('progress', {max: n || 1, value: k || 0, 'aria-label': `iteration ${label}`});
  if (job.status === 'queued' && !k) bar.removeAttribute('value');
  return h('span', {class: 'prog', 'data-iteration': p.iteration || 0,
    'data-iterations': p.iterations || ''}, bar, h('span', {class: 'prog-text'}, label));
}
function badge(status) { return h('span', {class: `badge st-${status}`}, status); }

/* ------------------------------------------------------------------ API */
class ApiError extends Error {
  constructor(status, message, errors) {
    super(message); this.status = status; this.errors = errors || [];
  }
}
function headers(json) {
  const out = {};
  if (token) out.Authorization = `Bearer ${token}`;
  if (json) out['Content-Type'] = 'application/json';
  return out;
}
async function request(path, {method = 'GET', body, timeout = 20000, login = true} = {}) {
  const ctl = new AbortController();
  const timer = setTimeout(() => ctl.abort(), timeout);
  let r;
  try {
    r = await fetch(BASE + path, {method, headers: headers(body !== undefined),
      body: body === undefined ? undefined : JSON.stringify(body), signal: ctl.signal});
  } catch (e) {
    throw new ApiError(0, e.name === 'AbortError'
      ? `no answer from the server within ${timeout / 1000} s (${method} ${path})`
      : `cannot reach the server (${method} ${path}): ${e.message}`);
  } finally { clearTimeout(timer); }
  if (!r.ok) {
    let j = {};
    try { j = await r.json(); } catch (e) { /* not JSON */ }
    const err = new ApiError(r.status, j.detail || `${r.status} ${r.statusText}`, j.errors);
    if (r.status === 401 && login) showLogin(err.message);
    throw err;
  }
  return r;
}
async function api(path, opts) { return (await request(path, opts)).json(); }

/* Server-sent events over fetch (EventSource cannot send the Authorization header).
 * Calls onEvent(name, data) per event; resolves when the stream ends. */
async function sse(path, onEvent, signal) {
  const r = await fetch(BASE + path, {headers: headers(false), signal});
  if (!r.ok) {
    let j = {};
    try { j = await r.json(); } catch (e) { /* not JSON */ }
    if (r.status === 401) showLogin(j.detail || 'missing bearer token');
    throw new ApiError(r.status, j.detail || `${r.status}`);
  }
  const reader = r.body.getReader();
  const dec = new TextDecoder();
  let buf = '';
  for (;;) {
    const {value, done} = await reader.read();
    if (done) return;
    buf += dec.decode(value, {stream: true});
    let i;
    while ((i = buf.indexOf('\n\n')) >= 0) {
      const block = buf.slice(0, i); buf = buf.slice(i + 2);
      let name = 'message'; const data = [];
      for (const line of block.split('\n')) {
        if (line.startsWith('event:')) name = line.slice(6).trim();
        else if (line.startsWith('data:')) data.push(line.slice(5).trim());
      }
      if (data.length) onEvent(name, JSON.parse(data.join('\n')));
    }
  }
}

/* Run fn now and again after the delay it returns (ms); errors double the delay up to
 * 30 s and go to onError. Stops with the view. */
function poll(fn, onError) {
  let timer = null, stopped = false, backoff = 2000;
  async function tick() {
    if (stopped) return;
    let delay;
    try { delay = await fn(); backoff = 2000; } catch (e) {
      if (e.status === 401) return;
      onError(e, backoff); delay = backoff; backoff = Math.min(30000, backoff * 2);
    }
    if (!stopped && delay) timer = setTimeout(tick, delay);
  }
  tick();
  const stop = () => { stopped = true; clearTimeout(timer); };
  onCleanup(stop);
  return {stop, now: () => { clearTimeout(timer); tick(); }};
}

async function download(jobId, name) {
  const r = await request(`/jobs/${jobId}/artifacts/${encodeURIComponent(name)}`);
  const url = URL.createObjectURL(await r.blob());
  const a = h('a', {href: url, download: name});
  document.body.append(a); a.click(); a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}

/* ------------------------------------------------------------------ token */
function showLogin(message) {
  cleanups.forEach(f => f()); cleanups = [];
  loginShown = true;
  const input = h('input', {id: 'token', type: 'password', name: 'token', required: true,
    autocomplete: 'current-password', 'aria-describedby': 'token-help'});
  const remember = h('input', {id: 'remember', type: 'checkbox'});
  const msg = h('p', {id: 'login-error', class: 'error', role: 'alert'},
    token ? `The server refused the token: ${message}.` : '');
  const form = h('form', {class: 'card login', 'aria-labelledby': 'login-title',
    onsubmit: async (ev) => {
      ev.preventDefault();
      token = input.value.trim();
      msg.textContent = 'Checking…';
      try {
        await request('/ui/api/jobs?limit=1', {login: false});
      } catch (e) {
        input.focus(); input.select();
        msg.textContent = e.status === 401
          ? `The server refused this token (${e.message}). Try again.`
          : `Could not check the token: ${e.message}`;
        token = '';
        return;
      }
      (remember.checked ? localStorage : sessionStorage).setItem(TOKEN_KEY, token);
      loginShown = false;
      route();
    }},
  h('h1', {id: 'login-title'}, 'This server needs its token'),
  h('p', {id: 'token-help'}, 'The service was started with RELOCATE_TOKEN. Enter that ' +
    'token; it is sent as "Authorization: Bearer …" with every request of this page.'),
  h('label', {for: 'token'}, 'Token'), input,
  h('label', {class: 'check'}, remember, ' Remember in this browser (otherwise until ' +
    'this tab closes)'),
  h('button', {type: 'submit'}, 'Sign in'), msg);
  sessionStorage.removeItem(TOKEN_KEY); localStorage.removeItem(TOKEN_KEY);
  main.replaceChildren(form);
  input.focus();
}
document.getElementById('forget').addEventListener('click', () => {
  token = ''; sessionStorage.removeItem(TOKEN_KEY); localStorage.removeItem(TOKEN_KEY);
  showLogin('');
});

/* ------------------------------------------------------------------ charts */
function niceTicks(lo, hi, n = 5) {
  if (!(hi > lo)) { const d = Math.abs(lo) || 1; lo -= d / 2; hi += d / 2; }
  const raw = (hi - lo) / n, mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 2.5, 5, 10].map(m => m * mag).find(s => (hi - lo) / s <= n) || 10 * mag;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step)
    out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return out;
}
function logTicks(lo, hi) {   // lo, hi: log10 of the range
  const out = [];
  for (let k = Math.floor(lo); k <= Math.ceil(hi); k++)
    for (const m of [1, 2, 5]) {
      const v = Math.log10(m) + k;
      if (v >= lo - 1e-9 && v <= hi + 1e-9) out.push(v);
    }
  if (out.length > 9) return out.filter(v => Math.abs(v - Math.round(v)) < 1e-9);
  if (out.length < 3)   // less than a decade: linear steps, placed on the log axis
    return niceTicks(Math.pow(10, lo), Math.pow(10, hi), 4).filter(v => v > 0)
      .map(v => Math.log10(v)).filter(v => v >= lo && v <= hi);
  return out;
}
function fmtTick(v) {
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(0);
  return String(Number(v.toPrecision(4)));
}
const MARKS = ['circle', 'square', 'diamond', 'triangle'];
function marker(kind, x, y, cls, title) {
  const r = 4;
  let el;
  if (kind === 'square') el = svg('rect', {x: x - r, y: y - r, width: 2 * r, height: 2 * r});
  else if (kind === 'diamond') el = svg('path', {d: `M${x} ${y - r - 1}L${x + r + 1} ${y}` +
    `L${x} ${y + r + 1}L${x - r - 1} ${y}Z`});
  else if (kind === 'triangle') el = svg('path', {d: `M${x} ${y - r - 1}L${x + r + 1} ` +
    `${y + r}L${x - r - 1} ${y + r}Z`});
  else el = svg('circle', {cx: x, cy: y, r});
  el.setAttribute('class', `pt ${cls}`);
  if (title) el.append(svg('title', {}, title));
  return el;
}
/* A chart: series [{name, points: [[x, y, hollow?]], line, markers}], x and y labels,
 * logY for a log10 y axis, zeroX to draw (and include) the line x = 0, xTime for dates
 * (x in ms). Returns a <figure> with the SVG, a caption and an HTML legend. */
function chart({id, title, xLabel, yLabel, series, logY = false, zeroX = false,
                xTime = false, integerX = false, height = 280, note}) {
  const W = 640, H = height, L = 70, R = 14, T = 14, B = 46;
  const pts = series.flatMap(s => s.points).filter(p => isFinite(p[0]) && isFinite(p[1]) &&
    (!logY || p[1] > 0));
  const fig = h('figure', {class: 'chart', id});
  const cap = h('figcaption', {}, title);
  if (!pts.length) {
    fig.append(cap, h('p', {class: 'muted'}, note || 'No data to plot.'));
    return fig;
  }
  const ty = v => (logY ? Math.log10(v) : v);
  let x0 = Math.min(...pts.map(p => p[0])), x1 = Math.max(...pts.map(p => p[0]));
  let y0 = Math.min(...pts.map(p => ty(p[1]))), y1 = Math.max(...pts.map(p => ty(p[1])));
  if (zeroX) { x0 = Math.min(x0, 0); x1 = Math.max(x1, 0); }
  if (x1 === x0) { x0 -= 1; x1 += 1; }
  if (y1 === y0) { const d = logY ? 0.5 : (Math.abs(y0) || 1) * 0.1; y0 -= d; y1 += d; }
  const padY = (y1 - y0) * 0.06, padX = (x1 - x0) * 0.03;
  y0 -= padY; y1 += padY; x0 -= padX; x1 += padX;
  const X = v => L + (v - x0) / (x1 - x0) * (W - L - R);
  const Y = v => T + (y1 - ty(v)) / (y1 - y0) * (H - T - B);
  const Yl = v => T + (y1 - v) / (y1 - y0) * (H - T - B);
  const titleId = `${id}-title`;
  const root = svg('svg', {viewBox: `0 0 ${W} ${H}`, role: 'img', 'aria-labelledby': titleId,
    'data-points': pts.length, preserveAspectRatio: 'xMidYMid meet'});
  root.append(svg('title', {id: titleId}, `${title}: ${series.map(s =>
    `${s.name} (${s.points.length} points)`).join(', ')}`));
  const grid = svg('g', {class: 'grid'});
  const yt = logY ? logTicks(y0, y1) : niceTicks(y0, y1);
  for (const v of yt) {
    const y = Yl(v);
    grid.append(svg('line', {x1: L, x2: W - R, y1: y, y2: y}),
      svg('text', {x: L - 6, y: y + 4, class: 'tick', 'text-anchor': 'end'},
        fmtTick(logY ? Math.pow(10, v) : v)));
  }
  let xt = xTime ? niceTicks(x0, x1, 4) : niceTicks(x0, x1, 6);
  if (integerX) xt = xt.filter(v => Number.isInteger(v) || Math.abs(v - Math.round(v)) < 1e-9);
  for (const v of xt) {
    const x = X(v);
    grid.append(svg('line', {x1: x, x2: x, y1: T, y2: H - B}),
      svg('text', {x, y: H - B + 16, class: 'tick', 'text-anchor': 'middle'},
        xTime ? (x1 - x0 < 2 * 86400e3 ? new Date(v).toLocaleTimeString()
          : new Date(v).toLocaleDateString()) : fmtTick(v)));
  }
  root.append(grid, svg('rect', {x: L, y: T, width: W - L - R, height: H - T - B,
    class: 'frame'}));
  if (zeroX) {
    root.append(svg('line', {x1: X(0), x2: X(0), y1: T, y2: H - B, class: 'axis0'}),
      svg('text', {x: X(0) + 4, y: T + 12, class: 'tick'}, 'imaginary axis'));
  }
  root.append(svg('text', {x: (L + W - R) / 2, y: H - 8, class: 'label',
    'text-anchor': 'middle'}, xLabel),
  svg('text', {x: 14, y: (T + H - B) / 2, class: 'label', 'text-anchor': 'middle',
    transform: `rotate(-90 14 ${(T + H - B) / 2})`}, yLabel));
  const legend = h('ul', {class: 'legend'});
  series.forEach((s, i) => {
    const cls = `s${(s.color ?? i) % 8}`;
    const g = svg('g', {class: `series ${cls}`, 'data-series': s.name});
    const ok = s.points.filter(p => isFinite(p[0]) && isFinite(p[1]) && (!logY || p[1] > 0));
    if (s.line !== false && ok.length > 1)
      g.append(svg('polyline', {points: ok.map(p => `${X(p[0]).toFixed(1)},` +
        `${Y(p[1]).toFixed(1)}`).join(' '), class: `line ${cls}`}));
    if (s.markers)
      for (const p of ok)
        g.append(marker(s.shape || MARKS[i % MARKS.length], X(p[0]), Y(p[1]),
          `${cls}${p[2] ? ' hollow' : ''}`, s.tip ? s.tip(p) : `${fmtTick(p[0])}, ${fmtTick(p[1])}`));
    root.append(g);
    legend.append(h('li', {}, h('span', {class: `key ${cls}`, 'aria-hidden': 'true'}), s.name));
  });
  fig.append(cap, root, legend);
  if (note) fig.append(h('p', {class: 'muted small'}, note));
  if (pts.length <= 300) {   // the numbers behind the picture, for screen readers and copying
    fig.append(h('details', {class: 'data'}, h('summary', {}, 'Data'),
      h('div', {class: 'scroll'}, h('table', {class: 'params'},
        h('thead', {}, h('tr', {}, ['series', xLabel, yLabel].map(t => h('th', {scope: 'col'}, t)))),
        h('tbody', {}, series.flatMap(s => s.points.map(p => h('tr', {},
          h('td', {}, s.name), h('td', {class: 'num'}, xTime ? new Date(p[0]).toLocaleString()
            : num(p[0], 6)), h('td', {class: 'num'}, num(p[1], 6))))))))));
  }
  return fig;
}
function convergenceSeries(history, name, color) {
  // hollow: no feasible candidate so far, best f is still the criterion's penalty value
  let feasible = false;
  const points = history.filter(p => p.best_cost !== null).map(p => {
    feasible = feasible || p.feasible_fraction > 0 || p.feasible_fraction === null ||
      p.feasible_fraction === undefined;
    return [p.iteration, p.best_cost * 1000, !feasible];
  });
  return {name, color, markers: true, points,
  tip: p => `iteration ${p[0]}: best f = ${num(p[1], 5)} mm${p[2] ? ' (no feasible ' +
    'candidate yet: penalty value)' : ''}`};
}
function convergenceChart(history, id = 'convergence') {
  return chart({id, title: 'Best f per iteration', xLabel: 'iteration',
    yLabel: 'best f (mm, log scale)', logY: true, integerX: true,
    series: [convergenceSeries(history, 'best f so far', 0)],
    note: convergenceSeries(history, '', 0).points.some(p => p[2]) ? 'Hollow markers: ' +
      'no feasible candidate so far (best f is the criterion\'s penalty value).' : null});
}
function eigenChart(sets) {
  const series = Object.entries(sets).map(([name, zs], i) => ({name, line: false,
    markers: true, shape: MARKS[i % MARKS.length], points: zs.map(z => [z[0], z[1]]),
    tip: p => `${name}: ${num(p[0], 4)} ${p[1] < 0 ? '−' : '+'} ${num(Math.abs(p[1]), 4)}i 1/s`}));
  return chart({id: 'eigenvalues', title: 'Eigenvalues at the start configuration ' +
    '(complex plane)', xLabel: 'Re λ (1/s)', yLabel: 'Im λ (1/s)',
  zeroX: true, series, note: 'Right of the imaginary axis: unstable (non-minimum phase).'});
}
function errorChart(e, id = 'errors') {
  const series = ['e_ip', 'e_op', 'e_abs'].map((k, i) => ({name: k, color: i,
    points: e.t.map((t, j) => [t, e[k][j] * 1000])}));
  return chart({id, title: 'e_ip, e_op and e_abs against time', xLabel: 't (s)',
    yLabel: 'error (mm)', series, note: `${e.source}; largest |e_abs| ` +
      `${mm(e.max.e_abs)}, |e_ip| ${mm(e.max.e_ip)}, |e_op| ${mm(e.max.e_op)}.`});
}

/* A feedforward job's inputs u_d(t) (the result's series, thinned to <= 400 points). */
function feedforwardChart(r) {
  const s = r.series || {t: []}, units = r.units || {};
  const names = Object.keys(s).filter(k => /^[TF]\d+$/.test(k));
  const series = names.map((k, i) => ({name: `${k} (${units[k] || ''})`, color: i,
    points: s.t.map((t, j) => [t, s[k][j]])}));
  const zd = r.zero_dynamics || {};
  return chart({id: 'feedforward-chart', title: 'Feedforward u_d against time',
    xLabel: 't (s)', yLabel: 'u_d (N m or N)', series, note: `${r.samples} samples at ` +
      `${r.rate_hz} Hz (${r.engine}); predicted largest e ${mm(r.max_e_inverse_m)}; zero ` +
      `dynamics along the motion ${verdictText(zd.verdict)} (largest Re ${num(zd.margin, 4)} ` +
      `1/s at t = ${num(zd.worst_t, 3)} s). CSV and JSON under Artifacts.`});
}

/* The desired end-effector path and the machine at the start and the end of its motion
 * (the result's drawing: relocate.describe.drawing), x and y on one scale. */
function pathChart(d, id = 'path-chart') {
  const W = 640, H = 420, M = 40;
  const fig = h('figure', {class: 'chart', id});
  const cap = h('figcaption', {}, 'Desired path and the machine at its start and end');
  const parts = [{key: 'path', name: 'desired end-effector path', lines: [d.path], cls: 's0'},
    {key: 'start', name: 'machine at the start', lines: d.start || [], cls: 's1'},
    {key: 'end', name: 'machine at the end', lines: d.end || [], cls: 's2'}];
  const xs = parts.flatMap(p => p.lines.flatMap(l => l.x)).concat([0]);
  const ys = parts.flatMap(p => p.lines.flatMap(l => l.y)).concat([0]);
  if (!d.path || !d.path.x.length) {
    fig.append(cap, h('p', {class: 'muted'}, 'No path to draw.'));
    return fig;
  }
  const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
  const k = Math.min((W - 2 * M) / Math.max(x1 - x0, 1e-9), (H - 2 * M) / Math.max(y1 - y0, 1e-9));
  const X = v => M + (v - x0) * k + ((W - 2 * M) - (x1 - x0) * k) / 2;
  const Y = v => H - M - (v - y0) * k - ((H - 2 * M) - (y1 - y0) * k) / 2;
  const titleId = `${id}-title`;
  const root = svg('svg', {viewBox: `0 0 ${W} ${H}`, role: 'img', 'aria-labelledby': titleId,
    'data-points': d.path.x.length, preserveAspectRatio: 'xMidYMid meet'});
  root.append(svg('title', {id: titleId}, `desired path (${d.path.x.length} points) and the ` +
    `machine's ${(d.start || []).length} bodies at the start and the end (x, y in m, one scale)`));
  root.append(svg('rect', {x: 1, y: 1, width: W - 2, height: H - 2, class: 'frame'}));
  const legend = h('ul', {class: 'legend'});
  for (const p of parts) {
    const g = svg('g', {class: `series ${p.cls}`, 'data-series': p.key});
    for (const l of p.lines) {
      g.append(svg('polyline', {points: l.x.map((x, i) => `${X(x).toFixed(1)},` +
        `${Y(l.y[i]).toFixed(1)}`).join(' '), class: `line ${p.cls}`}));
      if (p.key !== 'path') g.append(marker('circle', X(l.x[0]), Y(l.y[0]), p.cls, l.name));
    }
    root.append(g);
    legend.append(h('li', {}, h('span', {class: `key ${p.cls}`,
      'aria-hidden': 'true'}), p.name));
  }
  root.append(marker('square', X(d.path.x[0]), Y(d.path.y[0]), 's0', 'start of the path'),
    marker('diamond', X(d.path.x.at(-1)), Y(d.path.y.at(-1)), 's0', 'end of the path'));
  const span = Math.max(x1 - x0, y1 - y0);
  fig.append(cap, root, legend, h('p', {class: 'muted small'}, `x and y on one scale ` +
    `(${num(span, 3)} m across); square: the path's start, diamond: its end.`));
  return fig;
}

/* ------------------------------------------------------------------ router */
function parseHash() {
  const raw = location.hash.replace(/^#/, '') || '/jobs';
  const [path, query] = raw.split('?');
  return {parts: path.split('/').filter(Boolean), params: new URLSearchParams(query || '')};
}
function setParams(params) {
  const {parts} = parseHash();
  const q = params.toString();
  history.replaceState(null, '', `#/${parts.join('/')}${q ? `?${q}` : ''}`);
}
function route() {
  cleanups.forEach(f => f()); cleanups = [];
  loginShown = false;
  const {parts, params} = parseHash();
  document.querySelectorAll('[data-nav]').forEach(a => {
    if (a.dataset.nav === (parts[0] === 'job' ? 'jobs' : parts[0] || 'jobs'))
      a.setAttribute('aria-current', 'page');
    else a.removeAttribute('aria-current');
  });
  document.getElementById('forget').hidden = !token;
  main.replaceChildren();
  if (parts[0] === 'job' && parts[1]) {
    if (JOB_ID.test(parts[1])) viewJob(parts[1]);
    else main.append(h('p', {class: 'error', role: 'alert'}, `"${parts[1]}" is not a job id.`));
  }
  else if (parts[0] === 'compare') viewCompare(params);
  else if (parts[0] === 'methods' && JOB_ID.test(parts[1] || '')) viewMethods(parts[1]);
  else if (parts[0] === 'submit') viewSubmit();
  else viewJobs(params);
}
function heading(text) {
  const el = h('h1', {tabindex: '-1'}, text);
  main.append(el);
  if (document.activeElement === document.body || document.activeElement === main) el.focus();
  return el;
}
function statusLine() { return h('p', {class: 'status', role: 'status', 'aria-live': 'polite'}); }
function showError(el, e, retryIn) {
  el.className = 'status error';
  el.textContent = `Error: ${e.message}` + (retryIn ? ` — retrying in ${Math.round(retryIn / 1000)} s` : '');
}

/* ------------------------------------------------------------------ jobs list */
const selected = new Set();
function viewJobs(params) {
  heading('Jobs');
  const status = h('select', {id: 'f-status', name: 'status'},
    h('option', {value: ''}, 'any'), STATES.map(s => h('option', {value: s}, s)));
  const system = h('select', {id: 'f-system', name: 'system'}, h('option', {value: ''}, 'any'));
  const sort = h('select', {id: 'f-sort', name: 'sort'},
    h('option', {value: 'created'}, 'newest first'),
    h('option', {value: 'best_cost'}, 'best f, smallest first'),
    h('option', {value: 'best_cost:desc'}, 'best f, largest first'));
  const size = h('select', {id: 'f-size', name: 'size'},
    [10, 20, 50, 100].map(n => h('option', {value: n}, n)));
  status.value = params.get('status') || '';
  sort.value = params.get('sort') || 'created';
  size.value = params.get('size') || '20';
  let page = Math.max(0, parseInt(params.get('page') || '0', 10) || 0);
  const wantedSystem = params.get('system') || '';
  const filters = h('form', {class: 'filters', 'aria-label': 'Filter and sort',
    onsubmit: e => e.preventDefault()},
  h('label', {for: 'f-status'}, 'Status'), status,
  h('label', {for: 'f-system'}, 'System'), system,
  h('label', {for: 'f-sort'}, 'Sort'), sort,
  h('label', {for: 'f-size'}, 'Per page'), size);
  const line = statusLine();
  line.textContent = 'Loading jobs…';
  const body = h('tbody');
  const sortButton = h('button', {type: 'button', class: 'link', id: 'sort-best',
    onclick: () => {
      sort.value = sort.value === 'best_cost' ? 'best_cost:desc' : 'best_cost';
      changed();
    }}, 'best f');
  const table = h('table', {class: 'jobs', id: 'jobs-table'},
    h('caption', {class: 'sr-only'}, 'Jobs of this server'),
    h('thead', {}, h('tr', {},
      h('th', {scope: 'col'}, h('span', {class: 'sr-only'}, 'select to compare')),
      h('th', {scope: 'col'}, 'job'), h('th', {scope: 'col'}, 'kind'),
      h('th', {scope: 'col'}, 'system'), h('th', {scope: 'col'}, 'status'),
      h('th', {scope: 'col'}, 'progress'), h('th', {scope: 'col', 'aria-sort': 'none',
        id: 'th-best'}, sortButton),
      h('th', {scope: 'col'}, 'zero dynamics'), h('th', {scope: 'col'}, 'created'),
      h('th', {scope: 'col'}, 'finished'))), body);
  const info = h('span', {class: 'page-info'});
  const prev = h('button', {type: 'button', id: 'prev', onclick: () => { page--; changed(true); }},
    '← Previous');
  const next = h('button', {type: 'button', id: 'next', onclick: () => { page++; changed(true); }},
    'Next →');
  const compare = h('button', {type: 'button', id: 'compare-selected', onclick: () => {
    location.hash = `#/compare?ids=${[...selected].join(',')}`;
  }}, 'Compare selected');
  main.append(filters, line, h('div', {class: 'scroll'}, table),
    h('nav', {class: 'pager', 'aria-label': 'Pages'}, prev, info, next, compare));

  function changed(keepPage) {
    if (!keepPage) page = 0;
    const p = new URLSearchParams();
    if (status.value) p.set('status', status.value);
    if (system.value) p.set('system', system.value);
    if (sort.value !== 'created') p.set('sort', sort.value);
    if (size.value !== '20') p.set('size', size.value);
    if (page) p.set('page', page);
    setParams(p);
    poller.now();
  }
  for (const el of [status, system, sort, size]) el.addEventListener('change', () => changed());
  function updateCompare() {
    compare.textContent = `Compare selected (${selected.size})`;
    compare.disabled = selected.size < 2;
  }
  updateCompare();

  async function load() {
    const n = parseInt(size.value, 10);
    const q = new URLSearchParams({limit: n, offset: page * n});
    if (status.value) q.set('status', status.value);
    const sys = system.value || (system.options.length === 1 ? wantedSystem : '');
    if (sys) q.set('system', sys);
    const [key, order] = sort.value.split(':');
    q.set('sort', key);
    if (order) q.set('order', order);
    const data = await api(`/ui/api/jobs?${q}`);
    const keep = sys;
    system.replaceChildren(h('option', {value: ''}, 'any'),
      data.systems.map(s => h('option', {value: s}, s)));
    if (keep && !data.systems.includes(keep)) system.append(h('option', {value: keep}, keep));
    system.value = keep;
    document.getElementById('th-best').setAttribute('aria-sort',
      key === 'best_cost' ? (order ? 'descending' : 'ascending') : 'none');
    // a refresh must not take the keyboard focus away from a row's link or checkbox
    const focused = document.activeElement && document.activeElement.dataset.key;
    body.replaceChildren(...data.items.map(row));
    if (focused) { const el = body.querySelector(`[data-key="${focused}"]`); if (el) el.focus(); }
    if (!data.items.length)
      body.append(h('tr', {}, h('td', {colspan: 10, class: 'muted'}, data.total
        ? 'No jobs on this page.' : 'No jobs match. Submit one from the Submit page.')));
    const pages = Math.max(1, Math.ceil(data.total / n));
    info.textContent = `Page ${page + 1} of ${pages} (${data.total} job${data.total === 1 ? '' : 's'})`;
    prev.disabled = page <= 0;
    next.disabled = page + 1 >= pages;
    line.className = 'status';
    line.textContent = `Updated ${new Date().toLocaleTimeString()}` +
      (data.items.some(j => ACTIVE.has(j.status)) ? '; following running jobs' : '');
    return data.items.some(j => ACTIVE.has(j.status)) ? 1500 : 10000;
  }
  function row(j) {
    const box = h('input', {type: 'checkbox', 'aria-label': `compare job ${short(j.id)}`,
      'data-key': `box-${j.id}`,
      checked: selected.has(j.id), onchange: e => {
        if (e.target.checked) selected.add(j.id); else selected.delete(j.id);
        updateCompare();
      }});
    return h('tr', {'data-id': j.id, 'data-status': j.status},
      h('td', {'data-label': 'compare'}, box),
      h('td', {'data-label': 'job'}, h('a', {href: `#/job/${j.id}`, 'data-key': `link-${j.id}`},
        short(j.id))),
      h('td', {'data-label': 'kind'}, j.kind),
      h('td', {'data-label': 'system'}, j.system),
      h('td', {'data-label': 'status'}, badge(j.status)),
      h('td', {'data-label': 'progress'}, progressEl(j)),
      h('td', {'data-label': 'best f', class: 'num'}, mm(j.progress.best_cost)),
      h('td', {'data-label': 'zero dynamics'}, verdictText(j.verdict)),
      h('td', {'data-label': 'created'}, when(j.created_at)),
      h('td', {'data-label': 'finished'}, when(j.finished_at)));
  }
  const poller = poll(load, (e, retry) => showError(line, e, retry));
}

/* ------------------------------------------------------------------ job page */
function viewJob(id) {
  heading(`Job ${short(id)}`);
  const line = statusLine();
  line.textContent = 'Loading the job…';
  const head = h('div', {class: 'job-head'});
  const actions = h('div', {class: 'actions'});
  const plots = h('div', {class: 'plots'});
  const conv = h('section', {'aria-labelledby': 'h-conv'}, h('h2', {id: 'h-conv'}, 'Convergence'));
  const eig = h('section', {'aria-labelledby': 'h-eig'}, h('h2', {id: 'h-eig'}, 'Zero dynamics'));
  const err = h('section', {'aria-labelledby': 'h-err', id: 'sec-errors'}, h('h2', {id: 'h-err'},
    'End-effector errors'));
  const params = h('section', {'aria-labelledby': 'h-par'}, h('h2', {id: 'h-par'}, 'Design'));
  const motion = h('section', {'aria-labelledby': 'h-path', id: 'sec-path'},
    h('h2', {id: 'h-path'}, 'Path'));
  const req = h('section', {'aria-labelledby': 'h-req'}, h('h2', {id: 'h-req'}, 'Request'));
  const ffSec = h('section', {'aria-labelledby': 'h-ff', id: 'sec-feedforward'},
    h('h2', {id: 'h-ff'}, 'Feedforward'));
  const arts = h('section', {'aria-labelledby': 'h-art'}, h('h2', {id: 'h-art'}, 'Artifacts'));
  plots.append(conv, eig, err, motion);
  main.append(line, head, actions, plots, params, req, arts);
  let history = [], job = null, finished = false;
  const ctl = new AbortController();
  onCleanup(() => ctl.abort());

  function drawHead() {
    const p = job.progress || {};
    head.replaceChildren(h('dl', {class: 'facts'},
      h('dt', {}, 'status'), h('dd', {id: 'job-status'}, badge(job.status),
        job.cancel_requested && !finished ? ' (cancel requested)' : ''),
      h('dt', {}, 'kind, system'), h('dd', {}, `${job.kind}, ${job.system}`),
      h('dt', {}, 'progress'), h('dd', {id: 'job-progress'}, progressEl(job)),
      h('dt', {}, 'best f'), h('dd', {id: 'job-best'}, mm(p.best_cost)),
      h('dt', {}, 'zero dynamics'), h('dd', {}, verdictText(job.verdict)),
      h('dt', {}, 'created'), h('dd', {}, when(job.created_at)),
      h('dt', {}, 'started'), h('dd', {}, when(job.started_at)),
      h('dt', {}, 'finished'), h('dd', {}, when(job.finished_at)),
      job.attempts > 1 ? [h('dt', {}, 'attempts'), h('dd', {}, job.attempts)] : null,
      job.error ? [h('dt', {}, 'error'), h('dd', {class: 'error', id: 'job-error'}, job.error)] : null));
    actions.replaceChildren();
    if (ACTIVE.has(job.status)) {
      const btn = h('button', {type: 'button', id: 'cancel', class: 'danger',
        disabled: job.cancel_requested, onclick: async () => {
          btn.disabled = true;
          try {
            job = {...job, ...(await api(`/jobs/${id}/cancel`, {method: 'POST'}))};
            line.className = 'status';
            line.textContent = job.status === 'cancelled' ? 'Cancelled.'
              : 'Cancel requested: the job stops at its next iteration.';
            drawHead();
          } catch (e) { showError(line, e); btn.disabled = false; }
        }}, job.cancel_requested ? 'Cancel requested' : 'Cancel job');
      actions.append(btn);
    }
    actions.append(h('a', {href: `#/compare?ids=${id}`, class: 'button'}, 'Compare with…'));
    if (job.kind === 'compare' && job.status === 'succeeded')
      actions.append(h('a', {href: `#/methods/${id}`, class: 'button', id: 'methods-link'},
        'Methods side by side'));
  }
  function drawConvergence() {
    conv.replaceChildren(conv.firstChild, job.kind === 'optimize' ? convergenceChart(history)
      : h('p', {class: 'muted'}, 'An inversion has no iterations.'));
  }
  async function loadAll() {
    const view = await api(`/ui/api/jobs/${id}/view`);
    job = view.job; finished = !ACTIVE.has(job.status);
    history = view.history;
    drawHead(); drawConvergence();
    eig.replaceChildren(eig.firstChild, Object.keys(view.eigenvalues).length
      ? eigenChart(view.eigenvalues) : h('p', {class: 'muted'},
        finished ? 'This job has no eigenvalues.' : 'Shown when the job has finished.'));
    drawParams(view);
    motion.replaceChildren(motion.firstChild, view.drawing ? pathChart(view.drawing)
      : h('p', {class: 'muted'}, finished ? 'This job has no path drawing.'
        : 'Shown when the job has finished.'));
    if (job.kind === 'feedforward') {
      plots.prepend(ffSec);
      ffSec.replaceChildren(ffSec.firstChild, job.status === 'succeeded'
        ? feedforwardChart(await api(`/jobs/${id}/result`)) : h('p', {class: 'muted'},
          finished ? 'No feedforward: the job did not succeed.' : 'Shown when the job has finished.'));
    }
    req.replaceChildren(req.firstChild, h('pre', {class: 'json', tabindex: '0'},
      JSON.stringify(job.request, null, 2)));
    line.className = 'status';
    line.textContent = finished ? `Job ${job.status}.` : 'Following the job live…';
    await loadArtifacts();
    if (job.status === 'succeeded') loadErrors();
    else err.replaceChildren(err.firstChild, h('p', {class: 'muted'},
      finished ? 'No result: no errors to show.' : 'Shown when the job has finished.'));
  }
  function drawParams(view) {
    const s = view.summary;
    const kids = [params.firstChild];
    if (s) kids.push(h('p', {}, `best f ${mm(s.best_cost)}; ${verdictText(s.verdict)}` +
      (s.margin !== null && s.margin !== undefined ? ` (largest Re of the zero dynamics ` +
        `${num(s.margin, 4)} 1/s)` : '') + (s.iterations_run ? `; ${s.iterations_run} ` +
        `iterations, stopped by ${s.stopped}` : '') + (s.seconds ? `; ${num(s.seconds, 3)} s` : '')));
    if (view.parameters.length) {
      kids.push(h('div', {class: 'scroll'}, h('table', {class: 'params', id: 'params-table'},
        h('caption', {}, 'The design against its reference (geometric Gamma, or w = 1 ' +
          'for the exact output) and the search bounds'),
        h('thead', {}, h('tr', {}, ['entry', 'value', 'reference', 'lower', 'upper',
          'change'].map(t => h('th', {scope: 'col'}, t)))),
        h('tbody', {}, view.parameters.map(r => h('tr', {},
          h('th', {scope: 'row'}, r.name), h('td', {class: 'num'}, num(r.value)),
          h('td', {class: 'num'}, num(r.reference)), h('td', {class: 'num'}, num(r.lower)),
          h('td', {class: 'num'}, num(r.upper)),
          h('td', {class: 'num'}, r.reference ? `${((r.value / r.reference - 1) * 100)
            .toFixed(1)} %` : '–'))))))); 
    } else kids.push(h('p', {class: 'muted'}, finished ? 'No design in this job\'s result.'
      : 'Shown when the job has finished.'));
    params.replaceChildren(...kids);
  }
  async function loadArtifacts() {
    let list;
    try { list = await api(`/jobs/${id}/artifacts`); } catch (e) {
      arts.replaceChildren(arts.firstChild, h('p', {class: 'error'}, e.message)); return;
    }
    arts.replaceChildren(arts.firstChild, list.length ? h('ul', {class: 'artifacts'},
      list.map(a => h('li', {}, h('button', {type: 'button', class: 'link',
        onclick: () => download(id, a.name).catch(e => showError(line, e))}, a.name),
      ` ${a.media_type}, ${(a.size / 1024).toFixed(1)} kB`)))
      : h('p', {class: 'muted'}, 'No files yet.'));
  }
  async function loadErrors() {
    err.replaceChildren(err.firstChild, h('p', {role: 'status'}, 'Computing the errors…'));
    try {
      const e = await api(`/ui/api/jobs/${id}/errors`, {timeout: 60000});
      err.replaceChildren(err.firstChild, errorChart(e));
    } catch (e) {
      err.replaceChildren(err.firstChild, h('p', {class: 'muted'},
        `No error history: ${e.message}.`));
    }
    err.dataset.ready = 'true';
  }
  async function follow() {
    // live: the server's event stream; polling with back-off if it breaks
    let backoff = 1000;
    while (!ctl.signal.aborted && !finished) {
      try {
        await sse(`/jobs/${id}/events?interval=0.25`, (name, data) => {
          if (name === 'deleted') { finished = true; line.textContent = 'The job was deleted.'; return; }
          job = {...job, ...data};
          const p = data.progress || {};
          if (p.iteration && p.best_cost !== null && p.best_cost !== undefined) {
            history = history.filter(x => x.iteration !== p.iteration);
            history.push({iteration: p.iteration, best_cost: p.best_cost,
              feasible_fraction: p.feasible_fraction});
            history.sort((a, b) => a.iteration - b.iteration);
            drawConvergence();
          }
          drawHead();
          if (name === 'end') finished = true;
        }, ctl.signal);
        backoff = 1000;
      } catch (e) {
        if (ctl.signal.aborted || e.status === 401) return;
        if (e.status === 404) { showError(line, e); return; }
        showError(line, e, backoff);
        await new Promise(r => setTimeout(r, backoff));
        backoff = Math.min(30000, backoff * 2);
        try { job = {...job, ...(await api(`/jobs/${id}`))}; drawHead(); } catch (e2) { /* next round */ }
        if (!ACTIVE.has(job.status)) finished = true;
      }
    }
    if (!ctl.signal.aborted) await loadAll();
  }
  (async () => {
    let delay = 1000;
    for (;;) {
      try { await loadAll(); break; } catch (e) {
        if (ctl.signal.aborted || e.status === 401) return;
        if (e.status === 404) { showError(line, e); return; }
        showError(line, e, delay);
        await new Promise(r => setTimeout(r, delay));
        delay = Math.min(30000, delay * 2);
      }
    }
    if (!finished) follow().catch(e => showError(line, e));
  })();
}

/* ------------------------------------------------------------------ compare */
function viewCompare(params) {
  heading('Compare');
  const ids = (params.get('ids') || '').split(',').filter(x => JOB_ID.test(x));
  const line = statusLine();
  const picker = h('fieldset', {class: 'picker'}, h('legend', {}, 'Jobs to compare (two or more)'));
  const out = h('div', {class: 'compare-out'});
  const nightly = h('section', {'aria-labelledby': 'h-nightly'},
    h('h2', {id: 'h-nightly'}, 'Repeated runs (nightly series)'));
  main.append(line, picker, out, nightly);
  line.textContent = 'Loading…';
  (async () => {
    try {
      const data = await api('/ui/api/jobs?status=succeeded&limit=100');
      const known = new Set(data.items.map(j => j.id));
      const extra = ids.filter(i => !known.has(i));
      const boxes = h('div', {class: 'picks'});
      for (const j of data.items) {
        boxes.append(h('label', {class: 'check'}, h('input', {type: 'checkbox', value: j.id,
          checked: ids.includes(j.id)}), ` ${short(j.id)} ${j.kind} ${j.system}, best f ` +
          `${mm(j.progress.best_cost)}, ${when(j.finished_at)}`));
      }
      for (const i of extra) boxes.append(h('label', {class: 'check'}, h('input',
        {type: 'checkbox', value: i, checked: true}), ` ${short(i)}`));
      if (!data.items.length && !extra.length)
        boxes.append(h('p', {class: 'muted'}, 'No succeeded jobs yet.'));
      picker.append(boxes, h('button', {type: 'button', id: 'compare-go', onclick: () => {
        const chosen = [...boxes.querySelectorAll('input:checked')].map(b => b.value);
        location.hash = `#/compare?ids=${chosen.join(',')}`;
      }}, 'Compare'));
      line.textContent = ids.length < 2 ? 'Pick two or more jobs.' : 'Loading the jobs…';
      if (ids.length >= 2) await compare(ids);
    } catch (e) { if (e.status !== 401) showError(line, e); }
    try { await drawSeries(); } catch (e) {
      if (e.status !== 401) nightly.append(h('p', {class: 'error'}, e.message));
    }
  })();

  async function compare(list) {
    const views = await Promise.all(list.map(i => api(`/ui/api/jobs/${i}/view`)));
    const errs = await Promise.all(list.map(i => api(`/ui/api/jobs/${i}/errors`,
      {timeout: 60000}).catch(e => ({failed: e.message}))));
    const name = v => `${short(v.job.id)} ${v.job.system}`;
    out.append(h('section', {'aria-labelledby': 'h-cconv'}, h('h2', {id: 'h-cconv'}, 'Convergence'),
      chart({id: 'compare-convergence', title: 'Best f per iteration', xLabel: 'iteration',
        yLabel: 'best f (mm, log scale)', logY: true, integerX: true,
        series: views.map((v, i) => convergenceSeries(v.history, name(v), i))})));
    const comp = h('select', {id: 'component'}, ['e_abs', 'e_ip', 'e_op'].map(k =>
      h('option', {value: k}, k)));
    const holder = h('div');
    const drawErr = () => {
      const k = comp.value;
      const ok = errs.map((e, i) => [e, views[i]]).filter(([e]) => !e.failed);
      holder.replaceChildren(chart({id: 'compare-errors', title: `${k} against time`,
        xLabel: 't (s)', yLabel: `${k} (mm)`, series: ok.map(([e, v]) => ({name: name(v),
          color: views.indexOf(v), points: e.t.map((t, j) => [t, e[k][j] * 1000])})),
        note: errs.filter(e => e.failed).map((e, i) => `${name(views[i])}: ${e.failed}`)
          .join('; ') || null}));
    };
    comp.addEventListener('change', drawErr);
    drawErr();
    out.append(h('section', {'aria-labelledby': 'h-cerr'}, h('h2', {id: 'h-cerr'},
      'End-effector errors'), h('label', {for: 'component'}, 'Component '), comp, holder));
    // parameters side by side
    const names = [];
    for (const v of views) for (const r of v.parameters) if (!names.includes(r.name)) names.push(r.name);
    const opt = (v, k) => (v.job.request.options || {})[k];
    const rows = [
      ['best f', v => mm(v.summary && v.summary.best_cost)],
      ['zero dynamics', v => verdictText(v.summary && v.summary.verdict)],
      ['margin (1/s)', v => num(v.summary && v.summary.margin, 4)],
      ['particles x iterations', v => v.job.kind === 'optimize'
        ? `${opt(v, 'particles')} x ${opt(v, 'iterations')}` : '–'],
      ['seed', v => (v.job.kind === 'optimize' ? opt(v, 'seed') : '–')],
      ['seconds', v => num(v.summary && v.summary.seconds, 3)],
      ...names.map(n => [n, v => {
        const r = v.parameters.find(x => x.name === n);
        return r ? num(r.value) : '–';
      }]),
    ];
    out.append(h('section', {'aria-labelledby': 'h-cpar'}, h('h2', {id: 'h-cpar'},
      'Parameters side by side'), h('div', {class: 'scroll'}, h('table',
      {class: 'params', id: 'compare-table'},
      h('thead', {}, h('tr', {}, h('th', {scope: 'col'}, ''), views.map(v => h('th',
        {scope: 'col'}, h('a', {href: `#/job/${v.job.id}`}, name(v)))))),
      h('tbody', {}, rows.map(([label, f]) => h('tr', {}, h('th', {scope: 'row'}, label),
        views.map(v => h('td', {class: 'num'}, f(v))))))))));
    line.textContent = `${views.length} jobs compared.`;
  }
  async function drawSeries() {
    const list = await api('/ui/api/series');
    if (!list.length) {
      nightly.append(h('p', {class: 'muted'}, 'No request has run twice yet. A nightly ' +
        'config (relocate nightly --server …) submits the same request every night; two ' +
        'or more succeeded runs of one request make a series of best f over the dates.'));
      return;
    }
    list.forEach((s, i) => nightly.append(chart({id: `series-${i}`, title: s.label,
      xLabel: 'finished', yLabel: 'best f (mm, log scale)', logY: true, xTime: true,
      series: [{name: `${s.points.length} runs`, markers: true, color: i,
        points: s.points.map(p => [Date.parse(p.date), p.best_cost * 1000]),
        tip: p => `${new Date(p[0]).toLocaleString()}: ${num(p[1], 5)} mm`}]})));
  }
}

/* ------------------------------------------------------------------ submit */
function field(loc, label, input, help) {
  input.id = input.id || `in-${loc.replace(/\./g, '-')}`;
  const errId = `err-${input.id}`;
  return h('div', {class: 'field', 'data-loc': loc},
    h('label', {for: input.id}, label), input,
    help ? h('small', {class: 'muted'}, help) : null,
    h('p', {class: 'field-error', id: errId, role: 'alert', 'data-for': loc}));
}
function viewSubmit() {
  heading('Submit a job');
  const line = statusLine();
  const general = h('div', {class: 'error', id: 'form-error', role: 'alert'});
  const preset = h('select', {name: 'preset'});
  const upload = h('input', {type: 'file', accept: '.json,application/json', name: 'spec'});
  const srcPreset = h('input', {type: 'radio', name: 'source', value: 'preset', id: 'src-preset',
    checked: true});
  const srcUpload = h('input', {type: 'radio', name: 'source', value: 'upload', id: 'src-upload'});
  const kind = h('select', {name: 'kind'}, h('option', {value: 'optimize'}, 'optimize (particle swarm)'),
    h('option', {value: 'invert'}, 'invert (one inverse model)'));
  const modes = h('input', {type: 'number', name: 'modes', min: 1, max: 12, step: 1,
    placeholder: 'the spec\'s'});
  const reduction = h('select', {name: 'reduction'}, h('option', {value: ''}, 'the spec\'s'),
    h('option', {value: 'bare'}, 'bare'), h('option', {value: 'arm'}, 'arm'));
  const parameters = h('select', {name: 'parameters'}, h('option', {value: 'gamma'}, 'Gamma'),
    h('option', {value: 'weights'}, 'weights (closed-loop systems)'));
  const relative = h('input', {type: 'number', name: 'relative', step: 'any', value: '0.2',
    min: 0});
  const output = h('select', {name: 'output'}, ['geometric', 'rigid', 'exact'].map(o =>
    h('option', {value: o}, o)));
  const method = h('select', {name: 'method'}, h('option', {value: 'classical'}, 'classical'),
    h('option', {value: 'stable'}, 'stable'));
  const simulate = h('input', {type: 'checkbox', name: 'simulate'});
  const opt = {};
  const optField = (k, label, attrs, help) => {
    opt[k] = h('input', {type: 'number', name: k, step: 'any', ...attrs});
    return field(`options.${k}`, label, opt[k], help);
  };
  const sysField = h('fieldset', {'data-loc': 'system'}, h('legend', {}, 'System'),
    h('div', {class: 'radios'}, h('label', {class: 'check'}, srcPreset, ' preset'),
      h('label', {class: 'check'}, srcUpload, ' upload a spec (JSON, as GET /systems shows it)')),
    field('system.preset', 'Preset', preset),
    field('system.upload', 'Spec file', upload),
    h('p', {class: 'field-error', role: 'alert', 'data-for': 'system', id: 'err-system'}));
  const optFields = h('fieldset', {id: 'fs-optimize', 'data-loc': 'bounds'},
    h('legend', {}, 'Output parameters (optimize)'),
    field('parameters', 'Parameters', parameters),
    field('bounds.relative', 'Bounds: ± relative to the reference', relative,
      '0.2 is the paper\'s ± 20 %'));
  const invFields = h('fieldset', {id: 'fs-invert', hidden: true},
    h('legend', {}, 'Output (invert)'), field('output', 'Output', output),
    field('method', 'Inverse model', method));
  const swarm = h('fieldset', {'data-loc': 'options'}, h('legend', {}, 'Swarm options'),
    optField('particles', 'Particles', {min: 1, step: 1, value: 12}),
    optField('iterations', 'Iterations', {min: 1, step: 1, value: 4}),
    optField('seed', 'Seed', {min: 0, step: 1, value: 0}),
    optField('workers', 'Workers (joblib)', {min: 1, step: 1, value: 1}),
    optField('c1', 'c1 (cognitive)', {placeholder: 'default'}),
    optField('c2', 'c2 (social)', {placeholder: 'default'}),
    optField('w', 'w (inertia)', {placeholder: 'default'}),
    optField('tol', 'tol (stop when the improvement stalls)', {placeholder: 'none'}),
    h('p', {class: 'field-error', role: 'alert', 'data-for': 'options', id: 'err-options'}));
  const submit = h('button', {type: 'submit', id: 'submit'}, 'Submit job');
  const form = h('form', {class: 'submit-form', novalidate: true, id: 'submit-form',
    'aria-describedby': 'form-error'},
  general, sysField, field('kind', 'Kind', kind),
  h('fieldset', {}, h('legend', {}, 'Model'),
    field('modes', 'Shape functions per elastic part', modes), field('reduction', 'Reduction', reduction),
    h('div', {class: 'field', 'data-loc': 'simulate'}, h('label', {class: 'check'}, simulate,
      ' verify by a forward simulation with PID'),
    h('p', {class: 'field-error', role: 'alert', 'data-for': 'simulate'}))),
  optFields, invFields, swarm, submit, line);
  main.append(form);
  const syncKind = () => {
    optFields.hidden = kind.value !== 'optimize';
    invFields.hidden = kind.value !== 'invert';
    swarm.hidden = kind.value !== 'optimize';
  };
  kind.addEventListener('change', syncKind);
  const syncSource = () => {
    preset.disabled = !srcPreset.checked; upload.disabled = srcPreset.checked;
  };
  srcPreset.addEventListener('change', syncSource); srcUpload.addEventListener('change', syncSource);
  syncSource();
  api('/systems').then(list => {
    preset.replaceChildren(...list.map(s => h('option', {value: s.name}, s.name)));
  }).catch(e => {
    if (e.status === 401) return;
    preset.replaceChildren(h('option', {value: 'serial'}, 'serial'));
    showError(line, {message: `the presets could not be loaded (${e.message}); type-free ` +
      'default "serial" offered'});
  });

  function clearErrors() {
    general.textContent = '';
    form.querySelectorAll('.field-error').forEach(p => { p.textContent = ''; });
    form.querySelectorAll('[aria-invalid]').forEach(el => el.removeAttribute('aria-invalid'));
  }
  function place(loc, msg) {
    // the element naming the longest prefix of loc gets the message
    // pydantic's union branch names (str, ManipulatorSpec, function-after[...]) say
    // nothing to a user: they are dropped from the path before it is matched
    const parts = loc.replace(/^body\.?/, '').split('.')
      .filter(x => !/[[(]|^[A-Z][a-z]+[A-Z]\w*$|^str$/.test(x));
    for (let n = parts.length; n > 0; n--) {
      const key = parts.slice(0, n).join('.');
      const slot = form.querySelector(`.field-error[data-for="${CSS.escape(key)}"]`) ||
        (form.querySelector(`.field[data-loc="${CSS.escape(key)}"] .field-error`));
      if (slot && !slot.closest('[hidden]')) {
        const rest = parts.slice(n).join('.');  // where inside the field
        const text = rest ? `${rest}: ${msg}` : msg;
        slot.textContent = slot.textContent ? `${slot.textContent}; ${text}` : text;
        const input = slot.parentElement.querySelector('input, select');
        if (input) { input.setAttribute('aria-invalid', 'true'); input.setAttribute('aria-describedby', slot.id); }
        return slot;
      }
    }
    return null;
  }
  function numberOf(el, integer) {
    if (el.value === '') return el.validity && el.validity.badInput ? NaN : undefined;
    return integer ? Number(el.value) : parseFloat(el.value);
  }
  async function body() {
    const req = {kind: kind.value};
    if (srcPreset.checked) req.system = preset.value;
    else {
      const file = upload.files[0];
      if (!file) throw new ApiError(-1, 'choose a spec file', [{loc: 'system.upload', msg: 'choose a JSON file'}]);
      try { req.system = JSON.parse(await file.text()); } catch (e) {
        throw new ApiError(-1, 'the spec file is not JSON', [{loc: 'system.upload',
          msg: `not JSON: ${e.message}`}]);
      }
    }
    const m = numberOf(modes, true);
    if (m !== undefined) req.modes = m;
    if (reduction.value) req.reduction = reduction.value;
    if (simulate.checked) req.simulate = true;
    if (kind.value === 'optimize') {
      req.parameters = parameters.value;
      const r = numberOf(relative);
      if (r !== undefined) req.bounds = {relative: r};
      req.options = {};
      for (const [k, el] of Object.entries(opt)) {
        const v = numberOf(el, ['particles', 'iterations', 'seed', 'workers'].includes(k));
        if (v !== undefined) req.options[k] = Number.isNaN(v) ? el.value : v;
      }
    } else {
      req.output = output.value; req.method = method.value;
    }
    return req;
  }
  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    clearErrors();
    submit.disabled = true;
    line.className = 'status'; line.textContent = 'Submitting…';
    try {
      const created = await api('/jobs', {method: 'POST', body: await body()});
      line.textContent = `Job ${short(created.id)} submitted.`;
      location.hash = `#/job/${created.id}`;
    } catch (e) {
      if (e.status === 401) return;
      line.textContent = '';
      general.textContent = e.status > 0 ? `The server refused the job (${e.status}): ${e.message}`
        : `Not submitted: ${e.message}`;
      let first = null;
      // an uploaded spec is an object: the union's "should be a valid string" (a preset
      // name) is not what went wrong
      const errors = (e.errors || []).filter(x => srcPreset.checked ||
        !/^(body\.)?system\.str$/.test(x.loc));
      for (const x of errors) { const slot = place(x.loc, x.msg); first = first || slot; }
      const target = first && first.parentElement.querySelector('input, select');
      (target || submit).focus();
    } finally { submit.disabled = false; }
  });
}

window.addEventListener('hashchange', route);
route();

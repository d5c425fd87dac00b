/* relocate dashboard: the methods view of a compare job (#/methods/<id>): every
 * feedforward method's verified errors, inputs and times side by side, and their e_abs(t)
 * in one log-scale chart. Uses the helpers of app.js (h, api, chart, heading, ...). */
'use strict';

const FLOOR_MM = 1e-6;   // errors below a nanometre (at rest, before the motion) drawn at it

function viewMethods(id) {
  heading(`Methods of job ${short(id)}`);
  const line = statusLine();
  line.textContent = 'Loading the comparison…';
  const table = h('section', {'aria-labelledby': 'h-mt'}, h('h2', {id: 'h-mt'}, 'Methods'));
  const plot = h('section', {'aria-labelledby': 'h-mp'}, h('h2', {id: 'h-mp'},
    'End-effector error of every method'));
  main.append(line, h('p', {}, h('a', {href: `#/job/${id}`}, 'Back to the job')), table, plot);
  let live = true;
  onCleanup(() => { live = false; });
  api(`/ui/api/jobs/${id}/methods`, {timeout: 60000}).then(v => {
    if (!live) return;
    line.textContent = `${v.system} (${v.kinematics} kinematics): ${v.rows.length} methods.`;
    table.replaceChildren(table.firstChild, methodsTable(v.rows), standingText(v.standing));
    const series = v.rows.filter(r => v.series[r.method]).map((r, i) => ({
      name: r.method, color: i, points: v.series[r.method].t.map((t, j) =>
        [t, Math.max(v.series[r.method].e_abs[j] * 1000, FLOOR_MM)])}));
    plot.replaceChildren(plot.firstChild, chart({id: 'methods-errors', logY: true,
      title: 'e_abs against time (the project\'s simulation with the PID)', xLabel: 't (s)',
      yLabel: 'e_abs (mm, log scale)', series,
      note: 'The shaped methods move later and longer (their time added); errors below ' +
        '1e-6 mm are drawn at 1e-6 mm.'}));
  }).catch(e => { if (live) showError(line, e); });
}
function methodsTable(rows) {
  const cols = [
    ['method', r => r.method], ['what', r => r.label],
    ['simulation + PID', r => mm(r.max_e_abs_m)],
    ['engine, open loop', r => mm(r.engine_open_loop_m)],
    ['engine, PID', r => mm(r.engine_pid_m)],
    ['peak inputs', r => (r.peak_input || []).map(x => num(x, 3)).join(', ') || '–'],
    ['time added (s)', r => num(r.time_added_s, 3)],
    ['compute (s)', r => num(r.compute_seconds, 3)],
    ['status', r => r.status + (r.message ? `: ${r.message}` : '')],
  ];
  return h('div', {class: 'scroll'}, h('table', {class: 'params', id: 'methods-table'},
    h('caption', {}, 'Max e_abs of each feedforward in the project\'s simulation with the ' +
      'PID and in the independent engine; the feedforward\'s peak inputs'),
    h('thead', {}, h('tr', {}, cols.map(c => h('th', {scope: 'col'}, c[0])))),
    h('tbody', {}, rows.map(r => h('tr', {'data-method': r.method}, cols.map((c, k) =>
      k === 0 ? h('th', {scope: 'row'}, c[1](r)) : h('td', {}, c[1](r))))))));
}
function standingText(s) {
  if (!s) return h('p', {class: 'muted'}, 'Relocation against the OCP: needs both methods.');
  return h('p', {id: 'standing'}, `Relocation's error is ${num(s.error_ratio, 3)} times the ` +
    `OCP's (${s.error === 'engine_open_loop_m' ? 'engine, open loop' : 'simulation + PID'});` +
    ` one inversion for a new motion takes ${num(s.new_motion_seconds, 3)} s, ` +
    `${num(100 * s.time_fraction, 3)} % of the OCP's ${num(s.ocp_seconds, 3)} s.`);
}

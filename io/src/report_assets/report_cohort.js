// osteomap report, a data set's page only (inlined after report.js by report_html.cpp when the folder is a
// data set): a subject selector in place of the section buttons, and the list of every subject with its
// status (failed subjects, missing case folders and subjects left out named). It opens a section with
// window.osteomapShowRun(k) (data.runs[k]; its promise resolves once the meshes are drawn), a hook that
// report_html.cpp adds to report.js for this page only, so a single run's page is unchanged.
// "#cohort-test" in the address: after the first subject is drawn, switch to the next one and write what
// changed as JSON into <pre id="selftest"> (tests/cli/test_cli_report.cpp).
(function () {
  'use strict';
  var data = JSON.parse(document.getElementById('osteomap-data').textContent);
  var cohort = data.cohort;
  if (!cohort) return;
  var nav = document.getElementById('runs'), buttons = nav.querySelectorAll('button');
  nav.hidden = true;

  // ---- the selector ------------------------------------------------------------------------------------------
  var label = document.createElement('label'), select = document.createElement('select');
  select.id = 'subject';
  label.appendChild(document.createTextNode('Subject '));
  label.appendChild(select);
  nav.parentNode.insertBefore(label, nav);
  var ds = document.createElement('option');
  ds.value = '0';
  ds.textContent = '(data set: tables and plots)';
  select.appendChild(ds);
  cohort.subjects.forEach(function (s) {
    var o = document.createElement('option');
    o.value = String(s.run);
    o.textContent = (s.kind === 'followup' ? 'follow-up ' : '') + s.subject + (s.run >= 0 ? ' (' + s.meshes + ' meshes)' : ' — ' + (s.note || 'no mesh'));
    o.disabled = s.run < 0;
    select.appendChild(o);
  });
  function open(k) { return window.osteomapShowRun(k); }
  select.addEventListener('change', function () { open(Number(select.value)).catch(function (e) { console.error(String(e)); }); });
  // The page opened a section itself (the first subject, or #run=<folder>): show it in the selector.
  function sync() {
    for (var k = 0; k < buttons.length; ++k) if (buttons[k].classList.contains('active')) select.value = String(k);
  }
  var observer = new MutationObserver(sync);
  for (var k = 0; k < buttons.length; ++k) observer.observe(buttons[k], { attributes: true, attributeFilter: ['class'] });
  sync();

  // ---- every subject, its status --------------------------------------------------------------------------------
  var box = document.createElement('details'), summary = document.createElement('summary');
  box.id = 'cohort-subjects';
  var failed = cohort.subjects.filter(function (s) { return /^failed/.test(s.status); });
  var left = cohort.subjects.filter(function (s) { return s.run < 0; });
  summary.textContent = 'Subjects and pairs: ' + cohort.subjects.length + ', ' + failed.length + ' failed, meshes of ' +
    cohort.included + ' in this page' + (left.length ? ' (' + left.length + ' without: see the list)' : '');
  box.appendChild(summary);
  var t = document.createElement('table'), head = document.createElement('tr');
  ['subject', 'kind', 'status', 'case folder', 'meshes', 'in this page'].forEach(function (c) {
    var th = document.createElement('th'); th.textContent = c; head.appendChild(th);
  });
  t.appendChild(head);
  cohort.subjects.forEach(function (s) {
    var tr = document.createElement('tr');
    if (/^failed/.test(s.status) || s.missing.length) tr.style.background = '#fde8e8';  // report.css: unchanged
    var note = s.run >= 0 ? 'yes' : (s.note || 'no');
    if (s.missing.length) note += '; missing: ' + s.missing.slice(0, 5).join(', ') + (s.missing.length > 5 ? ', …' : '');
    [s.subject, s.kind === 'followup' ? 'follow-up pair' : 'spine', s.status, s.folder, String(s.meshes), note].forEach(function (c) {
      var td = document.createElement('td'); td.textContent = c; tr.appendChild(td);
    });
    t.appendChild(tr);
  });
  var tb = document.createElement('div');
  tb.className = 'table-box';
  tb.appendChild(t);
  box.appendChild(tb);
  box.open = failed.length > 0 || left.length > 0;
  var header = document.querySelector('header');
  header.parentNode.insertBefore(box, header.nextSibling);

  // ---- self-test (#cohort-test) --------------------------------------------------------------------------------
  if (location.hash !== '#cohort-test') return;
  var canvas = document.getElementById('view');
  function pixels() {  // the WebGL canvas (preserveDrawingBuffer) copied into a 2D one
    var c = document.createElement('canvas');
    c.width = canvas.width; c.height = canvas.height;
    var g = c.getContext('2d');
    g.drawImage(canvas, 0, 0);
    return g.getImageData(0, 0, c.width, c.height).data;
  }
  function foreground(px) {
    var n = 0;
    for (var i = 0; i < px.length; i += 4) if (px[i] < 245 || px[i + 1] < 245 || px[i + 2] < 245) ++n;
    return n;
  }
  function heading() { var h = document.querySelector('#panels h2'); return h ? h.textContent : ''; }
  var included = cohort.subjects.filter(function (s) { return s.run >= 0; });
  var result = { subjects: cohort.subjects.length, in_selector: select.options.length - 1,
                 disabled: Array.prototype.filter.call(select.options, function (o) { return o.disabled; }).length,
                 failed_listed: failed.map(function (s) { return s.subject; }),
                 rows: t.querySelectorAll('tr').length - 1 };
  var pre = document.getElementById('selftest');
  function finish() {
    var err = document.getElementById('errors');
    result.errors = err.hidden ? [] : err.textContent.split('\n');
    pre.textContent = JSON.stringify(result);
    pre.setAttribute('data-done', '1');
  }
  if (included.length < 2) { result.error = 'fewer than 2 subjects with meshes'; finish(); return; }
  var first = included[0], second = included[1], before = null;
  open(first.run).then(function () {
    result.first = first.subject;
    result.selected_before = select.value;
    result.heading_before = heading();
    before = pixels();
    result.foreground_before = foreground(before);
    return open(second.run);
  }).then(function () {
    var after = pixels(), n = 0;
    for (var i = 0; i < after.length; i += 4)
      if (after[i] !== before[i] || after[i + 1] !== before[i + 1] || after[i + 2] !== before[i + 2]) ++n;
    result.second = second.subject;
    result.selected_after = select.value;
    result.heading_after = heading();
    result.foreground_after = foreground(after);
    result.changed_pixels = n;
    finish();
  }).catch(function (e) { result.error = String(e && e.message || e); finish(); });
})();

// osteomap report: the page's code (inlined into report.html by osteomap's report_html.cpp; three.js r111+).
// Data: the JSON of <script id="osteomap-data"> (format: io/include/osteomap/io/report_html.h).
// "#test" in the address runs a self-test after the first render and writes its JSON into <pre id="selftest">.
(function () {
  'use strict';
  var errors = [];
  function showError(msg) {
    errors.push(String(msg));
    var box = document.getElementById('errors');
    box.hidden = false;
    box.textContent = errors.join('\n');
  }
  window.addEventListener('error', function (e) { showError('error: ' + e.message); });
  ['error', 'warn'].forEach(function (level) {  // the self-test reports console errors and warnings too
    var original = console[level];
    console[level] = function () {
      showError('console.' + level + ': ' + Array.prototype.join.call(arguments, ' '));
      return original.apply(console, arguments);
    };
  });
  window.addEventListener('unhandledrejection', function (e) { showError('error: ' + (e.reason && e.reason.message || e.reason)); });

  var data = JSON.parse(document.getElementById('osteomap-data').textContent);
  var testMode = location.hash === '#test';
  document.title = data.title;
  document.getElementById('title').textContent = data.title;

  // ---- arrays: base64 (+ zlib) -> ArrayBuffer, each decoded once ----------------------------------------
  var decoded = {};
  function base64Bytes(text) {
    var bin = atob(text), out = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; ++i) out[i] = bin.charCodeAt(i);
    return out;
  }
  // Compressed arrays: inflate, join the byte planes, undo the delta coding (typed arrays wrap modulo 2^bits).
  function undoPlanes(bytes, a) {
    var n = bytes.length / a.elem, out = a.elem === 2 ? new Uint16Array(n) : new Uint32Array(n), i, k;
    for (i = 0; i < n; ++i) {
      var v = 0;
      for (k = 0; k < a.elem; ++k) v += bytes[k * n + i] * Math.pow(256, k);
      out[i] = v;
    }
    if (a.stride > 0) for (i = a.stride; i < n; ++i) { var z = out[i]; out[i] = out[i - a.stride] + (z % 2 ? -(z + 1) / 2 : z / 2); }
    return out.buffer;
  }
  function arrayBuffer(id) {
    if (!decoded[id]) {
      var a = data.arrays[id], bytes = base64Bytes(a.data);
      if (!data.compressed) decoded[id] = Promise.resolve(bytes.buffer);
      else if (typeof DecompressionStream === 'undefined')
        decoded[id] = Promise.reject(new Error('this browser has no DecompressionStream (Chrome 80+, Firefox 113+, Safari 16.4+)'));
      else decoded[id] = new Response(new Blob([bytes]).stream().pipeThrough(new DecompressionStream('deflate')))
        .arrayBuffer().then(function (buf) { return undoPlanes(new Uint8Array(buf), a); });
    }
    return decoded[id];
  }

  // ---- colours --------------------------------------------------------------------------------------------
  var VIRIDIS = [[68, 1, 84], [72, 40, 120], [62, 74, 137], [49, 104, 142], [38, 130, 142], [31, 158, 137],
                 [53, 183, 121], [109, 205, 89], [180, 222, 44], [253, 231, 37]];
  var DIVERGING = [[33, 102, 172], [103, 169, 207], [209, 229, 240], [247, 247, 247], [253, 219, 199],
                   [239, 138, 98], [178, 24, 43]];
  var CATEGORY = [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189], [140, 86, 75],
                  [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207]];
  var MISSING = [150, 150, 150], PLAIN = [225, 215, 190];
  function ramp(stops, t) {
    t = Math.min(1, Math.max(0, t)) * (stops.length - 1);
    var i = Math.min(stops.length - 2, Math.floor(t)), f = t - i, a = stops[i], b = stops[i + 1];
    return [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2])];
  }
  function css(c) { return 'rgb(' + c.map(Math.round).join(',') + ')'; }

  // ---- three.js scene and a small orbit control (z up: RAS+ superior) ------------------------------------
  var canvas = document.getElementById('view');
  var renderer = new THREE.WebGLRenderer({ canvas: canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setClearColor(0xffffff, 1);
  var scene = new THREE.Scene();
  var camera = new THREE.PerspectiveCamera(35, 1, 0.1, 1e5);
  camera.up.set(0, 0, 1);
  scene.add(new THREE.AmbientLight(0xffffff, 0.45));
  var light = new THREE.DirectionalLight(0xffffff, 0.65);
  camera.add(light);
  light.position.set(0.3, 0.5, 1);
  scene.add(camera);
  var group = new THREE.Group();
  scene.add(group);
  var orbit = { target: new THREE.Vector3(), radius: 100, theta: 0.5, phi: 1.25 };
  var home = null;
  function placeCamera() {
    var s = Math.sin(orbit.phi);
    camera.position.set(orbit.target.x + orbit.radius * s * Math.cos(orbit.theta),
                        orbit.target.y + orbit.radius * s * Math.sin(orbit.theta),
                        orbit.target.z + orbit.radius * Math.cos(orbit.phi));
    camera.near = orbit.radius / 100;
    camera.far = orbit.radius * 100;
    camera.lookAt(orbit.target);
    camera.updateProjectionMatrix();
  }
  function resize() {
    var w = canvas.clientWidth || 800, h = canvas.clientHeight || 600;
    renderer.setPixelRatio(window.devicePixelRatio || 1);
    renderer.setSize(w, h, false);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
  }
  var pending = false;
  function render() {
    pending = false;
    resize();
    placeCamera();
    renderer.render(scene, camera);
  }
  function requestRender() {
    if (!pending) { pending = true; requestAnimationFrame(render); }
  }
  window.addEventListener('resize', requestRender);
  var drag = null;
  canvas.addEventListener('contextmenu', function (e) { e.preventDefault(); });
  canvas.addEventListener('pointerdown', function (e) {
    drag = { x: e.clientX, y: e.clientY, pan: e.button === 2 || e.shiftKey };
    canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener('pointerup', function () { drag = null; });
  canvas.addEventListener('pointermove', function (e) {
    if (!drag) { hoverAt(e); return; }
    var dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      var k = orbit.radius * 0.0015;
      var right = new THREE.Vector3().setFromMatrixColumn(camera.matrix, 0);
      var up = new THREE.Vector3().setFromMatrixColumn(camera.matrix, 1);
      orbit.target.addScaledVector(right, -dx * k).addScaledVector(up, dy * k);
    } else {
      orbit.theta -= dx * 0.008;
      orbit.phi = Math.min(Math.PI - 0.01, Math.max(0.01, orbit.phi - dy * 0.008));
    }
    requestRender();
  });
  canvas.addEventListener('wheel', function (e) {
    e.preventDefault();
    orbit.radius *= Math.exp(e.deltaY * 0.001);
    requestRender();
  }, { passive: false });
  document.getElementById('reset-view').addEventListener('click', function () {
    if (home) { orbit.target.copy(home.target); orbit.radius = home.radius; orbit.theta = home.theta; orbit.phi = home.phi; }
    requestRender();
  });

  // ---- meshes of a run --------------------------------------------------------------------------------------
  function loadMesh(m) {
    var ids = [m.pos.array, m.index].concat(m.properties.map(function (p) { return p.array; }));
    return Promise.all(ids.map(arrayBuffer)).then(function (bufs) {
      var q = new Uint16Array(bufs[0]), idx = new Uint32Array(bufs[1]), n = m.vertices;
      if (q.length !== 3 * n || idx.length !== 3 * m.faces) throw new Error(m.name + ': arrays of the wrong size');
      var pos = new Float32Array(3 * n);
      for (var i = 0; i < n; ++i)
        for (var a = 0; a < 3; ++a) pos[3 * i + a] = m.pos.min[a] + m.pos.step[a] * q[3 * i + a];
      var g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
      g.setIndex(new THREE.BufferAttribute(idx, 1));
      g.computeVertexNormals();
      g.computeBoundingBox();
      g.setAttribute('color', new THREE.BufferAttribute(new Float32Array(3 * n), 3));
      var values = {};
      m.properties.forEach(function (p, k) {
        var u = new Uint16Array(bufs[2 + k]), v = new Float32Array(n);
        for (var i = 0; i < n; ++i) v[i] = u[i] === 65535 ? NaN : p.min + p.step * u[i];
        values[p.name] = v;
      });
      var material = new THREE.MeshPhongMaterial({
        vertexColors: THREE.VertexColors !== undefined ? THREE.VertexColors : true, shininess: 12 });
      var mesh = new THREE.Mesh(g, material);
      mesh.userData = { info: m, values: values };
      return mesh;
    });
  }

  // Properties of the run: union over its meshes; categories merged; plus the follow-up's ε map.
  function runProperties(run) {
    var props = {}, order = [];
    run.meshes.forEach(function (m) {
      m.properties.forEach(function (p) {
        if (!props[p.name]) { props[p.name] = { name: p.name, categories: null }; order.push(p.name); }
        if (p.categories) {
          var c = props[p.name].categories || (props[p.name].categories = {});
          p.categories.forEach(function (x) { c[x.value] = x.name; });
        }
      });
    });
    var list = order.map(function (n) { return props[n]; });
    if (props.tex_diff && props.geom_norm)
      list.unshift({ name: 'tex_diff + eps*geom_norm', categories: null, epsilon: true });
    return list;
  }
  function defaultProperty(run, list) {
    var prefer = run.kind === 'spine' ? ['region'] : run.kind === 'followup' ? ['tex_diff + eps*geom_norm', 'followup_product']
      : ['hu_internal', 'hu_euclidean'];
    for (var i = 0; i < prefer.length; ++i)
      for (var j = 0; j < list.length; ++j) if (list[j].name === prefer[i]) return list[j].name;
    return list.length ? list[0].name : '';
  }

  var state = { run: null, meshes: [], props: [], prop: '', epsilon: 0.5, range: null };
  function valuesOf(mesh, prop) {
    var v = mesh.userData.values;
    if (prop.epsilon) {
      var key = 'eps:' + state.epsilon;
      if (!mesh.userData.epsKey || mesh.userData.epsKey !== key) {
        var t = v.tex_diff, g = v.geom_norm, out = new Float32Array(t.length);
        for (var i = 0; i < t.length; ++i) out[i] = t[i] + state.epsilon * g[i];
        mesh.userData.eps = out;
        mesh.userData.epsKey = key;
      }
      return mesh.userData.eps;
    }
    return v[prop.name] || null;
  }
  function currentProp() {
    for (var i = 0; i < state.props.length; ++i) if (state.props[i].name === state.prop) return state.props[i];
    return null;
  }
  function colourRange(prop) {
    var all = [];
    state.meshes.forEach(function (m) {
      var v = valuesOf(m, prop);
      if (!v) return;
      var stride = Math.max(1, Math.floor(v.length / 20000));
      for (var i = 0; i < v.length; i += stride) if (isFinite(v[i])) all.push(v[i]);
    });
    if (!all.length) return null;
    all.sort(function (a, b) { return a - b; });
    var lo = all[Math.floor(0.01 * (all.length - 1))], hi = all[Math.ceil(0.99 * (all.length - 1))];
    var signed = all[0] < 0 && all[all.length - 1] > 0;
    if (signed) { var s = Math.max(Math.abs(lo), Math.abs(hi)); lo = -s; hi = s; }
    if (!(hi > lo)) hi = lo + 1;
    return { lo: lo, hi: hi, signed: signed, min: all[0], max: all[all.length - 1] };
  }
  function recolour() {
    var prop = currentProp();
    state.range = prop && !prop.categories ? colourRange(prop) : null;
    var catIndex = {};
    if (prop && prop.categories) Object.keys(prop.categories).map(Number).sort(function (a, b) { return a - b; })
      .forEach(function (v, k) { catIndex[v] = k; });
    state.meshes.forEach(function (m) {
      var col = m.geometry.attributes.color.array, v = prop ? valuesOf(m, prop) : null;
      for (var i = 0, n = col.length / 3; i < n; ++i) {
        var c;
        if (!v) c = PLAIN;
        else if (!isFinite(v[i])) c = MISSING;
        else if (prop.categories) c = CATEGORY[catIndex[Math.round(v[i])] % CATEGORY.length];
        else c = ramp(state.range.signed ? DIVERGING : VIRIDIS, (v[i] - state.range.lo) / (state.range.hi - state.range.lo));
        col[3 * i] = c[0] / 255; col[3 * i + 1] = c[1] / 255; col[3 * i + 2] = c[2] / 255;
      }
      m.geometry.attributes.color.needsUpdate = true;
    });
    drawLegend(prop);
  }
  function fmt(x) {
    if (!isFinite(x)) return 'n/a';
    var a = Math.abs(x);
    return a >= 1000 ? x.toFixed(0) : a >= 10 ? x.toFixed(1) : a >= 0.1 ? x.toFixed(3) : x.toPrecision(3);
  }
  function drawLegend(prop) {
    var box = document.getElementById('legend');
    box.innerHTML = '';
    if (!prop) { box.textContent = 'no per-vertex property'; return; }
    var title = document.createElement('div');
    title.textContent = prop.epsilon ? 'tex_diff + ' + state.epsilon.toFixed(2) + ' · geom_norm' : prop.name;
    box.appendChild(title);
    if (prop.categories) {
      Object.keys(prop.categories).map(Number).sort(function (a, b) { return a - b; }).forEach(function (v, k) {
        var row = document.createElement('div'), sw = document.createElement('span');
        sw.className = 'swatch';
        sw.style.background = css(CATEGORY[k % CATEGORY.length]);
        row.appendChild(sw);
        row.appendChild(document.createTextNode(v + ': ' + prop.categories[v]));
        box.appendChild(row);
      });
    } else if (state.range) {
      var r = state.range, bar = document.createElement('div'), stops = [];
      for (var i = 0; i <= 10; ++i) stops.push(css(ramp(r.signed ? DIVERGING : VIRIDIS, i / 10)) + ' ' + i * 10 + '%');
      bar.className = 'bar';
      bar.style.background = 'linear-gradient(to right,' + stops.join(',') + ')';
      box.appendChild(bar);
      var ticks = document.createElement('div');
      ticks.className = 'ticks';
      [r.lo, 0.5 * (r.lo + r.hi), r.hi].forEach(function (x) {
        var s = document.createElement('span'); s.textContent = fmt(x); ticks.appendChild(s);
      });
      box.appendChild(ticks);
      var note = document.createElement('div');
      note.className = 'help';
      note.textContent = (r.signed ? 'symmetric ' : '') + 'p1–p99, clamped; values ' + fmt(r.min) + ' to ' + fmt(r.max);
      box.appendChild(note);
    } else {
      box.appendChild(document.createTextNode('no finite value'));
    }
  }

  // ---- hover: raycast -> nearest vertex of the hit triangle -> value --------------------------------------
  var raycaster = new THREE.Raycaster(), hoverPending = null;
  //! The text for the point (x, y) of the canvas, CSS pixels: mesh, nearest vertex of the hit triangle, value.
  function pick(x, y) {
    var rect = canvas.getBoundingClientRect();
    raycaster.setFromCamera(new THREE.Vector2((x / rect.width) * 2 - 1, -(y / rect.height) * 2 + 1), camera);
    var hit = raycaster.intersectObjects(group.children, false)[0];
    if (!hit || !hit.face) return '';
    var pos = hit.object.geometry.attributes.position, best = -1, bestD = Infinity;
    [hit.face.a, hit.face.b, hit.face.c].forEach(function (i) {
      var d = new THREE.Vector3().fromBufferAttribute(pos, i).distanceToSquared(hit.point);
      if (d < bestD) { bestD = d; best = i; }
    });
    var prop = currentProp(), v = prop ? valuesOf(hit.object, prop) : null;
    var text = hit.object.userData.info.name + ' · vertex ' + best;
    if (v) {
      var value = v[best];
      text += ' · ' + (prop.epsilon ? 'tex_diff + ε·geom_norm' : prop.name) + ' = ' +
        (prop.categories && isFinite(value) ? Math.round(value) + ' (' + prop.categories[Math.round(value)] + ')' : fmt(value));
    }
    return text;
  }
  function hoverAt(e) {
    hoverPending = e;
    requestAnimationFrame(function () {
      if (!hoverPending) return;
      var ev = hoverPending, rect = canvas.getBoundingClientRect();
      hoverPending = null;
      document.getElementById('hover').textContent = pick(ev.clientX - rect.left, ev.clientY - rect.top);
    });
  }

  // ---- panels -------------------------------------------------------------------------------------------------
  function parseCsv(text) {
    var rows = [], row = [], cell = '', q = false;
    for (var i = 0; i < text.length; ++i) {
      var ch = text[i];
      if (q) {
        if (ch === '"') { if (text[i + 1] === '"') { cell += '"'; ++i; } else q = false; } else cell += ch;
      } else if (ch === '"') q = true;
      else if (ch === ',') { row.push(cell); cell = ''; }
      else if (ch === '\n') { row.push(cell); rows.push(row); row = []; cell = ''; }
      else if (ch !== '\r') cell += ch;
    }
    if (cell !== '' || row.length) { row.push(cell); rows.push(row); }
    return rows;
  }
  function tableOf(rows, maxRows) {
    var t = document.createElement('table'), head = document.createElement('tr');
    (rows[0] || []).forEach(function (c) { var th = document.createElement('th'); th.textContent = c; head.appendChild(th); });
    t.appendChild(head);
    rows.slice(1, 1 + maxRows).forEach(function (r) {
      var tr = document.createElement('tr');
      r.forEach(function (c) { var td = document.createElement('td'); td.textContent = c; tr.appendChild(td); });
      t.appendChild(tr);
    });
    var box = document.createElement('div');
    box.className = 'table-box';
    box.appendChild(t);
    if (rows.length - 1 > maxRows) {
      var p = document.createElement('p'); p.className = 'help';
      p.textContent = 'first ' + maxRows + ' of ' + (rows.length - 1) + ' rows shown (the whole table is in the CSV file)';
      box.appendChild(p);
    }
    return box;
  }
  function section(title, open, content) {
    var d = document.createElement('details'), s = document.createElement('summary');
    s.textContent = title;
    d.appendChild(s);
    d.appendChild(content);
    d.open = open;
    return d;
  }
  function spineSummary(run) {
    var t = run.tables.filter(function (x) { return x.name === 'vertebrae.csv'; })[0];
    if (!t) return null;
    var rows = parseCsv(t.text), h = rows[0] || [];
    var cols = ['subject', 'name', 'status', 'T1_mm', 'T2_mm', 'T3_mm', 'body_internal_mean', 'arch_internal_mean',
                'processes_internal_mean', 'outlier', 'warnings'].filter(function (c) { return h.indexOf(c) >= 0; });
    var out = [cols];
    rows.slice(1).forEach(function (r) {
      if (r.length > 1) out.push(cols.map(function (c) { return r[h.indexOf(c)]; }));
    });
    return tableOf(out, 1000);
  }
  function buildPanels(run) {
    var panels = document.getElementById('panels');
    panels.innerHTML = '';
    var h = document.createElement('h2');
    h.textContent = run.kind + ' · ' + run.name + ' · ' + run.meshes.length + ' mesh(es)';
    panels.appendChild(h);
    if (run.kind === 'spine') {
      var s = spineSummary(run);
      if (s) panels.appendChild(section('Vertebrae: regions, T1–T3 (mm), internal mean grey level per region', true, s));
    }
    if (run.kind === 'followup') {
      var sites = run.tables.filter(function (x) { return x.name === 'sites.csv'; })[0];
      if (sites) panels.appendChild(section('Erosion sites (sites.csv)', true, tableOf(parseCsv(sites.text), 500)));
    }
    run.plots.forEach(function (p, k) {
      var div = document.createElement('div');
      div.className = 'plot';
      div.innerHTML = p.svg;
      panels.appendChild(section('Plot: ' + p.name, k < 2 && run.kind === 'spine', div));
    });
    run.tables.forEach(function (t) {
      panels.appendChild(section('Table: ' + t.name, false, tableOf(parseCsv(t.text), 2000)));
    });
    if (run.summary !== undefined) {
      var pre = document.createElement('pre');
      pre.className = 'json';
      pre.textContent = run.summary;
      panels.appendChild(section('Provenance and summary (summary.json)', false, pre));
    }
  }

  // ---- run selection -------------------------------------------------------------------------------------------
  var selectBox = document.getElementById('property');
  function fillSelect() {
    selectBox.innerHTML = '';
    var none = document.createElement('option');
    none.value = ''; none.textContent = '(plain)';
    selectBox.appendChild(none);
    state.props.forEach(function (p) {
      var o = document.createElement('option');
      o.value = p.name; o.textContent = p.name + (p.categories ? ' (categories)' : '');
      selectBox.appendChild(o);
    });
    selectBox.value = state.prop;
  }
  function setProperty(name) {
    state.prop = name;
    selectBox.value = name;
    var p = currentProp();
    document.getElementById('epsilon-box').hidden = !(p && p.epsilon);
    recolour();
    requestRender();
  }
  selectBox.addEventListener('change', function () { setProperty(selectBox.value); });
  var eps = document.getElementById('epsilon');
  eps.addEventListener('input', function () {
    state.epsilon = Number(eps.value);
    document.getElementById('epsilon-value').textContent = state.epsilon.toFixed(2);
    recolour();
    requestRender();
  });
  var loaded = {};
  function showRun(k) {
    var run = data.runs[k];
    Array.prototype.forEach.call(document.querySelectorAll('#runs button'), function (b, i) { b.classList.toggle('active', i === k); });
    buildPanels(run);
    if (!loaded[k]) loaded[k] = Promise.all(run.meshes.map(loadMesh));
    return loaded[k].then(function (meshes) {
      while (group.children.length) group.remove(group.children[0]);
      meshes.forEach(function (m) { group.add(m); });
      state.run = run; state.meshes = meshes;
      state.props = runProperties(run);
      state.prop = defaultProperty(run, state.props);
      fillSelect();
      var box = new THREE.Box3();
      meshes.forEach(function (m) { box.union(m.geometry.boundingBox); });
      if (!meshes.length) { document.getElementById('hover').textContent = 'this part of the run has no mesh'; }
      else {
        var c = box.getCenter(new THREE.Vector3()), size = box.getSize(new THREE.Vector3()).length();
        orbit.target.copy(c);
        orbit.radius = 1.25 * size / (2 * Math.tan(camera.fov * Math.PI / 360));
        orbit.theta = 0.5; orbit.phi = 1.25;
        home = { target: c.clone(), radius: orbit.radius, theta: orbit.theta, phi: orbit.phi };
        document.getElementById('hover').textContent = '';
      }
      setProperty(state.prop);
      render();
    });
  }
  var nav = document.getElementById('runs');
  data.runs.forEach(function (run, k) {
    var b = document.createElement('button');
    b.type = 'button';
    b.textContent = run.name + (run.meshes.length ? '' : ' (tables)');
    b.addEventListener('click', function () { showRun(k).catch(showError); });
    nav.appendChild(b);
  });
  document.getElementById('encoding').textContent = 'osteomap ' + data.version + ' · positions quantised to 16 bits per axis (error ≤ ' +
    fmt(data.position_error_mm) + ' mm), properties to 16 bits over their range' + (data.compressed ? ', deflated' : '') + '.';
  if (data.runs.length < 2) nav.hidden = true;

  // ---- self-test (#test) ------------------------------------------------------------------------------------------
  function readPixels() {
    render();
    var gl = renderer.getContext(), w = gl.drawingBufferWidth, h = gl.drawingBufferHeight, px = new Uint8Array(4 * w * h);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
    return { w: w, h: h, px: px };
  }
  function coloursOf() {
    var out = [];
    state.meshes.forEach(function (m) { out.push(Float32Array.from(m.geometry.attributes.color.array)); });
    return out;
  }
  function rectOf(el) {  // CSS pixels in the page (the screenshot's pixels at device pixel ratio 1)
    var r = el.getBoundingClientRect();
    return [Math.round(r.left + window.scrollX), Math.round(r.top + window.scrollY), Math.round(r.width), Math.round(r.height)];
  }
  function selftest() {
    var first = Math.max(0, data.runs.findIndex(function (r) { return r.meshes.length > 0; }));
    return showRun(first).then(function () {
      var before = readPixels(), cBefore = coloursOf(), propBefore = state.prop, nonBackground = 0;
      for (var i = 0; i < before.px.length; i += 4)
        if (before.px[i] < 245 || before.px[i + 1] < 245 || before.px[i + 2] < 245) ++nonBackground;
      var other = state.props.filter(function (p) { return p.name !== propBefore; })[0];
      var result = { run: state.run.folder, kind: state.run.kind, meshes: state.meshes.length,
        vertices: state.meshes.reduce(function (s, m) { return s + m.userData.info.vertices; }, 0),
        canvas: [before.w, before.h], nonbackground_pixels: nonBackground, property_before: propBefore,
        property_after: other ? other.name : null, properties: state.props.map(function (p) { return p.name; }),
        canvas_rect: rectOf(canvas), legend_rect: rectOf(document.getElementById('legend')),
        hover_centre: pick(canvas.clientWidth / 2, canvas.clientHeight / 2) };
      if (other) {
        setProperty(other.name);
        var after = readPixels(), cAfter = coloursOf(), changedPx = 0, changedV = 0, total = 0;
        for (var j = 0; j < after.px.length; j += 4)
          if (after.px[j] !== before.px[j] || after.px[j + 1] !== before.px[j + 1] || after.px[j + 2] !== before.px[j + 2]) ++changedPx;
        cAfter.forEach(function (a, m) {
          for (var k = 0; k < a.length; k += 3) {
            ++total;
            if (a[k] !== cBefore[m][k] || a[k + 1] !== cBefore[m][k + 1] || a[k + 2] !== cBefore[m][k + 2]) ++changedV;
          }
        });
        result.changed_pixels = changedPx;
        result.changed_vertex_colours = changedV;
        result.vertex_colours = total;
        setProperty(propBefore);
        render();
      }
      return result;
    });
  }
  function finish(result) {
    result.errors = errors;
    var pre = document.getElementById('selftest');
    pre.textContent = JSON.stringify(result);
    pre.setAttribute('data-done', '1');
  }
  if (testMode) selftest().then(finish, function (e) { showError(e && e.message || e); finish({}); });
  else if (data.runs.length) {
    // "#run=<sub-folder>" opens that section (e.g. report.html#run=spine), else the first with meshes.
    var wanted = /^#run=(.+)$/.exec(location.hash), start = -1;
    if (wanted) start = data.runs.findIndex(function (r) { return r.folder === decodeURIComponent(wanted[1]); });
    if (start < 0) start = Math.max(0, data.runs.findIndex(function (r) { return r.meshes.length > 0; }));
    showRun(start).catch(showError);
  }
})();

// trocar view's page (docs/view.md): draws the announced arm model at the latest joint state, the
// incision ring, the tool axis, the closest points arm-ring, |x_c| magnified, the tool-tip trace,
// a banner and three small plots. Live: frames from /events (Server-Sent Events); replay: the
// recording in window.TROCAR_DATA with a timeline. The page computes the forward kinematics
// itself (same equations as trocar::Kinematics), so a wrong model shows as a wrong arm.
'use strict';
(function () {
  const DATA = window.TROCAR_DATA;
  const $ = (id) => document.getElementById(id);
  const XC_GAIN = 20;        // |x_c| is drawn this many times longer than it is
  const TRACE_POINTS = 3000; // tool-tip trace length
  const PLOT_SPAN = 20;      // seconds shown by the live plots

  // ---- Kinematics (trocar::Kinematics::forward and ::capsules) ---------------------------------
  const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const mul = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const lin = (ca, a, cb, b) => [ca * a[0] + cb * b[0], ca * a[1] + cb * b[1], ca * a[2] + cb * b[2]];

  // Frames of joint angles q: [{x, y, z, p}] for the base, joints 1..n and the tool tip, and the
  // corner of each link's axis.
  function forward(arm, q) {
    const B = arm.base;
    let x = [B[0], B[4], B[8]], y = [B[1], B[5], B[9]], z = [B[2], B[6], B[10]], p = [B[3], B[7], B[11]];
    const frames = [{ x, y, z, p }], corners = [null];
    const standard = arm.convention !== 'modified';
    arm.joints.forEach((j, i) => {
      const th = q[i] + j.theta_offset, ct = Math.cos(th), st = Math.sin(th);
      const ca = Math.cos(j.alpha), sa = Math.sin(j.alpha);
      if (standard) {
        const corner = add(p, mul(z, j.d));
        const xr = lin(ct, x, st, y), yr = lin(-st, x, ct, y);
        const yn = lin(ca, yr, sa, z), zn = lin(-sa, yr, ca, z);
        corners.push(corner);
        p = add(corner, mul(xr, j.a)); x = xr; y = yn; z = zn;
      } else {
        const corner = add(p, mul(x, j.a));
        const yr = lin(ca, y, sa, z), zr = lin(-sa, y, ca, z);
        const xn = lin(ct, x, st, yr), yn = lin(-st, x, ct, yr);
        corners.push(corner);
        p = add(corner, mul(zr, j.d)); x = xn; y = yn; z = zr;
      }
      frames.push({ x, y, z, p });
    });
    frames.push({ x, y, z, p: add(p, mul(z, arm.tool_length)) });
    return { frames, corners };
  }

  function capsules(arm, fk) {
    const out = [], n = arm.joints.length, f = fk.frames;
    const push = (a, b, r, link) => { if (dot(sub(b, a), sub(b, a)) > 1e-24) out.push({ a, b, r, link }); };
    for (let i = 1; i <= n; ++i) {
      const r = arm.joints[i - 1].link_radius;
      push(f[i - 1].p, fk.corners[i], r, i);
      push(fk.corners[i], f[i].p, r, i);
    }
    push(f[n].p, f[n + 1].p, arm.tool_radius, n + 1);
    return out;
  }

  // ---- Scene ------------------------------------------------------------------------------------
  const host = $('scene');
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setClearColor(0x1e2228);
  host.insertBefore(renderer.domElement, host.firstChild);
  const scene = new THREE.Scene();
  const camera = new THREE.PerspectiveCamera(40, 1, 0.002, 50);
  camera.up.set(0, 0, 1);
  scene.add(new THREE.HemisphereLight(0xdde6f0, 0x303030, 0.9));
  const sun = new THREE.DirectionalLight(0xffffff, 0.7);
  sun.position.set(1, -1.5, 2);
  scene.add(sun);
  const grid = new THREE.GridHelper(1.0, 20, 0x4c566a, 0x343a46);
  grid.rotation.x = Math.PI / 2;  // z up, as the arm's base frame
  scene.add(grid);
  scene.add(new THREE.AxesHelper(0.08));

  const V = (a) => new THREE.Vector3(a[0], a[1], a[2]);
  const mat = (color, opacity) => new THREE.MeshStandardMaterial({ color, roughness: 0.55, metalness: 0.1,
    transparent: opacity < 1, opacity: opacity === undefined ? 1 : opacity });
  const linkMat = mat(0x88c0d0, 1), toolMat = mat(0xd08770, 1), ringMat = mat(0xb48ead, 0.85);
  const UP = new THREE.Vector3(0, 1, 0);
  const unitCyl = new THREE.CylinderGeometry(1, 1, 1, 24, 1, true);
  const unitSphere = new THREE.SphereGeometry(1, 24, 16);

  function capsuleMesh(material) {
    const g = new THREE.Group();
    g.add(new THREE.Mesh(unitCyl, material), new THREE.Mesh(unitSphere, material), new THREE.Mesh(unitSphere, material));
    scene.add(g);
    return g;
  }
  function placeCapsule(g, c) {
    const [cyl, s0, s1] = g.children, a = V(c.a), b = V(c.b), d = b.clone().sub(a), len = d.length();
    const r = Math.max(c.r, 0.0005);
    cyl.position.copy(a).addScaledVector(d, 0.5);
    cyl.scale.set(r, len, r);
    cyl.quaternion.setFromUnitVectors(UP, d.normalize());
    s0.position.copy(a); s0.scale.setScalar(r);
    s1.position.copy(b); s1.scale.setScalar(r);
    g.visible = true;
  }

  function lineObject(color, points, dashed) {
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(points * 3), 3));
    geometry.setDrawRange(0, 0);
    const material = dashed ? new THREE.LineDashedMaterial({ color, dashSize: 0.01, gapSize: 0.006 })
      : new THREE.LineBasicMaterial({ color });
    const line = new THREE.Line(geometry, material);
    line.frustumCulled = false;
    scene.add(line);
    return line;
  }
  function setLine(line, pts) {
    const a = line.geometry.attributes.position;
    pts.forEach((p, i) => a.setXYZ(i, p[0], p[1], p[2]));
    a.needsUpdate = true;
    line.geometry.setDrawRange(0, pts.length);
    if (line.material.isLineDashedMaterial) line.computeLineDistances();
    line.visible = pts.length > 1;
  }
  function marker(color, radius) {
    const m = new THREE.Mesh(unitSphere, new THREE.MeshBasicMaterial({ color }));
    m.scale.setScalar(radius);
    m.visible = false;
    scene.add(m);
    return m;
  }

  const axisLine = lineObject(0xebcb8b, 2, true);
  const closestLine = lineObject(0xbf616a, 2, false);
  const xcLine = lineObject(0xa3be8c, 2, false);
  const trace = lineObject(0xd08770, TRACE_POINTS, false);
  const incisionMark = marker(0xebcb8b, 0.003);
  const armPointMark = marker(0xbf616a, 0.0025), ringPointMark = marker(0xbf616a, 0.0025);
  let ringMesh = null, ringKey = '';
  let arm = null, armMeshes = [];
  const tracePts = [];

  // ---- Labels (DOM, projected) ------------------------------------------------------------------
  const labels = {};
  function label(name, text, at) {
    let el = labels[name];
    if (!el) { el = labels[name] = document.createElement('div'); el.className = 'label'; $('labels').appendChild(el); }
    el.textContent = text;
    el.anchor = at;
  }
  function placeLabels() {
    const w = renderer.domElement.clientWidth, h = renderer.domElement.clientHeight;
    Object.values(labels).forEach((el) => {
      const v = el.anchor ? V(el.anchor).project(camera) : null;
      if (!v || v.z > 1) { el.style.display = 'none'; return; }
      el.style.display = 'block';
      el.style.left = ((v.x + 1) / 2 * w) + 'px';
      el.style.top = ((1 - v.y) / 2 * h) + 'px';
    });
  }

  // ---- Orbit, pan, zoom -------------------------------------------------------------------------
  const orbit = { target: new THREE.Vector3(0, 0, 0.1), dist: 0.8, az: -0.9, el: 0.45 };
  function placeCamera() {
    const ce = Math.cos(orbit.el);
    camera.position.set(orbit.target.x + orbit.dist * ce * Math.cos(orbit.az),
      orbit.target.y + orbit.dist * ce * Math.sin(orbit.az), orbit.target.z + orbit.dist * Math.sin(orbit.el));
    camera.lookAt(orbit.target);
    dirty = true;
  }
  let drag = null;
  renderer.domElement.addEventListener('contextmenu', (e) => e.preventDefault());
  renderer.domElement.addEventListener('pointerdown', (e) => {
    drag = { x: e.clientX, y: e.clientY, pan: e.button === 2 || e.shiftKey };
    renderer.domElement.setPointerCapture(e.pointerId);
  });
  renderer.domElement.addEventListener('pointerup', () => { drag = null; });
  renderer.domElement.addEventListener('pointermove', (e) => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      const s = orbit.dist * 0.0015;
      const right = new THREE.Vector3().setFromMatrixColumn(camera.matrixWorld, 0);
      const up = new THREE.Vector3().setFromMatrixColumn(camera.matrixWorld, 1);
      orbit.target.addScaledVector(right, -dx * s).addScaledVector(up, dy * s);
    } else {
      orbit.az -= dx * 0.008;
      orbit.el = Math.max(-1.5, Math.min(1.5, orbit.el + dy * 0.008));
    }
    placeCamera();
  });
  renderer.domElement.addEventListener('wheel', (e) => {
    e.preventDefault();
    orbit.dist = Math.max(0.02, Math.min(20, orbit.dist * Math.exp(e.deltaY * 0.001)));
    placeCamera();
  }, { passive: false });
  renderer.domElement.addEventListener('dblclick', () => fit());

  function fit() {
    if (!arm) return;
    let reach = arm.tool_length;
    arm.joints.forEach((j) => { reach += Math.abs(j.a) + Math.abs(j.d); });
    reach = Math.max(reach, 0.05);
    const base = [arm.base[3], arm.base[7], arm.base[11]];
    const c = state.ring ? state.ring.centre : add(base, [0, 0, reach * 0.4]);
    orbit.target.set((base[0] + c[0]) / 2, (base[1] + c[1]) / 2, (base[2] + c[2]) / 2);
    orbit.dist = reach * 1.8;
    placeCamera();
  }

  function resize() {
    const w = host.clientWidth, h = host.clientHeight;
    renderer.setSize(w, h);
    camera.aspect = w / Math.max(h, 1);
    camera.updateProjectionMatrix();
    dirty = true;
  }
  window.addEventListener('resize', resize);

  // ---- Plots ------------------------------------------------------------------------------------
  function makePlot(id, color, unitScale, fixedMin) {
    return { canvas: $(id), color, k: unitScale, fixedMin, t: [], v: [] };
  }
  const plots = { xc: makePlot('plot_xc', '#a3be8c', 1000, 0), clear: makePlot('plot_clear', '#bf616a', 1000, null),
    force: makePlot('plot_force', '#d08770', 1, 0) };
  function drawPlot(p, t0, t1, cursor) {
    const c = p.canvas, g = c.getContext('2d'), W = c.width, H = c.height, pad = 34;
    g.clearRect(0, 0, W, H);
    let lo = Infinity, hi = -Infinity;
    for (let i = 0; i < p.t.length; ++i) {
      if (p.t[i] < t0 || p.t[i] > t1) continue;
      lo = Math.min(lo, p.v[i] * p.k); hi = Math.max(hi, p.v[i] * p.k);
    }
    if (!isFinite(lo)) { lo = 0; hi = 1; }
    if (p.fixedMin !== null) lo = Math.min(lo, p.fixedMin);
    if (hi - lo < 1e-9) hi = lo + 1;
    g.strokeStyle = '#3b4252'; g.fillStyle = '#8a93a6'; g.font = '20px monospace';
    g.beginPath(); g.moveTo(pad, 4); g.lineTo(pad, H - 4); g.lineTo(W, H - 4); g.stroke();
    g.fillText(hi.toPrecision(3), 2, 22); g.fillText(lo.toPrecision(3), 2, H - 8);
    const X = (t) => pad + (t - t0) / Math.max(t1 - t0, 1e-9) * (W - pad - 4);
    const Y = (v) => H - 6 - (v * p.k - lo) / (hi - lo) * (H - 12);
    g.strokeStyle = p.color; g.lineWidth = 2; g.beginPath();
    let started = false;
    for (let i = 0; i < p.t.length; ++i) {
      if (p.t[i] < t0 || p.t[i] > t1) continue;
      if (started) g.lineTo(X(p.t[i]), Y(p.v[i])); else { g.moveTo(X(p.t[i]), Y(p.v[i])); started = true; }
    }
    g.stroke();
    if (cursor !== undefined) { g.strokeStyle = '#eceff4'; g.lineWidth = 1; g.beginPath(); g.moveTo(X(cursor), 4); g.lineTo(X(cursor), H - 4); g.stroke(); }
  }
  function pushPlot(p, t, v) {
    if (v === null || v === undefined || !isFinite(v)) return;
    p.t.push(t); p.v.push(v);
    if (!DATA) while (p.t.length > 4000 || (p.t.length && p.t[0] < t - PLOT_SPAN * 1.5)) { p.t.shift(); p.v.shift(); }
  }

  // ---- State → scene ----------------------------------------------------------------------------
  const state = { ring: null };
  const view = window.trocarView = { mode: DATA ? 'replay' : 'live', updates: 0, models: 0, tip: null, q: null,
    js_seq: null, js_utime: null, arrivals: [], delays_ms: [], step: null, t: 0, rendered: 0 };
  let dirty = true;

  function setModel(m) {
    arm = m.arm;
    armMeshes.forEach((g) => scene.remove(g));
    armMeshes = [];
    tracePts.length = 0;
    view.models += 1;
    $('arm').textContent = arm ? arm.name + ' (' + arm.joints.length + ' joints)' : 'no model announced yet';
    fit();
  }

  function fmtmm(m) { return (m * 1000).toFixed(2) + ' mm'; }

  function applyUpdate(u, replayTime) {
    view.updates += 1;
    const t = replayTime === undefined ? u.t : replayTime;
    view.t = t;
    if (u.ring) {
      const r = u.ring, key = r.radius + '/' + r.tube_radius;
      if (key !== ringKey) {
        if (ringMesh) scene.remove(ringMesh);
        ringMesh = new THREE.Mesh(new THREE.TorusGeometry(r.radius, Math.max(r.tube_radius, 0.0005), 24, 120), ringMat);
        ringMesh.matrixAutoUpdate = false;
        scene.add(ringMesh);
        ringKey = key;
        const first = !state.ring;
        state.ring = r;
        if (first) fit();
      }
      state.ring = r;
      const R = r.rotation, c = r.centre;  // columns n_c, s_c, a_c: the torus's x, y and axis z
      ringMesh.matrix.set(R[0], R[1], R[2], c[0], R[3], R[4], R[5], c[1], R[6], R[7], R[8], c[2], 0, 0, 0, 1);
    }
    let tip = null, nt = null;
    if (arm && u.js && u.js.q.length === arm.joints.length) {
      const fk = forward(arm, u.js.q);
      const caps = capsules(arm, fk);
      while (armMeshes.length < caps.length) armMeshes.push(capsuleMesh(linkMat));
      caps.forEach((c, i) => {
        armMeshes[i].children.forEach((m) => { m.material = c.link === arm.joints.length + 1 ? toolMat : linkMat; });
        placeCapsule(armMeshes[i], c);
      });
      for (let i = caps.length; i < armMeshes.length; ++i) armMeshes[i].visible = false;
      const last = fk.frames[fk.frames.length - 1];
      tip = last.p; nt = last.z;
      view.tip = tip; view.q = u.js.q.slice(); view.js_seq = u.js.seq; view.js_utime = u.js.utime;
      if (!DATA) {
        tracePts.push(tip);
        if (tracePts.length > TRACE_POINTS) tracePts.shift();
      }
      $('readout').textContent = 'tool tip (page FK) [m]\n x ' + tip[0].toFixed(9) + '\n y ' + tip[1].toFixed(9) +
        '\n z ' + tip[2].toFixed(9) + '\njoint state seq ' + u.js.seq;
    }
    if (DATA && u._trace) setLine(trace, u._trace); else setLine(trace, tracePts);
    // The incision point, the tool axis through it and |x_c| drawn XC_GAIN times longer.
    const pc = u.rcm ? u.rcm.incision : (state.ring ? state.ring.centre : null);
    if (pc) { incisionMark.position.copy(V(pc)); incisionMark.visible = true; }
    if (tip && nt) {
      setLine(axisLine, [add(tip, mul(nt, -0.25)), add(tip, mul(nt, 0.08))]);
      if (pc) {
        const foot = add(tip, mul(nt, dot(sub(pc, tip), nt))), v = sub(foot, pc);
        const norm = Math.sqrt(dot(v, v));
        setLine(xcLine, [pc, add(pc, mul(v, XC_GAIN))]);
        label('xc', '‖x_c‖ ' + fmtmm(u.rcm ? u.rcm.x_c_norm : norm) + ' (×' + XC_GAIN + ')', add(pc, mul(v, XC_GAIN)));
      }
    }
    if (u.clearance) {
      const a = u.clearance.arm_point, b = u.clearance.ring_point;
      setLine(closestLine, [a, b]);
      armPointMark.position.copy(V(a)); armPointMark.visible = true;
      ringPointMark.position.copy(V(b)); ringPointMark.visible = true;
      label('clear', 'clearance ' + fmtmm(u.clearance.min) + ' (link ' + (u.clearance.link + 1) + ')', mul(add(a, b), 0.5));
    }
    // Banner
    if (u.rcm) $('mode').textContent = u.rcm.mode + (u.rcm.stop_latched ? ' (stop latched)' : '');
    if (u.safety) {
      const s = u.safety;
      $('safety').textContent = s.state + (s.latched ? ' latched' : '');
      $('safety').className = s.state === 'OK' ? 'ok' : s.state === 'WARN' ? 'warn' : 'stop';
      $('reason').textContent = s.reason ? '— ' + s.reason + (s.source ? ' (' + s.source + ')' : '') : '';
    }
    if (u.step) {
      const s = u.step;
      view.step = { index: s.index, kind: s.kind, state: s.state };
      $('step').textContent = (s.index + 1) + '/' + s.num + ' ' + s.kind + ' ' + s.state + (s.scenario ? ' · ' + s.scenario : '');
    }
    if (!DATA) {
      if (u.rcm) pushPlot(plots.xc, t, u.rcm.x_c_norm);
      if (u.clearance) pushPlot(plots.clear, t, u.clearance.min);
      if (u.wall) pushPlot(plots.force, t, u.wall.force);
    }
    $('force_title').textContent = 'wall force on the tool [N]' + (u.wall ? (u.wall.in_contact ? ' · in contact' : ' · out of the wall') : ' · no data');
    dirty = true;
  }

  function render() {
    if (dirty) {
      if (DATA) {
        const t0 = 0, t1 = DATA.duration;
        Object.values(plots).forEach((p) => drawPlot(p, t0, t1, replay.t));
      } else {
        const t1 = view.t, t0 = Math.max(0, t1 - PLOT_SPAN);
        Object.values(plots).forEach((p) => drawPlot(p, t0, t1));
      }
      renderer.render(scene, camera);
      placeLabels();
      view.rendered += 1;
      dirty = false;
    }
    requestAnimationFrame(render);
  }

  // ---- Live: Server-Sent Events -----------------------------------------------------------------
  function live() {
    const es = new EventSource('/events');
    es.addEventListener('open', () => { $('conn').textContent = 'live'; $('conn').className = 'ok'; });
    es.addEventListener('error', () => { $('conn').textContent = 'reconnecting…'; $('conn').className = 'warn'; });
    es.addEventListener('model', (e) => setModel(JSON.parse(e.data)));
    es.addEventListener('update', (e) => {
      const now = performance.now(), u = JSON.parse(e.data);
      view.arrivals.push(now);
      if (u.js && u.js.seq !== view.js_seq) view.delays_ms.push(Date.now() - u.js.utime / 1000);
      if (view.arrivals.length > 20000) { view.arrivals.shift(); }
      if (view.delays_ms.length > 20000) { view.delays_ms.shift(); }
      applyUpdate(u);
    });
  }

  // ---- Replay: the recording in TROCAR_DATA -----------------------------------------------------
  const replay = { t: 0, playing: false, speed: 1, wall: 0, index: -1 };
  function frameAt(t) {
    const f = DATA.frames;
    let lo = 0, hi = f.length - 1;
    if (!f.length || t < f[0].t) return -1;
    while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (f[mid].t <= t) lo = mid; else hi = mid - 1; }
    return lo;
  }
  function seek(t) {
    replay.t = Math.max(0, Math.min(DATA.duration, t));
    const i = frameAt(replay.t);
    if (i >= 0 && i !== replay.index) {
      const u = Object.assign({}, DATA.frames[i]);
      u._trace = DATA.trace.slice(0, Math.min(DATA.trace.length, i + 1));
      applyUpdate(u, replay.t);
    }
    replay.index = i;
    view.t = replay.t;
    $('scrub').value = String(Math.round(replay.t / Math.max(DATA.duration, 1e-9) * 1000));
    $('clock').textContent = replay.t.toFixed(2) + ' / ' + DATA.duration.toFixed(2) + ' s';
    dirty = true;
    return view.step;
  }
  function setupReplay() {
    $('timeline').classList.add('on');
    resize();  // the timeline takes its row from the scene
    $('conn').textContent = 'replay · ' + (DATA.source || 'recording');
    $('conn').className = 'ok';
    setModel(DATA.model);
    // The trace and the plots come from every frame, once.
    DATA.trace = [];
    DATA.frames.forEach((u) => {
      if (arm && u.js && u.js.q.length === arm.joints.length) {
        const fk = forward(arm, u.js.q);
        DATA.trace.push(fk.frames[fk.frames.length - 1].p);
      } else DATA.trace.push(DATA.trace.length ? DATA.trace[DATA.trace.length - 1] : [0, 0, 0]);
      if (u.rcm) pushPlot(plots.xc, u.t, u.rcm.x_c_norm);
      if (u.clearance) pushPlot(plots.clear, u.t, u.clearance.min);
      if (u.wall) pushPlot(plots.force, u.t, u.wall.force);
    });
    const marks = $('marks');
    marks.width = marks.clientWidth || 800; marks.height = 10;
    const g = marks.getContext('2d');
    g.fillStyle = '#ebcb8b';
    DATA.steps.forEach((s) => { g.fillRect(Math.round(s.t / Math.max(DATA.duration, 1e-9) * (marks.width - 1)), 0, 2, 10); });
    marks.title = DATA.steps.map((s) => s.t.toFixed(1) + ' s: ' + (s.index + 1) + ' ' + s.kind).join('\n');
    $('play').addEventListener('click', () => {
      replay.playing = !replay.playing;
      if (replay.playing && replay.t >= DATA.duration) seek(0);
      $('play').textContent = replay.playing ? '❚❚' : '▶';
      replay.wall = performance.now();
    });
    $('speed').addEventListener('change', (e) => { replay.speed = Number(e.target.value); });
    $('scrub').addEventListener('input', (e) => { seek(Number(e.target.value) / 1000 * DATA.duration); });
    const tick = () => {
      if (replay.playing) {
        const now = performance.now();
        seek(replay.t + (now - replay.wall) / 1000 * replay.speed);
        replay.wall = now;
        if (replay.t >= DATA.duration) { replay.playing = false; $('play').textContent = '▶'; }
      }
      requestAnimationFrame(tick);
    };
    view.seek = seek;
    view.duration = DATA.duration;
    view.steps = DATA.steps;
    seek(0);
    requestAnimationFrame(tick);
  }

  resize();
  placeCamera();
  if (DATA) setupReplay(); else live();
  requestAnimationFrame(render);
})();

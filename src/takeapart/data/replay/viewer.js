/* takeapart replay viewer.
 *
 * Replays a recording ("takeapart.recording/1", see takeapart/recording.py) that the
 * page carries inline, as JSON in the script element with id "recording". Needs three.js r147
 * (global THREE) and its non-module OrbitControls (THREE.OrbitControls), both inlined before
 * this script. Plain ES2017, no modules, no network.
 *
 * Test hooks: window.replay = {ready, frame, t, playing, nFrames, webgl, speed, events (the
 * event list's rows), nMarkers, nVoxels, play(), pause(), seek(t), setSpeed(x), render()}.
 * ready turns true after the first render (or, without WebGL, once the controls are up).
 * Exceptions are not caught: they reach the console, and the page shows them too.
 */
(function () {
  'use strict';

  const MARK_WINDOW_S = 0.4; // near-collision markers shown within this of the current time
  const COLLAPSE_S = 0.5; // a robot's near_collision events this close collapse into one row
  const SPEEDS = [0.5, 1, 2, 5, 10];
  const CAMERA_POS = [-1.1, -2.85, 2.2];
  const EVENTS_PANEL_PX = 370; // the event list's width and margin, right of the 3-D view
  const CAMERA_TARGET = [0.0, 0.0, 0.25];
  const STATIC_GREY = 0x8f959c;
  const MAP_COLOR = 0x2aa39a;
  const MARK_COLOR = 0xe01010;

  // -- errors: shown in the page as well, never swallowed --------------------------------------
  window.addEventListener('error', function (ev) {
    showBanner('error', 'Error: ' + (ev.message || ev.error || 'unknown'));
  });

  function el(tag, cls, text) {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    return e;
  }

  function showBanner(kind, text) {
    const b = el('div', 'banner ' + kind, text);
    document.body.appendChild(b);
    return b;
  }

  // -- the recording ------------------------------------------------------------------------------
  const rec = JSON.parse(document.getElementById('recording').textContent);
  const meta = rec.meta || {};
  const N = (rec.t || []).length;
  const T = N ? rec.t : [0];
  const tFirst = T[0];
  const tLast = T[T.length - 1];
  const robots = rec.robots || [];
  const statics = rec.static || [];
  const parts = rec.parts || [];
  const obstacles = rec.obstacles || [];
  const maps = (rec.maps || []).slice().sort(function (a, b) { return a.t - b.t; });
  const paths = rec.paths || [];
  const tasks = (rec.tasks || []).slice().sort(function (a, b) { return a.t - b.t; });
  const events = (rec.events || []).slice().sort(function (a, b) { return a.t - b.t; });
  const nearEvents = events.filter(function (e) {
    return (e.kind === 'near_collision' || e.kind === 'stop') && e.pairs && e.pairs.length;
  });
  const robotColor = {};
  robots.forEach(function (r) { robotColor[r.name] = rgb(r.color); });

  function rgb(c) {
    if (!c || c.length < 3) return new THREE.Color(0x888888);
    return new THREE.Color(c[0], c[1], c[2]);
  }

  function colorOf(robot) {
    return robotColor[robot] ? robotColor[robot].clone() : new THREE.Color(0x666666);
  }

  /** Largest i with arr[i] <= t (by key), -1 when none. */
  function lastAtOrBefore(arr, t, key) {
    let lo = 0;
    let hi = arr.length - 1;
    let ans = -1;
    while (lo <= hi) {
      const mid = (lo + hi) >> 1;
      const v = key ? arr[mid][key] : arr[mid];
      if (v <= t + 1e-9) { ans = mid; lo = mid + 1; } else { hi = mid - 1; }
    }
    return ans;
  }

  /** The frame at or before t and the fraction of the way to the next. */
  function frameAt(t) {
    const i = Math.max(0, lastAtOrBefore(T, t));
    if (i >= T.length - 1) return { i: T.length - 1, a: 0 };
    const span = T[i + 1] - T[i];
    return { i: i, a: span > 0 ? Math.min(1, Math.max(0, (t - T[i]) / span)) : 0 };
  }

  // -- the event list rows: runs of one robot's near_collision events collapse -------------------
  function minD(e) {
    let d = Infinity;
    (e.pairs || []).forEach(function (p) { if (typeof p.d === 'number') d = Math.min(d, p.d); });
    if (d === Infinity) {
      const m = /d=([0-9.]+)/.exec(e.detail || '');
      if (m) d = parseFloat(m[1]);
    }
    return d;
  }

  function buildRows() {
    const rows = [];
    const openRun = {};
    events.forEach(function (e) {
      if (e.kind === 'near_collision') {
        const run = openRun[e.robot];
        if (run && e.t - run.t_end <= COLLAPSE_S + 1e-9) {
          run.count += 1;
          run.t_end = e.t;
          run.d_min = Math.min(run.d_min, minD(e));
          return;
        }
        const row = { t: e.t, t_end: e.t, robot: e.robot, kind: e.kind, detail: e.detail || '',
          count: 1, d_min: minD(e) };
        openRun[e.robot] = row;
        rows.push(row);
        return;
      }
      rows.push({ t: e.t, t_end: e.t, robot: e.robot, kind: e.kind, detail: e.detail || '',
        count: 1 });
    });
    rows.forEach(function (r) {
      if (r.kind === 'near_collision' && r.count > 1) {
        const d = isFinite(r.d_min) ? 'min d=' + r.d_min.toFixed(3) + ' m, ' : '';
        r.detail = d + r.count + ' events to ' + r.t_end.toFixed(2) + ' s';
      }
      if (r.d_min !== undefined && !isFinite(r.d_min)) r.d_min = null;
    });
    return rows;
  }

  // -- the hooks ---------------------------------------------------------------------------------
  let dirty = true; // the scene changed since the last render
  let lastTs = null; // the last animation frame's timestamp while playing
  const replay = {
    ready: false,
    frame: 0,
    t: tFirst,
    playing: false,
    nFrames: N,
    webgl: false,
    speed: 1,
    nMarkers: 0, // near-collision points shown now
    nVoxels: 0, // occupied voxels of the map shown now
    showMap: true,
    showPaths: true,
    events: buildRows(),
    play: play,
    pause: pause,
    seek: seek,
    setSpeed: setSpeed,
    render: render,
  };
  window.replay = replay;

  // -- WebGL or a message --------------------------------------------------------------------------
  const container = el('div', '');
  container.id = 'view';
  document.body.appendChild(container);
  const canvas = document.createElement('canvas');
  container.appendChild(canvas);
  const ctxAttrs = { antialias: true, alpha: false, preserveDrawingBuffer: true };
  const gl = canvas.getContext('webgl2', ctxAttrs) || canvas.getContext('webgl', ctxAttrs);
  let renderer = null;
  if (gl) {
    renderer = new THREE.WebGLRenderer({ canvas: canvas, context: gl, antialias: true });
    replay.webgl = true;
  } else {
    const msg = 'WebGL is not available in this browser: the 3-D view is off; the timeline and ' +
      'event list still work. Try another browser or enable hardware acceleration.';
    console.warn('takeapart replay: ' + msg);
    showBanner('warn', msg);
    canvas.style.display = 'none';
  }

  // -- the scene ---------------------------------------------------------------------------------
  (THREE.Object3D.DEFAULT_UP || THREE.Object3D.DefaultUp).set(0, 0, 1); // DefaultUp up to r149
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xeef1f5);
  const camera = new THREE.PerspectiveCamera(40, window.innerWidth / window.innerHeight, 0.01, 100);
  camera.up.set(0, 0, 1);
  camera.position.set(CAMERA_POS[0], CAMERA_POS[1], CAMERA_POS[2]);
  camera.lookAt(CAMERA_TARGET[0], CAMERA_TARGET[1], CAMERA_TARGET[2]);

  const hemi = new THREE.HemisphereLight(0xffffff, 0x707070, 0.75);
  hemi.position.set(0, 0, 1);
  scene.add(hemi);
  const sun = new THREE.DirectionalLight(0xffffff, 0.7);
  sun.position.set(1.5, -2.5, 4.0);
  scene.add(sun);
  const fill = new THREE.DirectionalLight(0xffffff, 0.25);
  fill.position.set(-2.0, 2.0, 1.5);
  scene.add(fill);

  function boxAt(size, color, opts) {
    const geo = new THREE.BoxGeometry(size[0], size[1], size[2]);
    const mat = new THREE.MeshStandardMaterial(Object.assign(
      { color: color, roughness: 0.7, metalness: 0.05 }, opts || {}));
    return new THREE.Mesh(geo, mat);
  }

  function setPose7(obj, p) {
    obj.position.set(p[0], p[1], p[2]);
    obj.quaternion.set(p[3], p[4], p[5], p[6]).normalize();
  }

  const _qa = new THREE.Quaternion();
  const _qb = new THREE.Quaternion();
  function lerpPose7(obj, p, q, a) {
    if (!q || a <= 0 || p === q) { setPose7(obj, p); return; }
    obj.position.set(p[0] + (q[0] - p[0]) * a, p[1] + (q[1] - p[1]) * a, p[2] + (q[2] - p[2]) * a);
    _qa.set(p[3], p[4], p[5], p[6]).normalize();
    _qb.set(q[3], q[4], q[5], q[6]).normalize();
    obj.quaternion.slerpQuaternions(_qa, _qb, a);
  }

  function seqPose(obj, seq, f) {
    if (!seq || !seq.length) return;
    const n = seq.length;
    lerpPose7(obj, seq[Math.min(f.i, n - 1)], seq[Math.min(f.i + 1, n - 1)], f.a);
  }

  // ground: a grid on the floor's top (or under everything static)
  let groundZ = 0;
  const floor = statics.find(function (s) { return /floor|ground/i.test(s.name || ''); });
  if (floor) {
    groundZ = floor.pose[2] + floor.size[2] / 2;
  } else if (statics.length) {
    groundZ = Math.min.apply(null, statics.map(function (s) { return s.pose[2] - s.size[2] / 2; }));
  }
  const grid = new THREE.GridHelper(4, 40, 0x9aa3ad, 0xc9cfd6);
  grid.rotation.x = Math.PI / 2; // GridHelper lies in x-z; our ground is x-y
  grid.position.z = groundZ + 0.001;
  scene.add(grid);
  if (!floor) {
    const ground = new THREE.Mesh(new THREE.PlaneGeometry(4, 4),
      new THREE.MeshStandardMaterial({ color: 0xdde2e8, roughness: 1 }));
    ground.position.z = groundZ;
    scene.add(ground);
  }

  // static boxes: semi-transparent grey with their edges
  statics.forEach(function (s) {
    const isFloor = s === floor;
    const m = boxAt(s.size, isFloor ? 0xd6dbe1 : STATIC_GREY, {
      transparent: true, opacity: isFloor ? 0.6 : 0.4, depthWrite: false });
    setPose7(m, s.pose);
    m.name = s.name;
    m.renderOrder = isFloor ? -1 : 1;
    if (!isFloor) {
      const edges = new THREE.LineSegments(new THREE.EdgesGeometry(m.geometry),
        new THREE.LineBasicMaterial({ color: 0x59606a, transparent: true, opacity: 0.6 }));
      m.add(edges);
    }
    scene.add(m);
  });

  // robots: a group per link, capsules in the link's frame
  const Y = new THREE.Vector3(0, 1, 0);
  const robotViews = robots.map(function (r) {
    const col = rgb(r.color);
    const mat = new THREE.MeshStandardMaterial({ color: col, roughness: 0.45, metalness: 0.1 });
    const nLinks = (r.links || []).length || (r.poses && r.poses[0] ? r.poses[0].length : 0);
    const groups = [];
    for (let k = 0; k < nLinks; k++) {
      const g = new THREE.Group();
      g.name = r.name + '/' + ((r.links || [])[k] || k);
      scene.add(g);
      groups.push(g);
    }
    (r.shapes || []).forEach(function (s) {
      const g = groups[s.link];
      if (!g) return;
      const a = new THREE.Vector3().fromArray(s.a);
      const b = new THREE.Vector3().fromArray(s.b);
      const axis = new THREE.Vector3().subVectors(b, a);
      const len = axis.length();
      const mesh = new THREE.Mesh(new THREE.CapsuleGeometry(s.r, len, 6, 16), mat);
      mesh.position.addVectors(a, b).multiplyScalar(0.5);
      if (len > 1e-9) mesh.quaternion.setFromUnitVectors(Y, axis.divideScalar(len));
      g.add(mesh);
    });
    const tcp = new THREE.Mesh(new THREE.SphereGeometry(0.012, 12, 8),
      new THREE.MeshBasicMaterial({ color: col.clone().multiplyScalar(0.6) }));
    scene.add(tcp);
    return { rec: r, groups: groups, tcp: tcp };
  });

  const partViews = parts.map(function (p) {
    const m = boxAt(p.size, rgb(p.color), { roughness: 0.55,
      transparent: p.color && p.color[3] < 1, opacity: p.color ? p.color[3] : 1 });
    m.name = p.id;
    scene.add(m);
    return { rec: p, mesh: m };
  });

  const obstacleViews = obstacles.map(function (o) {
    const c = rgb(o.color);
    const m = boxAt(o.size, c, { emissive: c.clone().multiplyScalar(0.25), roughness: 0.5 });
    m.name = o.name;
    scene.add(m);
    return { rec: o, mesh: m };
  });

  // the occupancy map: one instanced cube per occupied voxel
  const voxel = meta.voxel_m || 0.03;
  const mapCapacity = Math.max(1, Math.max.apply(null, [0].concat(maps.map(function (m) {
    return (m.centers || []).length;
  }))));
  const mapMesh = new THREE.InstancedMesh(new THREE.BoxGeometry(voxel, voxel, voxel),
    new THREE.MeshStandardMaterial({ color: MAP_COLOR, transparent: true, opacity: 0.45,
      roughness: 0.9, depthWrite: false }), mapCapacity);
  mapMesh.count = 0;
  mapMesh.frustumCulled = false;
  mapMesh.renderOrder = 2;
  scene.add(mapMesh);
  let shownMap = -2;
  const _m4 = new THREE.Matrix4();
  function updateMap(t) {
    const k = lastAtOrBefore(maps, t, 't');
    mapMesh.visible = replay.showMap && k >= 0;
    if (k === shownMap) return;
    shownMap = k;
    const centers = k >= 0 ? (maps[k].centers || []) : [];
    for (let j = 0; j < centers.length; j++) {
      _m4.makeTranslation(centers[j][0], centers[j][1], centers[j][2]);
      mapMesh.setMatrixAt(j, _m4);
    }
    mapMesh.count = centers.length;
    replay.nVoxels = centers.length;
    mapMesh.instanceMatrix.needsUpdate = true;
  }

  // TCP paths: planned (dashed, lighter; the plan in force) and executed (solid, up to now)
  function lineOf(points, material) {
    const arr = new Float32Array(points.length * 3);
    points.forEach(function (p, j) { arr[3 * j] = p[0]; arr[3 * j + 1] = p[1]; arr[3 * j + 2] = p[2]; });
    const geo = new THREE.BufferGeometry();
    geo.setAttribute('position', new THREE.BufferAttribute(arr, 3));
    const line = new THREE.Line(geo, material);
    line.frustumCulled = false;
    return line;
  }

  const pathViews = paths.map(function (p) {
    const col = colorOf(p.robot);
    const tEnd = (p.t_end === null || p.t_end === undefined) ? tLast : p.t_end;
    const planMat = new THREE.LineDashedMaterial({ color: col.clone().lerp(new THREE.Color(1, 1, 1), 0.35),
      dashSize: 0.025, gapSize: 0.018, transparent: true, opacity: 0.9 });
    const planned = (p.planned || []).filter(function (pl) { return pl && pl.length >= 2; })
      .map(function (pl) {
        const line = lineOf(pl, planMat);
        line.computeLineDistances();
        line.visible = false;
        scene.add(line);
        return line;
      });
    // plan k is in force from the robot's k-th plan/replan event inside the motion
    const planEvents = events.filter(function (e) {
      return e.robot === p.robot && (e.kind === 'plan' || e.kind === 'replan') &&
        e.t >= p.t_start - 1e-6 && e.t <= tEnd + 1e-6;
    });
    const planT = planEvents.length === planned.length ? planEvents.map(function (e) { return e.t; }) : null;
    const ex = p.executed || [];
    let executed = null;
    let orig = null;
    if (ex.length >= 2) {
      executed = lineOf(ex, new THREE.LineBasicMaterial({ color: col.clone().multiplyScalar(0.85) }));
      // dots on the samples, sharing the line's geometry: a 1-px line alone is hard to see
      const dots = new THREE.Points(executed.geometry, new THREE.PointsMaterial({
        color: col.clone().multiplyScalar(0.85), size: 3.5, sizeAttenuation: false }));
      dots.frustumCulled = false;
      executed.add(dots);
      orig = Float32Array.from(executed.geometry.attributes.position.array);
      executed.visible = false;
      scene.add(executed);
    }
    return { rec: p, tEnd: tEnd, planned: planned, planT: planT, executed: executed, orig: orig,
      n: ex.length, patched: -1 };
  });

  function updatePaths(t) {
    pathViews.forEach(function (v) {
      const active = t >= v.rec.t_start - 1e-9 && t <= v.tEnd + 1e-9;
      let current = -1;
      if (active && v.planned.length) {
        current = v.planT ? Math.max(0, lastAtOrBefore(v.planT, t)) : -1;
      }
      v.planned.forEach(function (line, k) {
        line.visible = replay.showPaths && active && (current < 0 || k === current);
      });
      if (!v.executed) return;
      const attr = v.executed.geometry.attributes.position;
      if (v.patched >= 0) { // restore the vertex moved to the interpolated end last time
        const j = v.patched;
        attr.array[3 * j] = v.orig[3 * j];
        attr.array[3 * j + 1] = v.orig[3 * j + 1];
        attr.array[3 * j + 2] = v.orig[3 * j + 2];
        v.patched = -1;
        attr.needsUpdate = true;
      }
      if (t < v.rec.t_start - 1e-9 || !replay.showPaths) { v.executed.visible = false; return; }
      v.executed.visible = true;
      const span = v.tEnd - v.rec.t_start;
      const s = span > 0 ? Math.min(1, (t - v.rec.t_start) / span) * (v.n - 1) : v.n - 1;
      const j = Math.floor(s);
      const a = s - j;
      if (j >= v.n - 1) { v.executed.geometry.setDrawRange(0, v.n); return; }
      const k = j + 1; // vertex k moves to the interpolated point between j and k
      for (let c = 0; c < 3; c++) {
        attr.array[3 * k + c] = v.orig[3 * j + c] + (v.orig[3 * k + c] - v.orig[3 * j + c]) * a;
      }
      v.patched = k;
      attr.needsUpdate = true;
      v.executed.geometry.setDrawRange(0, k + 1);
    });
  }

  // near-collision markers: red spheres at both points of each pair and a red line between
  const markMat = new THREE.MeshBasicMaterial({ color: MARK_COLOR });
  const markGeo = new THREE.SphereGeometry(0.014, 14, 10);
  let markSpheres = null;
  const markLines = new THREE.LineSegments(new THREE.BufferGeometry(),
    new THREE.LineBasicMaterial({ color: MARK_COLOR }));
  markLines.frustumCulled = false;
  scene.add(markLines);
  let markKey = '';
  function ensureMarkCapacity(nPairs) {
    if (markSpheres && markSpheres.userData.capacity >= 2 * nPairs) return;
    const cap = Math.max(16, 2 * nPairs * 2);
    if (markSpheres) { scene.remove(markSpheres); markSpheres.dispose(); }
    markSpheres = new THREE.InstancedMesh(markGeo, markMat, cap);
    markSpheres.userData.capacity = cap;
    markSpheres.frustumCulled = false;
    markSpheres.count = 0;
    scene.add(markSpheres);
    markLines.geometry.dispose();
    markLines.geometry = new THREE.BufferGeometry();
    markLines.geometry.setAttribute('position',
      new THREE.BufferAttribute(new Float32Array(cap * 3), 3));
    markLines.geometry.setDrawRange(0, 0);
    markKey = '';
  }
  ensureMarkCapacity(8);
  function updateMarkers(t) {
    const lo = lastAtOrBefore(nearEvents, t - MARK_WINDOW_S - 1e-9, 't') + 1;
    const hi = lastAtOrBefore(nearEvents, t + MARK_WINDOW_S, 't');
    const key = lo + ':' + hi;
    if (key === markKey) return;
    let nPairs = 0;
    for (let k = lo; k <= hi; k++) nPairs += nearEvents[k].pairs.length;
    ensureMarkCapacity(nPairs);
    markKey = key;
    const pos = markLines.geometry.attributes.position;
    let n = 0;
    for (let k = lo; k <= hi; k++) {
      nearEvents[k].pairs.forEach(function (p) {
        if (!p.pa || !p.pb) return;
        [p.pa, p.pb].forEach(function (q) {
          _m4.makeTranslation(q[0], q[1], q[2]);
          markSpheres.setMatrixAt(n, _m4);
          pos.array[3 * n] = q[0];
          pos.array[3 * n + 1] = q[1];
          pos.array[3 * n + 2] = q[2];
          n += 1;
        });
      });
    }
    markSpheres.count = n;
    replay.nMarkers = n;
    markSpheres.instanceMatrix.needsUpdate = true;
    pos.needsUpdate = true;
    markLines.geometry.setDrawRange(0, n);
  }

  // -- the HUD -----------------------------------------------------------------------------------
  const hud = el('div', 'panel hud');
  hud.appendChild(el('div', 'title', document.title));
  const timeLine = el('div', 'time');
  hud.appendChild(timeLine);
  const infoLine = el('div', 'info');
  hud.appendChild(infoLine);
  const legend = el('div', 'legend');
  function legendItem(color, text, shape) {
    const item = el('span', 'item');
    const sw = el('span', 'swatch ' + (shape || ''));
    sw.style.background = color;
    item.appendChild(sw);
    item.appendChild(document.createTextNode(text));
    legend.appendChild(item);
  }
  robots.forEach(function (r) { legendItem('#' + rgb(r.color).getHexString(), r.name + (r.tool ? ' (' + r.tool + ')' : '')); });
  if (obstacles.length) legendItem('#' + rgb(obstacles[0].color).getHexString(), 'obstacle');
  legendItem('#' + new THREE.Color(MAP_COLOR).getHexString(), 'occupancy map');
  legendItem('#' + new THREE.Color(MARK_COLOR).getHexString(), 'near collision', 'dot');
  hud.appendChild(legend);
  const toggles = el('div', 'toggles');
  function toggle(label, key) {
    const lab = el('label', '');
    const box = document.createElement('input');
    box.type = 'checkbox';
    box.checked = replay[key];
    box.id = 'toggle-' + key;
    box.addEventListener('change', function () { replay[key] = box.checked; refresh(); });
    lab.appendChild(box);
    lab.appendChild(document.createTextNode(' ' + label));
    toggles.appendChild(lab);
  }
  toggle('map', 'showMap');
  toggle('paths', 'showPaths');
  const viewBtn = el('button', 'small', 'reset view');
  viewBtn.addEventListener('click', resetView);
  toggles.appendChild(viewBtn);
  hud.appendChild(toggles);
  document.body.appendChild(hud);

  const bar = el('div', 'panel bar');
  const playBtn = el('button', 'play', '\u25B6');
  playBtn.id = 'play';
  playBtn.title = 'play / pause (space)';
  playBtn.addEventListener('click', function () { if (replay.playing) pause(); else play(); });
  bar.appendChild(playBtn);
  const slider = document.createElement('input');
  slider.type = 'range';
  slider.id = 'slider';
  slider.min = String(tFirst);
  slider.max = String(tLast);
  slider.step = 'any';
  slider.value = String(tFirst);
  let sliderHeld = false; // while the user drags the slider, playback does not move it
  slider.addEventListener('pointerdown', function () { sliderHeld = true; });
  window.addEventListener('pointerup', function () { sliderHeld = false; });
  slider.addEventListener('input', function () { seek(parseFloat(slider.value)); });
  bar.appendChild(slider);
  const speedSel = document.createElement('select');
  speedSel.id = 'speed';
  speedSel.title = 'playback speed';
  SPEEDS.forEach(function (s) {
    const o = el('option', '', s + '\u00D7');
    o.value = String(s);
    if (s === 1) o.selected = true;
    speedSel.appendChild(o);
  });
  speedSel.addEventListener('change', function () { setSpeed(parseFloat(speedSel.value)); });
  bar.appendChild(speedSel);
  document.body.appendChild(bar);

  const evPanel = el('div', 'panel events');
  evPanel.appendChild(el('div', 'title', 'Events (' + events.length + ')'));
  const evList = el('div', 'list');
  evPanel.appendChild(evList);
  const rowEls = replay.events.map(function (r) {
    const row = el('div', 'row kind-' + r.kind);
    row.title = r.t.toFixed(3) + ' s  ' + (r.robot || '') + '  ' + r.kind + '  ' + r.detail +
      '  (click: jump here)';
    row.appendChild(el('span', 'et', r.t.toFixed(2)));
    const who = el('span', 'robot', r.robot || '');
    if (robotColor[r.robot]) who.style.color = '#' + robotColor[r.robot].getHexString();
    row.appendChild(who);
    row.appendChild(el('span', 'kind', r.kind + (r.count > 1 ? ' \u00D7' + r.count : '')));
    row.appendChild(el('span', 'detail', r.detail));
    row.addEventListener('click', function () { seek(r.t); });
    evList.appendChild(row);
    return row;
  });
  if (!rowEls.length) evList.appendChild(el('div', 'empty', 'no events'));
  document.body.appendChild(evPanel);
  let currentRow = -1;

  // -- controls ----------------------------------------------------------------------------------
  let controls = null;
  if (renderer) {
    controls = new THREE.OrbitControls(camera, renderer.domElement);
    controls.target.set(CAMERA_TARGET[0], CAMERA_TARGET[1], CAMERA_TARGET[2]);
    controls.enableDamping = false;
    controls.update();
    controls.addEventListener('change', function () { dirty = true; });
  }

  function resetView() {
    camera.position.set(CAMERA_POS[0], CAMERA_POS[1], CAMERA_POS[2]);
    if (controls) { controls.target.set(CAMERA_TARGET[0], CAMERA_TARGET[1], CAMERA_TARGET[2]); controls.update(); }
    else camera.lookAt(CAMERA_TARGET[0], CAMERA_TARGET[1], CAMERA_TARGET[2]);
    dirty = true;
  }

  window.addEventListener('keydown', function (ev) {
    if (ev.target && (ev.target.tagName === 'INPUT' && ev.target.type !== 'range' || ev.target.tagName === 'SELECT')) return;
    if (ev.code === 'Space') { ev.preventDefault(); if (replay.playing) pause(); else play(); }
    else if (ev.key === '.') stepFrame(1);
    else if (ev.key === ',') stepFrame(-1);
  });

  function stepFrame(d) {
    const f = frameAt(replay.t);
    const i = Math.min(T.length - 1, Math.max(0, f.i + d + (d < 0 && f.a > 0 ? 1 : 0)));
    seek(T[i]);
  }

  function onResize() {
    const w = window.innerWidth;
    const h = window.innerHeight;
    camera.aspect = w / h;
    // centre the view in the part of the window the event list leaves free
    if (w > 2 * EVENTS_PANEL_PX) camera.setViewOffset(w, h, EVENTS_PANEL_PX / 2, 0, w, h);
    else camera.clearViewOffset();
    camera.updateProjectionMatrix();
    if (renderer) renderer.setSize(window.innerWidth, window.innerHeight);
    dirty = true;
  }
  window.addEventListener('resize', onResize);
  if (renderer) renderer.setPixelRatio(window.devicePixelRatio || 1);
  onResize();

  // -- time --------------------------------------------------------------------------------------

  function setTime(t) {
    t = Math.min(tLast, Math.max(tFirst, Number(t)));
    if (!isFinite(t)) t = tFirst;
    replay.t = t;
    const f = frameAt(t);
    replay.frame = f.i;
    robotViews.forEach(function (v) {
      const P = v.rec.poses || [];
      if (P.length) {
        const pa = P[Math.min(f.i, P.length - 1)];
        const pb = P[Math.min(f.i + 1, P.length - 1)];
        v.groups.forEach(function (g, k) { lerpPose7(g, pa[k], pb === pa ? null : pb[k], f.a); });
      }
      const C = v.rec.tcp || [];
      v.tcp.visible = C.length > 0;
      if (C.length) {
        const ca = C[Math.min(f.i, C.length - 1)];
        const cb = C[Math.min(f.i + 1, C.length - 1)];
        v.tcp.position.set(ca[0] + (cb[0] - ca[0]) * f.a, ca[1] + (cb[1] - ca[1]) * f.a,
          ca[2] + (cb[2] - ca[2]) * f.a);
      }
    });
    partViews.forEach(function (v) { seqPose(v.mesh, v.rec.poses, f); });
    obstacleViews.forEach(function (v) { seqPose(v.mesh, v.rec.poses, f); });
    updateMap(t);
    updatePaths(t);
    updateMarkers(t);
    updateHud(t);
    dirty = true;
  }

  function refresh() {
    shownMap = -2;
    setTime(replay.t);
    render();
  }

  function updateHud(t) {
    timeLine.textContent = 't = ' + t.toFixed(2) + ' / ' + tLast.toFixed(2) + ' s   frame ' +
      (N ? replay.frame + 1 : 0) + ' / ' + N;
    const bits = [];
    if (meta.planner) bits.push('planner ' + meta.planner);
    if (meta.case) bits.push('case ' + meta.case);
    const k = lastAtOrBefore(tasks, t, 't');
    if (k >= 0) {
      const st = tasks[k].states || {};
      const ids = Object.keys(st);
      const done = ids.filter(function (id) { return st[id] === 'completed'; }).length;
      const failed = ids.filter(function (id) { return st[id] === 'failed'; }).length;
      bits.push('tasks ' + done + '/' + ids.length + ' done' + (failed ? ', ' + failed + ' failed' : ''));
    }
    const m = lastAtOrBefore(maps, t, 't');
    if (m >= 0) bits.push((maps[m].centers || []).length + ' voxels');
    infoLine.textContent = bits.join('  \u00B7  ');
    if (!sliderHeld) slider.value = String(t);
    playBtn.textContent = replay.playing ? '\u275A\u275A' : '\u25B6';
    const r = lastAtOrBefore(replay.events, t, 't');
    if (r !== currentRow) {
      if (currentRow >= 0 && rowEls[currentRow]) rowEls[currentRow].classList.remove('current');
      currentRow = r;
      if (r >= 0 && rowEls[r]) {
        rowEls[r].classList.add('current');
        rowEls[r].scrollIntoView({ block: 'nearest' });
      }
    }
  }

  function render() {
    dirty = false; // first: a render that throws is reported once, not on every frame
    if (renderer) renderer.render(scene, camera);
  }

  function play() {
    if (replay.t >= tLast - 1e-9) setTime(tFirst);
    replay.playing = true;
    lastTs = null;
    updateHud(replay.t);
  }

  function pause() {
    replay.playing = false;
    updateHud(replay.t);
  }

  function seek(t) {
    setTime(t);
    render();
    return replay.t;
  }

  function setSpeed(x) {
    x = Number(x);
    if (!(x > 0)) throw new Error('speed must be positive: ' + x);
    replay.speed = x;
    if (String(x) !== speedSel.value) speedSel.value = String(x);
  }

  function tick(ts) {
    requestAnimationFrame(tick);
    if (replay.playing) {
      if (lastTs !== null) {
        const dt = Math.min(0.25, Math.max(0, (ts - lastTs) / 1000));
        const t = replay.t + dt * replay.speed;
        try {
          if (t < tLast) setTime(t);
          else { replay.playing = false; setTime(tLast); }
        } catch (err) {
          replay.playing = false; // stop, rather than throw again on every frame
          throw err;
        }
      }
      lastTs = ts;
    } else {
      lastTs = null;
    }
    if (dirty) render();
  }

  setTime(tFirst);
  render();
  replay.ready = true;
  requestAnimationFrame(tick);
})();

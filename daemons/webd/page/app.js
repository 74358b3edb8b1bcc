// The web handheld's page: pairs with metawall-webd over the WebSocket /ws (subprotocol
// metawall.v1) using the token in the URL's fragment (#t=TOKEN), then sends what the desktop
// handheld's touch UI sends (handheld/ui_geometry.h): the gaze from a touch on the wall's
// miniature, the X/Y/Z axis handles' tips as axis vectors (x right, y up, unit length = scale 1,
// at most 2), and the zoom (0.25 .. 4, logarithmic slider, or pinch on the miniature).
'use strict';
(() => {
  // Exposed for the browser tests: each gaze message carries an increasing id; when stated's
  // gaze of this device (a state push's device_gaze) matches a pending one, the time since it
  // was sent is pushed onto latencies_ms.
  const page = (window.metawallPage = { device: null, connected: false, sent: 0, latencies_ms: [] });

  const kMaxAxisLength = 2;      // the desktop pad's max_length
  const kPadMargin = 0.15;       // unit_px = (pad / 2) / (max_length + 0.15), as the desktop's
  const kPickRadiusPx = 40;      // the desktop's kHandlePickRadiusPx
  const kMinZoom = 0.25, kMaxZoom = 4;
  const kIdentityAxes = [[1, 0], [0, 1], [0, 0]];
  const kMatchTolerance = 1e-4;

  const $ = (id) => document.getElementById(id);
  const statusEl = $('status');
  const wallArea = $('wall-area');
  const wallEl = $('wall');
  const tilesEl = $('tiles');
  const thumb = $('thumb');
  const gazeDot = $('gaze-dot');
  const touchDot = $('touch-dot');
  const pad = $('pad');
  const handles = [$('handle-x'), $('handle-y'), $('handle-z')];
  const lines = [$('line-x'), $('line-y'), $('line-z')];
  const zoomInput = $('zoom');
  const zoomValue = $('zoom-value');

  let ws = null;
  let wall = { columns: 1, rows: 1, tile_width_px: 1920, tile_height_px: 1080, bezel_x_px: 0, bezel_y_px: 0 };
  let axes = kIdentityAxes.map((a) => a.slice());
  let zoom = 1;
  let gazeId = 0;
  let pendingGazes = [];  // {id, x, y, t}, oldest first
  let outgoing = { gaze: null, axes: false, zoom: false };
  let frameQueued = false;
  let retryMs = 500;
  let refused = false;

  function setStatus(text, kind) {
    statusEl.textContent = text;
    statusEl.className = 'status' + (kind ? ' ' + kind : '');
  }

  const token = new URLSearchParams(location.hash.slice(1)).get('t');

  // --- the wall's miniature -------------------------------------------------------------------
  const planeWidth = () => wall.columns * wall.tile_width_px + (wall.columns - 1) * wall.bezel_x_px;
  const planeHeight = () => wall.rows * wall.tile_height_px + (wall.rows - 1) * wall.bezel_y_px;

  function buildWall() {
    tilesEl.textContent = '';
    const w = planeWidth(), h = planeHeight();
    for (let row = 0; row < wall.rows; ++row) {
      for (let col = 0; col < wall.columns; ++col) {
        const t = document.createElement('div');
        t.className = 'tile';
        const x = col * (wall.tile_width_px + wall.bezel_x_px);
        const y = row * (wall.tile_height_px + wall.bezel_y_px);
        t.style.left = (100 * x / w) + '%';
        t.style.top = (100 * y / h) + '%';
        t.style.width = (100 * wall.tile_width_px / w) + '%';
        t.style.height = (100 * wall.tile_height_px / h) + '%';
        tilesEl.appendChild(t);
      }
    }
    layout();
  }

  // Fits the plane into its area keeping its aspect ratio, centred (layoutMiniature).
  function fitWall() {
    const area = wallArea.getBoundingClientRect();
    const aspect = planeWidth() / planeHeight();
    let w = area.width, h = area.width / aspect;
    if (h > area.height) { h = area.height; w = h * aspect; }
    wallEl.style.aspectRatio = 'auto';
    wallEl.style.width = w + 'px';
    wallEl.style.height = h + 'px';
  }

  function placeDot(dot, x, y) {
    dot.hidden = false;
    dot.style.left = (100 * x) + '%';
    dot.style.top = (100 * y) + '%';
  }

  // The gaze a touch at client (x, y) asks for, clamped to the plane (gazeAt).
  function gazeAt(clientX, clientY) {
    const r = wallEl.getBoundingClientRect();
    const u = r.width > 0 ? (clientX - r.left) / r.width : 0.5;
    const v = r.height > 0 ? (clientY - r.top) / r.height : 0.5;
    return [Math.min(1, Math.max(0, u)), Math.min(1, Math.max(0, v))];
  }

  // --- the axis pad (AxisPad, axisAt, axisPoint, pickHandle) ----------------------------------
  function padGeometry() {
    const r = pad.getBoundingClientRect();
    const size = Math.min(r.width, r.height);
    return { left: r.left, top: r.top, cx: r.width / 2, cy: r.height / 2, unit: size / 2 / (kMaxAxisLength + kPadMargin) };
  }
  function axisAt(g, clientX, clientY) {
    let x = (clientX - g.left - g.cx) / g.unit;
    let y = (g.cy - (clientY - g.top)) / g.unit;
    const length = Math.hypot(x, y);
    if (length > kMaxAxisLength) { x *= kMaxAxisLength / length; y *= kMaxAxisLength / length; }
    return [x, y];
  }
  function axisPoint(g, a) { return [g.cx + a[0] * g.unit, g.cy - a[1] * g.unit]; }
  // The handle whose tip is nearest within the radius; on a tie the later one (Z before Y, X).
  function pickHandle(g, clientX, clientY) {
    let best = -1, bestD = kPickRadiusPx;
    for (let i = 0; i < 3; ++i) {
      const tip = axisPoint(g, axes[i]);
      const d = Math.hypot(tip[0] - (clientX - g.left), tip[1] - (clientY - g.top));
      if (d <= bestD) { best = i; bestD = d; }
    }
    return best;
  }
  function drawPad() {
    const g = padGeometry();
    const ring1 = $('ring-1'), ring2 = $('ring-2');
    for (const [ring, r] of [[ring1, g.unit], [ring2, g.unit * kMaxAxisLength]]) {
      ring.setAttribute('cx', g.cx); ring.setAttribute('cy', g.cy); ring.setAttribute('r', r);
    }
    for (let i = 0; i < 3; ++i) {
      const tip = axisPoint(g, axes[i]);
      handles[i].style.left = tip[0] + 'px';
      handles[i].style.top = tip[1] + 'px';
      lines[i].setAttribute('x1', g.cx); lines[i].setAttribute('y1', g.cy);
      lines[i].setAttribute('x2', tip[0]); lines[i].setAttribute('y2', tip[1]);
    }
  }

  function layout() { fitWall(); drawPad(); }

  // --- sending, at most once per animation frame ----------------------------------------------
  function send(message) {
    if (!ws || ws.readyState !== WebSocket.OPEN || page.device === null) return false;
    ws.send(JSON.stringify(message));
    return true;
  }
  function queueFrame() {
    if (frameQueued) return;
    frameQueued = true;
    requestAnimationFrame(flush);
  }
  function flush() {
    frameQueued = false;
    if (outgoing.gaze) {
      const [x, y] = outgoing.gaze;
      outgoing.gaze = null;
      const id = ++gazeId;
      if (send({ type: 'gaze', x, y, id })) {
        page.sent += 1;
        pendingGazes.push({ id, x, y, t: performance.now() });
        if (pendingGazes.length > 256) pendingGazes.shift();
      }
    }
    if (outgoing.axes) { outgoing.axes = false; send({ type: 'axes', axes }); }
    if (outgoing.zoom) { outgoing.zoom = false; send({ type: 'zoom', zoom }); }
  }
  function setZoom(z, fromSlider) {
    zoom = Math.min(kMaxZoom, Math.max(kMinZoom, z));
    if (!fromSlider) zoomInput.value = Math.log2(zoom).toFixed(2);
    zoomValue.textContent = zoom.toFixed(2);
    outgoing.zoom = true;
    queueFrame();
  }

  // --- input ----------------------------------------------------------------------------------
  const wallPointers = new Map();  // pointerId -> [clientX, clientY]
  let pinch = null;                // {distance, zoom} while two fingers are down
  function pinchDistance() {
    const [a, b] = [...wallPointers.values()];
    return Math.hypot(a[0] - b[0], a[1] - b[1]);
  }
  wallArea.addEventListener('pointerdown', (e) => {
    e.preventDefault();
    wallArea.setPointerCapture(e.pointerId);
    wallPointers.set(e.pointerId, [e.clientX, e.clientY]);
    if (wallPointers.size === 2) {
      pinch = { distance: Math.max(1, pinchDistance()), zoom };
    } else if (wallPointers.size === 1) {
      look(e);
    }
  });
  wallArea.addEventListener('pointermove', (e) => {
    if (!wallPointers.has(e.pointerId)) return;
    e.preventDefault();
    wallPointers.set(e.pointerId, [e.clientX, e.clientY]);
    if (pinch && wallPointers.size >= 2) {
      setZoom(pinch.zoom * pinchDistance() / pinch.distance, false);
    } else if (!pinch) {
      look(e);
    }
  });
  const wallUp = (e) => {
    wallPointers.delete(e.pointerId);
    if (wallPointers.size < 2) pinch = wallPointers.size === 0 ? null : pinch;
  };
  wallArea.addEventListener('pointerup', wallUp);
  wallArea.addEventListener('pointercancel', wallUp);
  function look(e) {
    const g = gazeAt(e.clientX, e.clientY);
    placeDot(touchDot, g[0], g[1]);
    outgoing.gaze = g;
    queueFrame();
  }

  let dragging = -1;
  pad.addEventListener('pointerdown', (e) => {
    e.preventDefault();
    const g = padGeometry();
    dragging = pickHandle(g, e.clientX, e.clientY);
    if (dragging >= 0) pad.setPointerCapture(e.pointerId);
  });
  pad.addEventListener('pointermove', (e) => {
    if (dragging < 0) return;
    e.preventDefault();
    axes[dragging] = axisAt(padGeometry(), e.clientX, e.clientY);
    drawPad();
    outgoing.axes = true;
    queueFrame();
  });
  const padUp = () => { dragging = -1; };
  pad.addEventListener('pointerup', padUp);
  pad.addEventListener('pointercancel', padUp);

  zoomInput.addEventListener('input', () => setZoom(Math.pow(2, Number(zoomInput.value)), true));
  $('reset').addEventListener('click', () => {
    axes = kIdentityAxes.map((a) => a.slice());
    drawPad();
    outgoing.axes = true;
    zoomInput.value = '0';
    setZoom(1, true);
  });
  window.addEventListener('resize', layout);
  if (window.visualViewport) window.visualViewport.addEventListener('resize', layout);

  // --- what webd pushes -----------------------------------------------------------------------
  function stateArrived(m) {
    if (Array.isArray(m.gaze)) placeDot(gazeDot, m.gaze[0], m.gaze[1]); else gazeDot.hidden = true;
    const d = m.device_gaze;
    if (!Array.isArray(d) || pendingGazes.length === 0) return;
    for (let i = pendingGazes.length - 1; i >= 0; --i) {
      const p = pendingGazes[i];
      if (Math.abs(p.x - d[0]) <= kMatchTolerance && Math.abs(p.y - d[1]) <= kMatchTolerance) {
        page.latencies_ms.push(performance.now() - p.t);
        pendingGazes = pendingGazes.slice(i + 1);
        return;
      }
    }
  }
  let thumbUrl = null;
  function thumbnailArrived(blob) {
    const url = URL.createObjectURL(new Blob([blob], { type: 'image/png' }));
    thumb.onload = () => { if (thumbUrl && thumbUrl !== url) URL.revokeObjectURL(thumbUrl); thumbUrl = url; };
    thumb.src = url;
    wallEl.classList.add('has-thumb');
  }

  function connect() {
    if (!token) {
      setStatus('no pairing token in this link: open the URL metawall-ctl pair printed', 'error');
      return;
    }
    const scheme = location.protocol === 'https:' ? 'wss:' : 'ws:';
    ws = new WebSocket(scheme + '//' + location.host + '/ws', 'metawall.v1');
    ws.binaryType = 'blob';
    ws.onopen = () => { setStatus('pairing…'); ws.send(JSON.stringify({ type: 'hello', token })); };
    ws.onmessage = (e) => {
      if (typeof e.data !== 'string') { thumbnailArrived(e.data); return; }
      let m;
      try { m = JSON.parse(e.data); } catch (_) { return; }
      if (m.type === 'welcome') {
        page.device = m.device;
        page.connected = true;
        retryMs = 500;
        wall = m.wall;
        buildWall();
        setStatus('device ' + m.device, 'ok');
      } else if (m.type === 'state') {
        stateArrived(m);
      }
    };
    ws.onclose = (e) => {
      page.connected = false;
      if (e.code === 4001) {
        refused = true;
        setStatus('refused: ' + (e.reason || 'bad token'), 'error');
      } else if (e.code === 4002) {
        refused = true;
        setStatus('device ' + page.device + ' paired elsewhere', 'error');
      } else if (e.code === 1007 || e.code === 1008) {
        refused = true;
        setStatus('closed: ' + (e.reason || 'bad message'), 'error');
      }
      page.device = null;
      if (refused) return;
      setStatus('reconnecting…');
      setTimeout(connect, retryMs);
      retryMs = Math.min(8000, retryMs * 2);
    };
  }

  buildWall();
  setZoom(1, false);
  connect();
})();

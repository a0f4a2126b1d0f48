// boomdyn report: draws the arm of the embedded animation data (see animation.rs) on one
// canvas per panel and wires the controls. No libraries; runs from the file system.
//
// A point of a track at frame i is r + s d: r its rigid part (from the boom angles and the
// point's anchor on a chord), d its deflection, s the magnification. Frames are interpolated
// linearly in time. URL fragment, for deep links and
// tests: #t=2.5&scale=200&paused (also speed=0.25, colour=pressure).
'use strict';

(function () {
  const ARM = '#1565c0';
  const GHOST = 'rgba(110, 110, 110, 0.55)';
  const PLATFORM = '#2e7d32';
  const PATH_DONE = 'rgba(46, 125, 50, 0.9)';
  const PATH_TODO = 'rgba(46, 125, 50, 0.25)';
  const ROD = '#616161';
  const GROUND = '#424242';
  const NEUTRAL = [189, 189, 189];
  const PUSH = [198, 40, 40];
  const PULL = [106, 27, 154];
  const LOW_PRESSURE = [255, 236, 179];
  const HIGH_PRESSURE = [191, 54, 12];

  const data = JSON.parse(document.getElementById('boomdyn-data').textContent);
  const perBoom = data.points_per_boom;
  const booms = data.boom_lengths.length;
  const cylinders = data.cylinders;
  const perFrame = booms * perBoom + 2 * cylinders + 1;
  const platformIndex = perFrame - 1;
  const times = data.time;
  const lengths = data.boom_lengths;
  const anchors = data.anchors;

  // Decode the tracks once: angles in radians, deflections in metres.
  for (const panel of data.panels) {
    for (const track of panel.tracks) {
      track.a = Float64Array.from(track.angles, (v) => v * data.angle_unit);
      track.d = track.deflection.length
        ? Float64Array.from(track.deflection, (v) => v * track.deflection_unit)
        : null;
      delete track.angles;
      delete track.deflection;
      // Forces in N, pressures in Pa (stored in kPa).
      for (const c of track.cylinders) {
        c.force = c.force_n;
        c.piston_pressure = c.piston_pressure_kpa && c.piston_pressure_kpa.map((p) => 1e3 * p);
        c.rod_pressure = c.rod_pressure_kpa && c.rod_pressure_kpa.map((p) => 1e3 * p);
      }
    }
  }

  const hasPressure = data.panels.some((p) =>
    p.tracks.some((t) => t.cylinders.some((c) => c.piston_pressure)));
  const hasDeflection = data.panels.some((p) => p.tracks.some((t) => t.d));
  const maxScale = Math.pow(10, Math.ceil(Math.log10(Math.max(1000, data.default_scale * 10))));

  function largest(select) {
    let m = 0;
    for (const panel of data.panels) {
      for (const track of panel.tracks) {
        if (track.ghost) continue;
        for (const c of track.cylinders) {
          const values = select(c);
          if (!values) continue;
          for (const v of values) m = Math.max(m, Math.abs(v));
        }
      }
    }
    return m;
  }
  const forceMax = largest((c) => c.force) || 1;
  const pressureMax = largest((c) => c.piston_pressure) || 1;

  const state = {
    t: 0,
    playing: true,
    speed: 1,
    scale: data.default_scale,
    colour: 'force',
    last: null,
  };

  // ----- time and frames -----

  // Frame index i and weight w with times[i] <= t < times[i + 1], for a track of n frames.
  function frameAt(t, n) {
    if (n <= 1 || times.length <= 1) return [0, 0];
    let lo = 0;
    let hi = Math.min(n, times.length) - 1;
    if (t >= times[hi]) return [hi, 0];
    if (t <= times[0]) return [0, 0];
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (times[mid] <= t) lo = mid; else hi = mid;
    }
    return [lo, (t - times[lo]) / (times[lo + 1] - times[lo])];
  }

  // The drawing factor of the deflection in panel at time t.
  function factor(panel, t) {
    const o = panel.oscillation;
    return o ? state.scale * Math.cos(2 * Math.PI * o.display_hz * t) : state.scale;
  }

  // Point k of track at frame (i, w) with deflection factor s, in metres.
  function point(track, i, w, s, k) {
    const anchor = anchors[k];
    let x = anchor.at[0];
    let y = anchor.at[1];
    if (anchor.boom !== null) {
      // The rigid part: along the chords of the booms up to this one.
      const angles = track.a;
      const next = w > 0 ? i + 1 : i;
      x = 0;
      y = 0;
      for (let j = 0; j <= anchor.boom; j++) {
        const theta = angles[i * booms + j] + w * (angles[next * booms + j] - angles[i * booms + j]);
        const length = j < anchor.boom ? lengths[j] : anchor.at[0];
        x += length * Math.cos(theta);
        y += length * Math.sin(theta);
      }
    }
    const a = 2 * (i * perFrame + k);
    const b = w > 0 ? a + 2 * perFrame : a;
    if (track.d) {
      const d = track.d;
      x += s * (d[a] + w * (d[b] - d[a]));
      y += s * (d[a + 1] + w * (d[b + 1] - d[a + 1]));
    }
    return [x, y];
  }

  function value(values, i, w) {
    if (!values || !values.length) return NaN;
    const j = Math.min(i + 1, values.length - 1);
    return values[i] + w * (values[j] - values[i]);
  }

  // ----- colours -----

  function mix(a, b, f) {
    const g = Math.max(0, Math.min(1, f));
    const c = a.map((v, n) => Math.round(v + g * (b[n] - v)));
    return 'rgb(' + c.join(',') + ')';
  }

  function cylinderColour(c, i, w) {
    if (state.colour === 'pressure' && c.piston_pressure) {
      return mix(LOW_PRESSURE, HIGH_PRESSURE, value(c.piston_pressure, i, w) / pressureMax);
    }
    const f = value(c.force, i, w);
    return f >= 0 ? mix(NEUTRAL, PUSH, f / forceMax) : mix(NEUTRAL, PULL, -f / forceMax);
  }

  // ----- layout -----

  const panelsElement = document.getElementById('panels');
  const views = data.panels.map((panel) => {
    const figure = document.createElement('figure');
    figure.className = 'panel';
    const canvas = document.createElement('canvas');
    canvas.className = 'arm';
    const caption = document.createElement('figcaption');
    caption.textContent = panel.title;
    figure.appendChild(canvas);
    figure.appendChild(caption);
    panelsElement.appendChild(figure);
    return { panel, canvas, bounds: null, boundsScale: null };
  });
  panelsElement.classList.add(views.length > 1 ? 'many' : 'one');

  // Extent (m) of everything the panel draws at the current magnification, over all frames.
  function bounds(view) {
    if (view.bounds && view.boundsScale === state.scale) return view.bounds;
    const b = { x0: 0, x1: 0, y0: 0, y1: 0 };
    const add = (p) => {
      b.x0 = Math.min(b.x0, p[0]); b.x1 = Math.max(b.x1, p[0]);
      b.y0 = Math.min(b.y0, p[1]); b.y1 = Math.max(b.y1, p[1]);
    };
    const signs = view.panel.oscillation ? [-1, 1] : [1];
    for (const track of view.panel.tracks) {
      for (let i = 0; i < track.frames; i++) {
        for (const sign of signs) {
          for (let k = 0; k < perFrame; k++) add(point(track, i, 0, sign * state.scale, k));
        }
      }
    }
    const pad = 0.08 * Math.max(b.x1 - b.x0, b.y1 - b.y0, 1);
    b.x0 -= pad; b.x1 += pad; b.y0 -= pad; b.y1 += pad;
    view.bounds = b;
    view.boundsScale = state.scale;
    return b;
  }

  function resize() {
    const ratio = window.devicePixelRatio || 1;
    for (const view of views) {
      const width = view.canvas.clientWidth || 600;
      // One panel fills the window below the controls; several sit in a grid.
      const height = views.length > 1
        ? Math.round(width * 0.75)
        : Math.round(Math.min(width * 0.62, Math.max(360, window.innerHeight - 190)));
      view.canvas.style.height = height + 'px';
      view.canvas.width = Math.round(width * ratio);
      view.canvas.height = Math.round(height * ratio);
      view.ratio = ratio;
    }
  }

  // ----- drawing -----

  function polyline(ctx, points) {
    ctx.beginPath();
    points.forEach((p, n) => (n ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1])));
    ctx.stroke();
  }

  function drawTrack(ctx, px, track, i, w, s, ghost, unit) {
    // Cylinders: the rod over the whole length, the barrel over the half at the base.
    for (let j = 0; j < cylinders; j++) {
      const a = px(point(track, i, w, s, booms * perBoom + 2 * j));
      const b = px(point(track, i, w, s, booms * perBoom + 2 * j + 1));
      ctx.strokeStyle = ghost ? GHOST : ROD;
      ctx.lineWidth = 3 * unit;
      polyline(ctx, [a, b]);
      const m = [a[0] + 0.55 * (b[0] - a[0]), a[1] + 0.55 * (b[1] - a[1])];
      const carried = track.cylinders[j];
      ctx.strokeStyle = ghost ? GHOST : carried ? cylinderColour(carried, i, w) : ROD;
      ctx.lineWidth = 9 * unit;
      polyline(ctx, [a, m]);
    }
    // Booms: the deflected centre lines, and the joints.
    ctx.strokeStyle = ghost ? GHOST : ARM;
    ctx.lineWidth = (ghost ? 4 : 5) * unit;
    ctx.setLineDash(ghost ? [8 * unit, 6 * unit] : []);
    for (let k = 0; k < booms; k++) {
      const points = [];
      for (let p = 0; p < perBoom; p++) points.push(px(point(track, i, w, s, k * perBoom + p)));
      polyline(ctx, points);
    }
    ctx.setLineDash([]);
    ctx.fillStyle = ghost ? GHOST : ARM;
    for (let k = 0; k < booms; k++) {
      const p = px(point(track, i, w, s, k * perBoom));
      ctx.beginPath();
      ctx.arc(p[0], p[1], 4.5 * unit, 0, 2 * Math.PI);
      ctx.fill();
    }
    // The platform: a basket hanging level at the tip.
    const p = px(point(track, i, w, s, platformIndex));
    const size = 14 * unit;
    if (ghost) {
      ctx.strokeStyle = GHOST;
      ctx.lineWidth = 2 * unit;
      ctx.strokeRect(p[0] - size / 2, p[1] - size, size, size);
    } else {
      ctx.fillStyle = PLATFORM;
      ctx.fillRect(p[0] - size / 2, p[1] - size, size, size);
    }
  }

  function drawPath(ctx, px, track, panel, t, unit) {
    if (panel.oscillation || track.frames < 2) return;
    const [now] = frameAt(t, track.frames);
    const s = state.scale;
    const all = [];
    for (let i = 0; i < track.frames; i++) all.push(px(point(track, i, 0, s, platformIndex)));
    ctx.lineWidth = 1.5 * unit;
    ctx.strokeStyle = PATH_TODO;
    polyline(ctx, all);
    ctx.strokeStyle = PATH_DONE;
    polyline(ctx, all.slice(0, now + 1).concat([px(point(track, ...frameAt(t, track.frames), s, platformIndex))]));
  }

  function drawGround(ctx, px, unit) {
    // Fixed points: the pivot of boom 1 and every ground end of a cylinder.
    const fixed = data.fixed_points;
    const y = Math.min(...fixed.map((p) => p[1])) - 0.35;
    const x0 = Math.min(...fixed.map((p) => p[0])) - 0.8;
    const x1 = Math.max(...fixed.map((p) => p[0])) + 0.8;
    const a = px([x0, y]);
    const b = px([x1, y]);
    ctx.strokeStyle = GROUND;
    ctx.lineWidth = 2 * unit;
    polyline(ctx, [a, b]);
    ctx.lineWidth = 1 * unit;
    for (let x = a[0]; x < b[0]; x += 10 * unit) polyline(ctx, [[x, a[1]], [x - 7 * unit, a[1] + 7 * unit]]);
    for (const f of fixed) {
      // A pedestal from the ground up to the fixed point, as wide as it is half high.
      const p = px(f);
      const half = Math.max(7 * unit, 0.25 * (a[1] - p[1]));
      ctx.beginPath();
      ctx.moveTo(p[0], p[1]);
      ctx.lineTo(p[0] - half, a[1]);
      ctx.lineTo(p[0] + half, a[1]);
      ctx.closePath();
      ctx.fillStyle = '#9e9e9e';
      ctx.fill();
      ctx.beginPath();
      ctx.arc(p[0], p[1], 4 * unit, 0, 2 * Math.PI);
      ctx.fillStyle = GROUND;
      ctx.fill();
    }
  }

  function drawScaleBar(ctx, metre, height, unit) {
    const length = metre >= 60 * unit ? 1 : 5;
    const x = 16 * unit;
    const y = height - 18 * unit;
    ctx.strokeStyle = '#212121';
    ctx.lineWidth = 2 * unit;
    polyline(ctx, [[x, y], [x + length * metre, y]]);
    polyline(ctx, [[x, y - 5 * unit], [x, y + 5 * unit]]);
    polyline(ctx, [[x + length * metre, y - 5 * unit], [x + length * metre, y + 5 * unit]]);
    ctx.fillStyle = '#212121';
    ctx.font = 12 * unit + 'px sans-serif';
    ctx.fillText(length + ' m', x + length * metre + 6 * unit, y + 4 * unit);
  }

  function drawLabels(ctx, px, track, i, w, s, unit) {
    ctx.font = 13 * unit + 'px sans-serif';
    ctx.fillStyle = ARM;
    for (let k = 0; k < booms; k++) {
      // Beside the middle of the boom, on the side its normal points to (left of the chord).
      const a = px(point(track, i, w, s, k * perBoom));
      const b = px(point(track, i, w, s, (k + 1) * perBoom - 1));
      const m = px(point(track, i, w, s, k * perBoom + (perBoom >> 1)));
      const length = Math.hypot(b[0] - a[0], b[1] - a[1]) || 1;
      const n = [(b[1] - a[1]) / length, -(b[0] - a[0]) / length];
      const label = 'boom ' + (k + 1);
      const width = ctx.measureText(label).width;
      const x = m[0] + 16 * unit * n[0] - (n[0] < 0 ? width : 0);
      ctx.fillText(label, x, m[1] + 16 * unit * n[1] + 4 * unit);
    }
    const p = px(point(track, i, w, s, platformIndex));
    ctx.fillStyle = PLATFORM;
    ctx.fillText('platform', p[0] + 12 * unit, p[1] - 4 * unit);
  }

  function drawLegend(ctx, panel, unit) {
    ctx.font = 12 * unit + 'px sans-serif';
    let y = 18 * unit;
    for (const track of panel.tracks.slice().reverse()) {
      ctx.strokeStyle = track.ghost ? GHOST : ARM;
      ctx.lineWidth = (track.ghost ? 4 : 5) * unit;
      ctx.setLineDash(track.ghost ? [8 * unit, 6 * unit] : []);
      polyline(ctx, [[12 * unit, y - 4 * unit], [40 * unit, y - 4 * unit]]);
      ctx.setLineDash([]);
      ctx.fillStyle = '#212121';
      ctx.fillText(track.label, 48 * unit, y);
      y += 18 * unit;
    }
  }

  function draw() {
    for (const view of views) {
      const { panel, canvas } = view;
      const ctx = canvas.getContext('2d');
      const unit = view.ratio;
      const b = bounds(view);
      const metre = Math.min(canvas.width / (b.x1 - b.x0), canvas.height / (b.y1 - b.y0));
      const ox = (canvas.width - metre * (b.x1 - b.x0)) / 2;
      const oy = (canvas.height - metre * (b.y1 - b.y0)) / 2;
      const px = (p) => [ox + metre * (p[0] - b.x0), canvas.height - oy - metre * (p[1] - b.y0)];
      ctx.fillStyle = '#ffffff';
      ctx.fillRect(0, 0, canvas.width, canvas.height);
      const main = panel.tracks.find((t) => !t.ghost) || panel.tracks[0];
      const s = factor(panel, state.t);
      drawGround(ctx, px, unit);
      drawPath(ctx, px, main, panel, state.t, unit);
      for (const track of panel.tracks) {
        const [i, w] = panel.oscillation ? [0, 0] : frameAt(state.t, track.frames);
        drawTrack(ctx, px, track, i, w, track.d ? s : 0, track.ghost, unit);
      }
      const [i, w] = panel.oscillation ? [0, 0] : frameAt(state.t, main.frames);
      drawLabels(ctx, px, main, i, w, main.d ? s : 0, unit);
      drawLegend(ctx, panel, unit);
      drawScaleBar(ctx, metre, canvas.height, unit);
    }
    showReadouts();
    document.documentElement.dataset.frames = String(Number(document.documentElement.dataset.frames || 0) + 1);
  }

  // ----- controls -----

  const play = document.getElementById('play');
  const time = document.getElementById('time');
  const timeReadout = document.getElementById('time-readout');
  const speed = document.getElementById('speed');
  const scale = document.getElementById('scale');
  const scaleReadout = document.getElementById('scale-readout');
  const colour = document.getElementById('colour');
  const link = document.getElementById('link');
  const legend = document.getElementById('legend');
  const readout = document.getElementById('readout');

  time.max = String(data.duration);
  if (hasPressure) {
    const option = document.createElement('option');
    option.value = 'pressure';
    option.textContent = 'piston pressure';
    colour.appendChild(option);
  }
  if (!data.panels.some((p) => p.tracks.some((t) => t.cylinders.length))) {
    document.getElementById('colour-label').hidden = true;
  }
  if (!hasDeflection) scale.disabled = true;

  const toSlider = (s) => Math.log10(Math.max(1, s)) / Math.log10(maxScale);
  const fromSlider = (u) => Math.pow(10, u * Math.log10(maxScale));

  function round(s) {
    const e = Math.pow(10, Math.floor(Math.log10(s)) - 1);
    return Math.round(s / e) * e;
  }

  function showReadouts() {
    time.value = String(state.t);
    timeReadout.textContent = 't = ' + state.t.toFixed(3) + ' s of ' + data.duration.toFixed(3) + ' s';
    play.textContent = state.playing ? 'Pause' : 'Play';
    scale.value = String(toSlider(state.scale));
    const largestShown = 100 * state.scale * data.largest_deflection;
    scaleReadout.textContent = hasDeflection
      ? '×' + round(state.scale).toLocaleString('en') + ' (largest deflection drawn as ' +
        largestShown.toPrecision(2) + ' % of its boom)'
      : 'no deflection (rigid)';
    let hash = '#t=' + state.t.toFixed(3) + '&scale=' + round(state.scale);
    if (!state.playing) hash += '&paused';
    link.href = hash;
    const lines = [];
    for (const panel of data.panels) {
      const track = panel.tracks.find((t) => !t.ghost);
      if (!track || panel.oscillation) continue;
      const [i, w] = frameAt(state.t, track.frames);
      const p = point(track, i, w, 1, platformIndex);
      const parts = ['platform (' + p[0].toFixed(3) + ', ' + p[1].toFixed(3) + ') m'];
      track.cylinders.forEach((c, j) => {
        let text = 'cylinder ' + (j + 1) + ' ' + (value(c.force, i, w) / 1e3).toFixed(1) + ' kN';
        if (c.piston_pressure) {
          text += ' (p_A ' + (value(c.piston_pressure, i, w) / 1e5).toFixed(1) + ' bar, p_B ' +
            (value(c.rod_pressure, i, w) / 1e5).toFixed(1) + ' bar)';
        }
        parts.push(text);
      });
      const prefix = panel.tracks.length > 1 || data.panels.length > 1 ? track.label + ': ' : '';
      lines.push(prefix + parts.join(' · '));
    }
    readout.textContent = lines.join('\n');
  }

  const hasGhost = data.panels.some((p) => p.tracks.some((t) => t.ghost));
  const hasForces = data.panels.some((p) => p.tracks.some((t) => t.cylinders.length));

  // What the colours mean, and what is to scale.
  function showLegend() {
    legend.innerHTML = '';
    if (hasForces) showCylinderScale();
    const modes = data.panels.some((p) => p.oscillation);
    let text = modes
      ? 'blue: the arm displaced along each mode shape, magnified by the deflection factor'
      : 'blue: booms, drawn to scale with only their bending magnified (the deflection factor)';
    if (!modes) text += ' · green: the platform and its path';
    if (hasGhost) text += modes ? ' · grey dashed: the arm at rest' : ' · grey dashed: the rigid arm';
    legend.append((hasForces ? ' · ' : '') + text);
  }

  function showCylinderScale() {
    const gradient = (a, b) => 'linear-gradient(to right, ' + a + ', ' + b + ')';
    if (state.colour === 'pressure') {
      legend.append('cylinder barrels by piston pressure: 0 bar ');
      const bar = document.createElement('span');
      bar.className = 'bar';
      bar.style.background = gradient(mix(LOW_PRESSURE, HIGH_PRESSURE, 0), mix(LOW_PRESSURE, HIGH_PRESSURE, 1));
      legend.append(bar, ' ' + (pressureMax / 1e5).toFixed(0) + ' bar');
    } else {
      legend.append('cylinder barrels by force: pulling ' + (forceMax / 1e3).toFixed(0) + ' kN ');
      const bar = document.createElement('span');
      bar.className = 'bar';
      bar.style.background = 'linear-gradient(to right, ' + mix(NEUTRAL, PULL, 1) + ', ' +
        mix(NEUTRAL, PULL, 0) + ', ' + mix(NEUTRAL, PUSH, 1) + ')';
      legend.append(bar, ' pushing ' + (forceMax / 1e3).toFixed(0) + ' kN');
    }
  }

  function readFragment() {
    const params = new URLSearchParams(window.location.hash.replace(/^#/, ''));
    const number = (key) => {
      const v = Number.parseFloat(params.get(key));
      return Number.isFinite(v) ? v : null;
    };
    const t = number('t');
    if (t !== null) state.t = Math.max(0, Math.min(data.duration, t));
    const s = number('scale');
    if (s !== null && s > 0) state.scale = Math.min(Math.max(1, s), maxScale);
    const v = number('speed');
    if (v !== null && v > 0) state.speed = v;
    if (params.get('colour') === 'pressure' && hasPressure) state.colour = 'pressure';
    state.playing = !params.has('paused');
    speed.value = String(state.speed);
    colour.value = state.colour;
    showLegend();
  }

  play.addEventListener('click', () => { state.playing = !state.playing; draw(); });
  time.addEventListener('input', () => { state.t = Number(time.value); state.playing = false; draw(); });
  speed.addEventListener('change', () => { state.speed = Number(speed.value); });
  scale.addEventListener('input', () => { state.scale = fromSlider(Number(scale.value)); draw(); });
  colour.addEventListener('change', () => { state.colour = colour.value; showLegend(); draw(); });
  window.addEventListener('hashchange', () => { readFragment(); draw(); });
  window.addEventListener('resize', () => { resize(); draw(); });

  function tick(now) {
    if (state.playing) {
      if (state.last !== null) {
        state.t += state.speed * (now - state.last) / 1000;
        if (state.t > data.duration) state.t = 0;
      }
      state.last = now;
      draw();
    } else {
      state.last = null;
    }
    window.requestAnimationFrame(tick);
  }

  readFragment();
  resize();
  draw();
  window.requestAnimationFrame(tick);
})();

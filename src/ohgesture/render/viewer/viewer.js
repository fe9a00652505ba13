"use strict";
// The ohgesture viewer: a skeleton on a canvas, seen through an orbiting perspective camera, played
// in step with the embedded speech. No libraries: the projection and the drawing are a few lines each.
(() => {
  const data = JSON.parse(document.getElementById("motion").textContent);
  const joints = data.parents.length;
  const duration = data.frames / data.fps;
  const positions = Float32Array.from(data.positions, (v) => v * data.unit); // (T * J * 3)
  const bones = data.parents.flatMap((parent, child) => (parent < 0 ? [] : [[child, parent]]));
  const colours = { 0: "#3a3a3a", 1: "#2c6fbb", "-1": "#d1495b" }; // centre, left, right
  const bodyColours = { 0: "#9d9c96", 1: "#457dc7", "-1": "#d15966" }; // the mannequin's
  const body = data.body || null;
  const extra = body ? Float32Array.from(body.points, (v) => v * data.unit) : null; // (T * E * 3)
  const extraCount = body ? body.points.length / (3 * data.frames) : 0;
  const [low, high] = data.bounds;
  const target = low.map((v, i) => (v + high[i]) / 2);
  const radius = Math.hypot(...high.map((v, i) => v - low[i])) / 2 || 1;
  const fov = (35 * Math.PI) / 180;
  const home = { yaw: 30, pitch: 12, distance: radius / Math.sin(fov / 2) };
  const camera = { ...home };

  const canvas = document.getElementById("view");
  const context = canvas.getContext("2d");
  const playButton = document.getElementById("play");
  const scrub = document.getElementById("scrub");
  const readout = document.getElementById("time");
  const audio = document.getElementById("speech");
  scrub.max = duration;
  scrub.step = 1 / data.fps;

  // The clock: while playing with audio, the audio's own position is the time (so picture and sound
  // cannot drift apart); without audio, or if the browser refuses to play it, the wall clock.
  let time = 0; // seconds, the time on screen
  let playing = false;
  let audioClock = false;
  let wallOrigin = 0; // performance.now() at which the wall clock would read 0 s

  function currentTime() {
    if (!playing) return time;
    if (audioClock) return audio.currentTime;
    return (performance.now() - wallOrigin) / 1000;
  }

  function play() {
    if (time >= duration) time = 0;
    playing = true;
    wallOrigin = performance.now() - 1000 * time;
    audioClock = false;
    if (audio) {
      audio.currentTime = time;
      audio.play().then(
        () => { if (playing) audioClock = true; },
        () => {}, // refused (no output device, autoplay rules): keep the wall clock
      );
    }
    playButton.textContent = "Pause";
    requestAnimationFrame(tick);
  }

  function pause() {
    time = Math.min(currentTime(), duration);
    playing = false;
    audioClock = false;
    if (audio) audio.pause();
    playButton.textContent = "Play";
    draw();
  }

  function seek(seconds) {
    time = Math.min(Math.max(seconds, 0), duration);
    wallOrigin = performance.now() - 1000 * time;
    if (audio) audio.currentTime = time;
    draw();
  }

  function tick() {
    if (!playing) return;
    if (currentTime() >= duration) {
      time = duration;
      pause();
      return;
    }
    draw();
    requestAnimationFrame(tick);
  }

  // Points (count per frame) at time t, interpolated linearly between the two nearest frames.
  function interpolate(values, count, t) {
    const f = Math.min(Math.max(t * data.fps, 0), data.frames - 1);
    const k = Math.floor(f);
    const w = f - k;
    const next = Math.min(k + 1, data.frames - 1);
    const out = new Float32Array(count * 3);
    for (let i = 0; i < count * 3; i++) {
      out[i] = (1 - w) * values[k * count * 3 + i] + w * values[next * count * 3 + i];
    }
    return out;
  }

  function pose(t) {
    return interpolate(positions, joints, t);
  }

  // The mannequin: a stroke as wide as each bone is thick and a disc for the head, far parts first.
  function drawBody(project, focal, t, scale) {
    const p = pose(t);
    const q = interpolate(extra, extraCount, t);
    const screen = [];
    for (let j = 0; j < joints; j++) screen.push(project(p[3 * j], p[3 * j + 1], p[3 * j + 2]));
    for (let e = 0; e < extraCount; e++) screen.push(project(q[3 * e], q[3 * e + 1], q[3 * e + 2]));
    const parts = body.bones.map(([a, b], i) => ({ a, b, radius: body.radii[i], side: body.sides[i] }));
    if (body.head >= 0) parts.push({ a: body.head, b: body.head, radius: body.headRadius, side: 0 });
    const visible = parts.filter(({ a, b }) => screen[a] && screen[b]);
    visible.sort((u, v) => screen[v.a][2] + screen[v.b][2] - screen[u.a][2] - screen[u.b][2]);
    for (const { a, b, radius, side } of visible) {
      const depth = (screen[a][2] + screen[b][2]) / 2;
      const width = Math.max(scale, (2 * radius * focal) / depth);
      context.strokeStyle = bodyColours[side];
      context.fillStyle = bodyColours[side];
      if (a === b) {
        context.beginPath();
        context.arc(screen[a][0], screen[a][1], width / 2, 0, 2 * Math.PI);
        context.fill();
      } else {
        context.lineWidth = width;
        line(screen[a], screen[b]);
      }
    }
  }

  // Camera axes (right, up, backward) for a camera orbiting the target at azimuth yaw from +Z and
  // elevation pitch, Y up: the same construction as the video renderer's camera_basis.
  function cameraBasis() {
    const yaw = (camera.yaw * Math.PI) / 180;
    const pitch = (camera.pitch * Math.PI) / 180;
    const back = [Math.sin(yaw) * Math.cos(pitch), Math.sin(pitch), Math.cos(yaw) * Math.cos(pitch)];
    const right = [back[2], 0, -back[0]];
    const norm = Math.hypot(...right);
    right[0] /= norm;
    right[2] /= norm;
    const up = [
      back[1] * right[2] - back[2] * right[1],
      back[2] * right[0] - back[0] * right[2],
      back[0] * right[1] - back[1] * right[0],
    ];
    return [right, up, back];
  }

  // Pinhole projection: screen = centre + focal * (x, -y) / depth, depth measured from the camera.
  function projector(width, height) {
    const [right, up, back] = cameraBasis();
    const focal = height / 2 / Math.tan(fov / 2);
    return (x, y, z) => {
      const q = [x - target[0], y - target[1], z - target[2]];
      const depth = camera.distance - (back[0] * q[0] + back[1] * q[1] + back[2] * q[2]);
      if (depth < camera.distance * 0.01) return null; // behind or at the camera
      const s = focal / depth;
      return [
        width / 2 + s * (right[0] * q[0] + right[1] * q[1] + right[2] * q[2]),
        height / 2 - s * (up[0] * q[0] + up[1] * q[1] + up[2] * q[2]),
        depth,
      ];
    };
  }

  function line(a, b) {
    context.beginPath();
    context.moveTo(a[0], a[1]);
    context.lineTo(b[0], b[1]);
    context.stroke();
  }

  function draw() {
    const scale = window.devicePixelRatio || 1;
    const width = Math.max(1, Math.round(canvas.clientWidth * scale));
    const height = Math.max(1, Math.round(canvas.clientHeight * scale));
    if (canvas.width !== width || canvas.height !== height) {
      canvas.width = width;
      canvas.height = height;
    }
    context.fillStyle = "#f5f4ef";
    context.fillRect(0, 0, width, height);
    const project = projector(width, height);
    context.lineCap = "round";
    context.strokeStyle = "#d9d6ca";
    context.lineWidth = scale;
    for (const [x0, y0, z0, x1, y1, z1] of data.floor) {
      const a = project(x0, y0, z0);
      const b = project(x1, y1, z1);
      if (a && b) line(a, b);
    }
    time = Math.min(currentTime(), duration);
    if (body) {
      drawBody(project, height / 2 / Math.tan(fov / 2), time, scale);
      scrub.value = time;
      readout.value = `${time.toFixed(2)} / ${duration.toFixed(2)} s`;
      return;
    }
    const p = pose(time);
    const screen = [];
    for (let j = 0; j < joints; j++) screen.push(project(p[3 * j], p[3 * j + 1], p[3 * j + 2]));
    // Far bones first, so nearer limbs pass in front of the body.
    const visible = bones.filter(([c, q]) => screen[c] && screen[q]);
    visible.sort(([a, b], [c, d]) => screen[c][2] + screen[d][2] - screen[a][2] - screen[b][2]);
    context.lineWidth = 3.5 * scale * Math.min(width, height) / 640;
    for (const [child, parent] of visible) {
      context.strokeStyle = colours[data.sides[child]];
      line(screen[child], screen[parent]);
    }
    scrub.value = time;
    readout.value = `${time.toFixed(2)} / ${duration.toFixed(2)} s`;
  }

  playButton.addEventListener("click", () => (playing ? pause() : play()));
  scrub.addEventListener("input", () => seek(Number(scrub.value)));
  if (audio) audio.addEventListener("ended", () => { if (playing) { time = duration; pause(); } });
  document.addEventListener("keydown", (event) => {
    // A focused button already toggles on space by itself.
    if (event.code !== "Space" || event.target instanceof HTMLButtonElement) return;
    event.preventDefault();
    if (playing) pause();
    else play();
  });

  let drag = null;
  canvas.addEventListener("pointerdown", (event) => {
    drag = { x: event.clientX, y: event.clientY };
    canvas.setPointerCapture(event.pointerId);
  });
  canvas.addEventListener("pointermove", (event) => {
    if (!drag) return;
    camera.yaw -= 0.4 * (event.clientX - drag.x);
    camera.pitch = Math.min(85, Math.max(-85, camera.pitch + 0.4 * (event.clientY - drag.y)));
    drag = { x: event.clientX, y: event.clientY };
    if (!playing) draw();
  });
  canvas.addEventListener("pointerup", () => { drag = null; });
  canvas.addEventListener("wheel", (event) => {
    event.preventDefault();
    camera.distance = Math.min(20 * home.distance, Math.max(0.05 * home.distance,
      camera.distance * Math.exp(0.001 * event.deltaY)));
    if (!playing) draw();
  }, { passive: false });
  canvas.addEventListener("dblclick", () => {
    Object.assign(camera, home);
    if (!playing) draw();
  });
  new ResizeObserver(() => { if (!playing) draw(); }).observe(canvas);
  draw();
})();

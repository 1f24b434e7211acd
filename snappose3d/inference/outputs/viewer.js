// The snappose3d viewer page script, inlined into each page by viewer.py. It reads the
// document that viewer.py embeds (#snappose3d-doc: 2D in px, 3D in integer mm, camera frame
// x right, y down, z forward; the world frame's rotation and camera position, where there is
// one) and the frames (#frame-<i>: JPEG data URIs), and draws with
// the plain canvas API: no library, no network.
"use strict";
(() => {
  const $ = (id) => document.getElementById(id);
  const doc = JSON.parse($("snappose3d-doc").textContent);
  const sk = doc.skeleton, N = doc.frames.length;
  const view2d = $("view2d"), view3d = $("view3d"), slider = $("slider"), play = $("play");
  const showHyp = $("show-hypotheses"), legend = $("legend");
  // The smoothed poses (and roots) where the document has them and the switch is on, else the lifted ones.
  const showSmooth = $("show-smoothed");
  const smoothing = () => Boolean(showSmooth && showSmooth.checked);
  const poseOf = (p, smooth) => (smooth && p.pose_3d_smoothed ? p.pose_3d_smoothed : p.pose_3d);
  const rootOf = (p, smooth) => (smooth && p.root_smoothed ? p.root_smoothed : p.root);
  const DIMMED = 0.45; // the 2D of a person not lifted
  const BG3D = "#fafafa", GRID = "#d4d4d4", AXIS = "#a8a8a8", JOINT = "#222";
  const boneColour = sk.bones.map(([, c]) =>
    sk.right.includes(c) ? sk.colours.right : sk.left.includes(c) ? sk.colours.left : sk.colours.centre);
  const HEAD = sk.joint_names.indexOf("head");
  let current = 0, timer = null;

  // Frames are decoded lazily by the browser; a frame whose image arrives later is redrawn then.
  const images = doc.frames.map((f, i) => {
    const el = $("frame-" + i);
    if (!el) return null;
    const im = new Image();
    im.onload = () => { if (i === current) draw2d(); };
    im.src = el.textContent.trim();
    return im;
  });

  // Spread colours: viridis without its pale yellow end, which a light background would swallow;
  // the scale ends at a round number of mm above the document's largest spread, the same for all frames.
  const STOPS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [173, 220, 48]];
  const colour = (t) => {
    const x = Math.min(1, Math.max(0, t)) * (STOPS.length - 1), i = Math.min(STOPS.length - 2, Math.floor(x));
    const u = x - i, c = STOPS[i].map((v, k) => Math.round(v + (STOPS[i + 1][k] - v) * u));
    return `rgb(${c[0]},${c[1]},${c[2]})`;
  };
  // (reduce, not Math.max(...a): a long video has more values than a call takes arguments)
  const maximum = (a) => a.reduce((m, v) => (v > m ? v : m), 0);
  const lifted = doc.frames.flatMap((f) => f.people.filter((p) => p.pose_3d));
  const ROUND_MM = [10, 15, 20, 30, 50, 75, 100, 150, 200, 300, 500, 750, 1000, 2000, 5000];
  const widest = maximum(lifted.map((p) => maximum(p.joint_std || [])));
  const stdMax = ROUND_MM.find((m) => m >= widest) || 10000;
  // People stand where the lifter put them in the camera frame (their root_camera) when every
  // lifted person has one, else side by side 1 m apart in track order (as figures.py, which
  // orders by box; people without a track last, left to right in the image). Where the document
  // has a world frame (doc.world: the floor at height 0, z up) and the people are placed, they
  // are drawn in it, on the floor where it was found. The view is centred on the document's
  // median root (horizontally only in the world frame), so that a video does not jump.
  const cameraSpace = lifted.length > 0 && lifted.every((p) => p.root);
  const inWorld = Boolean(doc.world) && cameraSpace;
  const median = (a) => { const b = [...a].sort((u, v) => u - v); return b.length ? b[Math.floor(b.length / 2)] : 0; };
  const add = (a, b) => a.map((v, k) => v + b[k]);
  // A camera-frame point (mm) in the 3D view's axes (m; x right, y up, z away from the default
  // viewpoint): the camera frame with y flipped up, or the world frame's (x, z, y).
  function view(q) {
    if (!inWorld) return [q[0] / 1000, -q[1] / 1000, q[2] / 1000];
    const w = doc.world.rotation.map((row, i) => (row[0] * q[0] + row[1] * q[1] + row[2] * q[2]) / 1000 +
      doc.world.position[i]);
    return [w[0], w[2], w[1]];
  }
  const centre = cameraSpace ? [0, 1, 2].map((k) => median(lifted.map((p) => view(p.root)[k]))) : [0, 0, 0];
  if (inWorld) centre[1] = 0; // the floor stays at height 0
  function placed(frame, smooth) {
    const people = frame.people.map((p, n) => ({ p, n })).filter(({ p }) => p.pose_3d);
    people.sort((a, b) => (a.p.track ?? 1e9) - (b.p.track ?? 1e9) || (a.p.box?.[0] ?? 0) - (b.p.box?.[0] ?? 0));
    return people.map((e, i) => {
      const r = rootOf(e.p, smooth);
      // at: a root-relative joint (mm, camera frame) where the view draws it
      const at = cameraSpace ? (q) => view(add(q, r)).map((v, k) => v - centre[k])
        : (q) => add(view(q), [i - (people.length - 1) / 2, 0, 0]);
      return { ...e, pose: poseOf(e.p, smooth), at };
    });
  }
  // One floor and one grid for the whole document (from the lifted poses, so that switching
  // to the smoothed ones moves nothing else): the world frame's floor at height 0, else the
  // floor at the median lowest joint; the grid wide and deep enough for every person placed.
  const spots = doc.frames.flatMap((f) => placed(f, false).map((e) => e.at([0, 0, 0])));
  const lowest = doc.frames.flatMap((f) => placed(f, false).map((e) => Math.min(...e.p.pose_3d.map((q) => e.at(q)[1]))));
  const floorY = inWorld ? 0 : lowest.length ? median(lowest) : -0.9;
  const rootY = spots.length ? median(spots.map((v) => v[1])) : 0;
  // The camera itself, in the world frame: where the floor says it stands (the grid reaches it).
  const cameraAt = inWorld ? view([0, 0, 0]).map((v, k) => v - centre[k]) : null;
  const extent = (points, k) => Math.max(1, maximum(points.map((v) => Math.abs(v[k]))) + 0.75);
  const reach = cameraAt ? [...spots, cameraAt] : spots;
  const half = extent(reach, 0), deep = extent(reach, 2);
  // A person's number: their track, as in the pictures and the motion files' names (else their place in the frame).
  const label = (p, n) => String(p.track ?? n);

  // Canvases are sized in CSS px and drawn at the device's pixel ratio, so lines stay sharp.
  function fit(canvas, w, h) {
    const r = window.devicePixelRatio || 1;
    canvas.style.width = `${Math.round(w)}px`;
    canvas.style.height = `${Math.round(h)}px`;
    canvas.width = Math.round(w * r);
    canvas.height = Math.round(h * r);
  }
  function context(canvas) {
    const ctx = canvas.getContext("2d"), r = canvas.width / parseFloat(canvas.style.width);
    ctx.setTransform(r, 0, 0, r, 0, 0);
    return [ctx, canvas.width / r, canvas.height / r];
  }
  function layout() {
    const top = document.querySelector("header").offsetHeight;
    const H = Math.max(240, Math.min(760, window.innerHeight - top - 60));
    const W = Math.max(480, window.innerWidth - 40);
    const [w, h] = doc.frames[current]?.size || [1, 1];
    const s = Math.min(H / h, (0.5 * W) / w);
    fit(view2d, w * s, h * s);
    fit(view3d, Math.max(240, Math.min(W - w * s - 12, 1.5 * H)), H);
  }

  // ---- 2D: the frame (or a blank canvas) with each person's visible joints and bones.
  function draw2d() {
    const f = doc.frames[current];
    if (!f) return;
    const [ctx, W, H] = context(view2d), s = W / f.size[0], im = images[current];
    ctx.fillStyle = "#e6e6e6";
    ctx.fillRect(0, 0, W, H);
    if (im && im.complete && im.naturalWidth) ctx.drawImage(im, 0, 0, W, H);
    document.body.dataset.image = !im ? "none" : im.complete && im.naturalWidth ? "drawn" : "loading";
    ctx.lineCap = "round";
    f.people.forEach((p, n) => {
      const ok = (j) => p.visible[j] && p.keypoints_2d[j] && p.keypoints_2d[j][0] !== null && p.keypoints_2d[j][1] !== null;
      const xy = (j) => [p.keypoints_2d[j][0] * s, p.keypoints_2d[j][1] * s];
      ctx.globalAlpha = p.pose_3d ? 1 : DIMMED;
      ctx.lineWidth = 3;
      sk.bones.forEach(([a, b], k) => {
        if (!ok(a) || !ok(b)) return;
        ctx.strokeStyle = boneColour[k];
        ctx.beginPath(); ctx.moveTo(...xy(a)); ctx.lineTo(...xy(b)); ctx.stroke();
      });
      ctx.fillStyle = JOINT;
      p.keypoints_2d.forEach((_, j) => {
        if (ok(j)) { ctx.beginPath(); ctx.arc(...xy(j), 2.5, 0, 2 * Math.PI); ctx.fill(); }
      });
      ctx.globalAlpha = 1;
      if (p.box) tag(ctx, p.pose_3d ? label(p, n) : `${label(p, n)} ${doc.not_lifted_mark}`, p.box[0] * s, p.box[1] * s);
    });
  }
  function tag(ctx, text, x, y) {
    ctx.font = "bold 14px system-ui, sans-serif";
    const w = ctx.measureText(text).width + 8;
    ctx.fillStyle = "rgba(0,0,0,0.6)";
    ctx.fillRect(x, y - 20, w, 20);
    ctx.fillStyle = "#fff";
    ctx.fillText(text, x + 4, y - 5);
  }

  // ---- 3D: an orbit camera around the group (yaw about the vertical, pitch above the
  // horizon) with a pinhole projection, in the view's axes (view(): y up) with the people placed (at).
  // Framed on the middle of everyone placed, far enough back for the widest and deepest spread.
  const mid = (k) => (spots.length ? (spots.reduce((m, v) => Math.min(m, v[k]), Infinity) +
    spots.reduce((m, v) => Math.max(m, v[k]), -Infinity)) / 2 : 0);
  const DEFAULT = { yaw: cameraSpace ? -0.15 : -0.45, pitch: 0.3, dist: 1.8 * Math.max(extent(spots, 0), extent(spots, 2)) + 1.3 };
  const cam = { ...DEFAULT };
  const target = [mid(0), (floorY + rootY) / 2 + 0.4, mid(2)];
  function projector(W, H) {
    const cy = Math.cos(cam.yaw), sy = Math.sin(cam.yaw), cp = Math.cos(cam.pitch), sp = Math.sin(cam.pitch);
    const f = 0.9 * Math.min(W, 1.3 * H);
    return (X, Y, Z) => {
      X -= target[0]; Y -= target[1]; Z -= target[2];
      const x1 = X * cy - Z * sy, z1 = X * sy + Z * cy;
      const y2 = Y * cp + z1 * sp, d = z1 * cp - Y * sp + cam.dist;
      return d > 0.05 ? [W / 2 + (f * x1) / d, H / 2 - (f * y2) / d, d] : null;
    };
  }

  function draw3d() {
    const [ctx, W, H] = context(view3d), P = projector(W, H), f = doc.frames[current];
    ctx.fillStyle = BG3D;
    ctx.fillRect(0, 0, W, H);
    const line = (a, b) => { if (a && b) { ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke(); } };
    ctx.lineWidth = 1;
    // The floor under everyone placed, lines at 0.5 m.
    const gridLine = (g, a, b) => { ctx.strokeStyle = Math.abs(g) < 1e-9 ? AXIS : GRID; line(P(...a), P(...b)); };
    for (let g = -half; g <= half + 1e-9; g += 0.5) gridLine(g, [g, floorY, -deep], [g, floorY, deep]);
    for (let g = -deep; g <= deep + 1e-9; g += 0.5) gridLine(g, [-half, floorY, g], [half, floorY, g]);
    if (cameraAt) { // the camera: a mark at its place, a line down to the floor
      ctx.strokeStyle = AXIS;
      line(P(...cameraAt), P(cameraAt[0], floorY, cameraAt[2]));
      const c = P(...cameraAt);
      if (c) {
        ctx.fillStyle = AXIS;
        ctx.font = "12px system-ui, sans-serif";
        ctx.fillRect(c[0] - 4, c[1] - 3, 8, 6);
        ctx.fillText("camera", c[0] + 6, c[1] + 4);
      }
    }
    if (!f) return;
    const smooth = smoothing(), people = placed(f, smooth);
    if (showHyp.checked) {
      ctx.globalAlpha = 0.7;
      for (const { p, pose, at } of people) {
        // Around the pose drawn: a smoothed pose takes the frame's hypotheses along.
        const moved = (q, j) => q.map((v, k) => v + pose[j][k] - p.pose_3d[j][k]);
        (p.hypotheses || []).forEach((hyp) => hyp.forEach((q, j) => {
          const s = P(...at(moved(q, j)));
          if (!s) return;
          ctx.fillStyle = colour((p.joint_std?.[j] ?? 0) / stdMax);
          ctx.beginPath(); ctx.arc(s[0], s[1], 1.8, 0, 2 * Math.PI); ctx.fill();
        }));
      }
      ctx.globalAlpha = 1;
    }
    // Bones far to near (painter's order), then the joints and the labels on top.
    const bones = [];
    for (const { pose, at } of people) {
      const pts = pose.map((q) => P(...at(q)));
      sk.bones.forEach(([a, b], k) => { if (pts[a] && pts[b]) bones.push([pts[a], pts[b], boneColour[k]]); });
    }
    bones.sort((u, v) => v[0][2] + v[1][2] - u[0][2] - u[1][2]);
    ctx.lineWidth = 3;
    ctx.lineCap = "round";
    for (const [a, b, c] of bones) { ctx.strokeStyle = c; line(a, b); }
    for (const { p, n, pose, at } of people) {
      ctx.fillStyle = JOINT;
      for (const q of pose) {
        const s = P(...at(q));
        if (s) { ctx.beginPath(); ctx.arc(s[0], s[1], 2.5, 0, 2 * Math.PI); ctx.fill(); }
      }
      const h = P(...at(pose[HEAD]));
      if (h) tag(ctx, label(p, n), h[0] + 6, h[1] - 6);
    }
    ctx.fillStyle = "#666";
    ctx.font = "12px system-ui, sans-serif";
    const frameName = inWorld ? `world frame, the floor found at height 0 (camera ${doc.world.height.toFixed(2)} m up, ` +
      `pitched ${doc.world.pitch_deg.toFixed(1)} deg)` : cameraSpace ? "camera space, centred on the median root, y up"
      : "root-relative, side by side, y up";
    ctx.fillText(`${smooth ? "smoothed, " : ""}${frameName}; grid 0.5 m; ${people.length} of ${f.people.length} lifted`,
      8, H - 8);
  }

  function drawLegend() {
    const ctx = legend.getContext("2d"), W = legend.width, x0 = 8, x1 = W - 16;
    ctx.clearRect(0, 0, W, legend.height);
    ctx.globalAlpha = showHyp.checked ? 1 : 0.35;
    for (let x = x0; x < x1; x++) { ctx.fillStyle = colour((x - x0) / (x1 - x0)); ctx.fillRect(x, 2, 1, 10); }
    ctx.fillStyle = "#333";
    ctx.font = "11px system-ui, sans-serif";
    ctx.textAlign = "center";
    [0, 0.5, 1].forEach((t) => ctx.fillText(String(Math.round(t * stdMax)), x0 + t * (x1 - x0), 24));
    ctx.fillText("joint std (mm)", (x0 + x1) / 2, 36);
    ctx.textAlign = "left";
    ctx.globalAlpha = 1;
  }

  function show(i) {
    current = Math.max(0, Math.min(N - 1, i));
    const f = doc.frames[current];
    slider.value = String(current);
    $("frame-index").textContent = f ? String(f.index) : "-";
    $("frame-info").textContent = !f ? "(no frames)" : (N > 1 ? `(${current + 1} of ${N})` : "") +
      (f.time_s !== null && f.time_s !== undefined ? ` ${f.time_s.toFixed(2)} s` : "") + ` ${f.name}`;
    const notes = !f ? [] : f.people.length === 0 ? ["no person found"] :
      f.people.map((p, n) => (p.note ? `${label(p, n)}: ${p.note}` : null)).filter(Boolean);
    $("notes").textContent = notes.join("; ");
    const [w, h] = f?.size || [1, 1];
    if (Math.abs(view2d.width / view2d.height - w / h) > 0.01) layout();
    draw2d();
    draw3d();
  }

  function stop() {
    clearInterval(timer);
    timer = null;
    play.textContent = "play";
  }
  if (doc.kind === "video" || N > 1) {
    $("player").hidden = false;
    slider.max = String(Math.max(0, N - 1));
    slider.addEventListener("input", () => show(Number(slider.value)));
    play.addEventListener("click", () => {
      if (timer) return stop();
      if (current === N - 1) show(0);
      timer = setInterval(() => show((current + 1) % N), 1000 / doc.fps);
      play.textContent = "pause";
    });
  }
  showHyp.addEventListener("change", () => { drawLegend(); draw3d(); });
  if (showSmooth) showSmooth.addEventListener("change", () => draw3d());

  // Drag rotates (pointer events: mouse, pen and touch alike), the wheel zooms.
  let drag = null;
  view3d.addEventListener("pointerdown", (e) => { drag = [e.clientX, e.clientY]; view3d.setPointerCapture(e.pointerId); });
  view3d.addEventListener("pointermove", (e) => {
    if (!drag) return;
    cam.yaw += (e.clientX - drag[0]) * 0.01;
    cam.pitch = Math.max(-1.5, Math.min(1.5, cam.pitch + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY];
    draw3d();
  });
  const release = () => { drag = null; };
  view3d.addEventListener("pointerup", release);
  view3d.addEventListener("pointercancel", release);
  view3d.addEventListener("wheel", (e) => {
    e.preventDefault(); // zoom the view, not scroll the page
    cam.dist = Math.max(0.5, Math.min(50, cam.dist * Math.exp(e.deltaY * 0.001)));
    draw3d();
  }, { passive: false });
  view3d.addEventListener("dblclick", () => { Object.assign(cam, DEFAULT); draw3d(); });
  window.addEventListener("resize", () => { layout(); draw2d(); draw3d(); });

  layout();
  drawLegend();
  show(0);
})();

// The viewer page: one TwinConnection, one TwinScene, and the control panel.
// window.grasplookViewer exposes the live objects for debugging and for tests/web/.
//
// /?mode=camera is the study's camera condition: the chosen video streams side by side
// (?cameras=wrist,isometric; default every camera of the server), no 3D scene. The normal
// view keeps one stream (the first camera unless another is picked) in its panel. Both show
// each stream's age (capture on the server to now, on the server's clock).

import { TwinConnection, defaultTwinUrl } from "./connection.js";
import { linkFrames, positionOf, tcp2base } from "./kinematics.js";

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(window.location.search);
const cameraMode = params.get("mode") === "camera";
const xrMode = params.get("mode") === "xr";   // the headset's page: the scene and the Enter VR button
document.body.dataset.mode = cameraMode ? "camera" : xrMode ? "xr" : "twin";
const twin = new TwinConnection(defaultTwinUrl(window.location));
let scene = null;
let xr = null;
let sceneError = null;
let objectLabel = (obj) => `${obj.class} ${obj.score}`;
let classColors = {};
if (!cameraMode) {
  try {
    const module = await import("./scene.js");   // fails if the vendored three.js is missing
    objectLabel = module.objectLabel;
    classColors = module.CLASS_COLORS;
    scene = new module.TwinScene($("view"));      // throws without WebGL
    xr = await setUpXr(scene);
  } catch (err) {
    sceneError = String(err);
    console.error("3D view unavailable:", err);
    $("webgl-error").hidden = false;
  }
}

window.grasplookViewer = {
  twin, scene, xr, sceneError, fk: { linkFrames, positionOf, tcp2base },
  lastReply: null, replies: [], cameraMode,
  cameraFrames: {},   // camera id -> frames shown
  cameraAges: {},     // camera id -> age of the frame shown when last checked, s
  cameraRates: {},    // camera id -> frames per second arriving (the last 2 s)
};

// ---- connection status, RTT, rate ------------------------------------------------

twin.addEventListener("status", (event) => {
  $("conn").dataset.state = event.detail;
  $("conn-text").textContent = event.detail;
});
twin.addEventListener("rtt", (event) => {
  $("rtt").textContent = `${(event.detail * 1000).toFixed(1)} ms`;
});
twin.addEventListener("hello", (event) => {
  const hello = event.detail;
  $("robot-model").textContent = `${hello.robot_model} · ${hello.server || ""}`;
  if (scene) scene.configure(hello);
  if (xr) xr.configure(hello);
  configureCameras(hello.cameras || []);
  const control = hello.control || {};
  $("token").placeholder = control.token_required ? "required for scale, locks, mode, engage" : "not needed (no token configured)";
});

let latestState = null;
twin.addEventListener("state", (event) => {
  latestState = event.detail;
  if (scene) scene.update(latestState);   // cheap: matrices only; drawing happens per animation frame
});

let lastCount = 0, lastRateT = performance.now();
setInterval(() => {
  const now = performance.now();
  const rate = (twin.statesReceived - lastCount) / ((now - lastRateT) / 1000);
  lastCount = twin.statesReceived; lastRateT = now;
  $("rate").textContent = twin.status === "connected" ? `${rate.toFixed(0)} Hz` : "–";
  $("dropped").textContent = String(twin.droppedStates);
  if (latestState) renderPanel(latestState);
  renderAges();
}, 250);

// ---- panel (4 Hz: DOM work is kept off the 50 Hz path) ------------------------------

let editingUntil = 0;   // after a user edit, do not overwrite the controls for a moment
function renderPanel(state) {
  const robot = state.robot || {}, teleop = state.teleop || {};
  $("robot-status").textContent = robot.connected
    ? `${robot.mode || "?"} / ${robot.safety || "?"} · gripper ${Math.round((robot.gripper || 0) * 100)}%`
    : "robot disconnected";
  const hold = teleop.hold_reason ? ` · hold: ${teleop.hold_reason}` : "";
  $("teleop-status").textContent =
    `${teleop.engaged ? "ENGAGED" : "not engaged"} · scale ${teleop.scale} · locks [${(teleop.locks || []).join(", ")}]${hold}`;
  $("teleop-status").dataset.engaged = String(Boolean(teleop.engaged));
  renderFollowBanner(teleop);
  if (performance.now() > editingUntil) {
    if (teleop.scale !== undefined) $("scale").value = String(teleop.scale);
    if (teleop.mode) $("mode").value = teleop.mode;
    for (const box of $("locks").querySelectorAll("input")) box.checked = (teleop.locks || []).includes(box.value);
  }
  const list = $("objects");
  const items = (state.objects || []).map((obj) => {
    const li = document.createElement("li");
    li.dataset.class = obj.class;
    li.dataset.id = String(obj.id);
    li.dataset.visible = String(obj.visible !== false);
    li.dataset.stale = String(Boolean(obj.stale));
    if (obj.visible === false || obj.stale) li.style.opacity = obj.visible === false ? "0.45" : "0.7";
    li.textContent = objectLabel(obj);
    if (obj.class in classColors) li.style.borderLeftColor = "#" + classColors[obj.class].toString(16).padStart(6, "0");
    return li;
  });
  list.replaceChildren(...items);
  const perception = state.perception;
  $("perception").textContent = perception && !perception.enabled ? `perception off: ${perception.reason || ""}` : "";
}

// Why the arm is not following the operator (teleop.limit), in the operator's words.
const LIMIT_TEXT = {
  singularity: "near a singularity",
  out_of_reach: "target out of reach",
  joint_limit: "joint limit",
  workspace: "target outside the workspace",
  speed: "catching up (speed limit)",
};
// Why the arm stopped when the operator did not let go (docs/protocol.md, hold_reason).
const HOLD_TEXT = {
  host_stall: "this machine was paused by its host (a VM on shared CPUs) — the arm was stopped",
  haptic_stale: "no input from the haptic device",
  source_change: "another haptic sender took over",
  robot_disconnected: "robot link down",
  robot_safety_stop: "robot safety stop",
  program_not_ready: "robot program not running",
  stop_command: "stopped from the twin",
};
function renderFollowBanner(teleop) {
  const banner = $("follow-banner");
  const held = !teleop.engaged && HOLD_TEXT[teleop.hold_reason];
  const visible = (Boolean(teleop.engaged) && teleop.following === false) || Boolean(held);
  banner.hidden = !visible;
  banner.dataset.limit = visible && !held ? String(teleop.limit || "") : "";
  banner.dataset.hold = held ? String(teleop.hold_reason) : "";
  if (held) {
    banner.textContent = `Disengaged: ${held} · release and press the engage button to continue`;
  } else if (visible) {
    const why = LIMIT_TEXT[teleop.limit] || teleop.limit || "not following";
    const cm = ((teleop.following_error_m || 0) * 100).toFixed(1);
    banner.textContent = `Arm not following: ${why} · ${cm} cm from your target`;
  }
}

// ---- cameras (docs/protocol.md, video frames) ------------------------------------

const shown = new Map();   // camera id -> {img, age, frame, url}: where each stream is drawn

function show(id, frame) {
  const target = shown.get(id);
  if (!target) return;
  const url = URL.createObjectURL(frame.jpeg);
  target.img.src = url;
  target.img.hidden = false;
  if (target.url) URL.revokeObjectURL(target.url);
  target.url = url;
  target.frame = frame;
  target.arrivals = (target.arrivals || []).filter((ms) => frame.receivedMs - ms < 2000);
  target.arrivals.push(frame.receivedMs);   // the last 2 s: the stream's rate as it arrives here
  window.grasplookViewer.cameraFrames[id] = (window.grasplookViewer.cameraFrames[id] || 0) + 1;
}

// Each stream's age and arrival rate: on a narrow link the video gives way (fewer frames, older)
// while the twin keeps its rate and age (docs/protocol.md, video frames).
function renderAges() {
  const nowMs = performance.now();
  for (const [id, target] of shown) {
    const age = target.frame ? twin.frameAgeS(target.frame) : null;
    if (age !== null) window.grasplookViewer.cameraAges[id] = age;
    const recent = (target.arrivals || []).filter((ms) => nowMs - ms < 2000);
    const fps = recent.length / 2;
    if (age !== null) window.grasplookViewer.cameraRates[id] = fps;
    target.age.textContent = age === null ? "–" : `${fps.toFixed(1)} fps · ${Math.max(0, age * 1000).toFixed(0)} ms`;
  }
}

function configureCameras(cameras) {
  if (cameraMode) {
    const wanted = params.get("cameras") ? params.get("cameras").split(",") : cameras.map((c) => c.id);
    const tiles = wanted.map((id) => {
      const info = cameras.find((c) => c.id === id);
      const tile = document.createElement("figure");
      tile.className = "camera-tile";
      tile.dataset.camera = id;
      const img = document.createElement("img");
      img.alt = info ? info.name : id;
      img.hidden = true;
      const caption = document.createElement("figcaption");
      const name = document.createElement("span");
      name.textContent = info ? `${info.name} (${info.width}×${info.height}, ${info.fps} fps)` : id;
      const age = document.createElement("span");
      age.className = "age";
      age.textContent = "–";
      caption.append(name, age);
      tile.append(img, caption);
      if (!info || !info.available) {
        const reason = document.createElement("p");
        reason.className = "reason";
        reason.textContent = info ? `unavailable: ${info.reason || "no frames yet"}` : `no camera "${id}" on this server`;
        tile.append(reason);
      }
      shown.set(id, { img, age, frame: null, url: null });
      if (info && !twin.wantCameras.has(id)) twin.setCamera(true, id);   // re-sent by the connection after a reconnect
      return tile;
    });
    $("camera-grid").replaceChildren(...tiles);
    $("camera-grid").hidden = false;
    return;
  }
  const select = $("camera-select");
  const previous = select.value;
  select.replaceChildren(...cameras.map((c) => {
    const option = document.createElement("option");
    option.value = c.id;
    option.textContent = c.available ? c.name : `${c.name} (unavailable)`;
    return option;
  }));
  if (cameras.some((c) => c.id === previous)) select.value = previous;
  select.hidden = cameras.length < 2;
}

function panelCamera() {
  return $("camera-select").value || null;   // null: the first camera (a server without hello.cameras)
}

if (!cameraMode) shown.set("panel", { img: $("camera"), age: $("camera-age"), frame: null, url: null });

twin.addEventListener("frame", (event) => {
  const frame = event.detail;
  if (cameraMode) { show(frame.id, frame); return; }
  const wanted = panelCamera();
  if (wanted !== null && frame.id !== wanted) return;
  if (xr && xr.presenting) xr.showFrame(frame, twin.frameAgeS(frame));   // the panel in the VR scene
  if (!$("camera-enabled").checked) return;
  show("panel", frame);
  $("camera-none").hidden = true;
});
$("camera-enabled").addEventListener("change", async (event) => {
  const enabled = event.target.checked;
  if (!enabled) { $("camera").hidden = true; $("camera-none").hidden = false; }
  showReply(await twin.setCamera(enabled, panelCamera()));
});
$("camera-select").addEventListener("change", async () => {
  if (!$("camera-enabled").checked) return;
  for (const camera of [...twin.wantCameras]) if (camera !== panelCamera()) twin.setCamera(false, camera);
  showReply(await twin.setCamera(true, panelCamera()));
});

// ---- commands --------------------------------------------------------------------

function showReply(reply) {
  window.grasplookViewer.lastReply = reply;
  window.grasplookViewer.replies.push(reply);
  const text = reply.type === "ack" ? `ok: ${reply.command || ""}` : `${reply.code}: ${reply.message || ""}`;
  $("reply").textContent = text;
  $("reply").dataset.type = reply.type;
}

async function send(name, fields = {}) {
  editingUntil = performance.now() + 1500;
  showReply(await twin.command(name, fields, $("token").value));
}

$("stop").addEventListener("click", () => send("stop"));
document.addEventListener("keydown", (event) => {
  if (event.key === "Escape") send("stop");
});
$("engage").addEventListener("click", () => send("engage"));
$("disengage").addEventListener("click", () => send("disengage"));
$("scale").addEventListener("change", (event) => send("set_scale", { value: Number(event.target.value) }));
$("mode").addEventListener("change", (event) => send("set_mode", { value: event.target.value }));
$("locks").addEventListener("change", () => {
  const axes = [...$("locks").querySelectorAll("input:checked")].map((box) => box.value);
  send("set_locks", { axes });
});

// ---- VR (xr.js, docs/xr.md) ------------------------------------------------------

async function setUpXr(twinScene) {
  const module = await import("./xr.js");
  const view = new module.XrView(twinScene, twin);
  const button = $("enter-vr");
  let reason = module.xrUnavailableReason();
  if (reason === null && !(await navigator.xr.isSessionSupported("immersive-vr"))) {
    reason = "no VR headset: this browser's WebXR offers no immersive-vr session";
  }
  $("xr-reason").textContent = reason || "";
  button.disabled = reason !== null;
  button.title = reason || "show the twin in the headset";
  view.addEventListener("change", () => { button.textContent = view.presenting ? "Exit VR" : "Enter VR"; });
  button.addEventListener("click", async () => {
    try {
      if (view.presenting) { view.stop(); return; }
      await view.start();
      if (!twin.wantCameras.has(panelCamera())) twin.setCamera(true, panelCamera());   // the VR camera panel
    } catch (err) {
      $("xr-reason").textContent = `VR session failed: ${err}`;
    }
  });
  $("xr-drive").addEventListener("change", async (event) => {
    showReply(await view.setDrive(event.target.checked, $("token").value));
    event.target.checked = view.drive;
  });
  return view;
}

twin.start();

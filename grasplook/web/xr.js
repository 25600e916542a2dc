// The VR view (docs/xr.md): the TwinScene in an immersive WebXR session, and the headset's
// controller as the input device (twin xr_input, docs/protocol.md).
//
// Frames: the twin is drawn in the robot base frame (Z up) inside scene.world. In VR that group
// carries base -> WebXR local-floor (Y up, -Z forward): p_xr = Rx(-90°) (p_base - standing), where
// `standing` is hello.viewer.standing_offset_m plus the operator's thumbstick moves, so
// x_xr = x_b - sx, y_xr = z_b - sz, z_xr = -(y_b - sy). A controller pose goes back through the inverse.
//
// Controller: right grip (squeeze) = dead-man, right trigger = gripper, A = home view, B = STOP,
// right thumbstick press = put the camera panel in front of the controller, left thumbstick = walk.

import {
  BoxGeometry, CanvasTexture, CylinderGeometry, Group, Matrix4, Mesh, MeshBasicMaterial, MeshStandardMaterial,
  Sprite, SpriteMaterial, Vector3,
} from "./vendor/three.bundle.min.js";

const WALK_M_S = 0.8;
const BUTTON = { trigger: 0, squeeze: 1, thumbstick: 3, a: 4, b: 5 };   // xr-standard gamepad mapping

export function xrUnavailableReason(win = window) {
  if (!win.isSecureContext) {
    return `VR needs a secure origin and ${win.location.origin} is not one: serve HTTPS ([twin] tls_cert, ` +
      "grasplook tls make-cert) or use http://localhost over USB (adb reverse tcp:8765 tcp:8765); see docs/xr.md";
  }
  if (!win.navigator.xr) return "this browser has no WebXR (navigator.xr): use the headset's browser";
  return null;
}

export class XrView extends EventTarget {
  constructor(scene, twin) {
    super();
    this.scene = scene;
    this.twin = twin;
    this.session = null;
    this.presenting = false;
    this.xrFrames = 0;
    this.standing = [0, -0.7, 0];
    this.walk = [0, 0];               // the operator's thumbstick moves, base x/y, m
    this.drive = false;               // stream the right controller as xr_input
    this.seq = 0;
    this.sent = 0;
    this.lastFeedback = null;
    this.lastError = null;
    this.controllerBase = null;       // the right grip, base frame, m (last XR frame)
    this._buttons = {};
    this._lastT = null;
    this._flat = null;
    this.renderer = scene.renderer;
    this.renderer.xr.enabled = true;
    this.controllerMeshes = [0, 1].map(() => this._controllerMesh());
    for (const mesh of this.controllerMeshes) scene.scene.add(mesh);
    this.panel = this._makePanel();
    scene.world.add(this.panel.mesh);
    this.status = this._makeStatus();
    scene.world.add(this.status.sprite);
    twin.addEventListener("xr_feedback", (event) => { this.lastFeedback = event.detail; this._vibrate(event.detail); });
    twin.addEventListener("error", (event) => { this.lastError = event.detail; });
  }

  configure(hello) {
    const offset = hello.viewer && hello.viewer.standing_offset_m;
    if (Array.isArray(offset) && offset.length === 3) this.standing = offset.slice();
    this._place();
  }

  // base -> local-floor for the group holding the twin.
  _place() {
    const [sx, sy, sz] = [this.standing[0] + this.walk[0], this.standing[1] + this.walk[1], this.standing[2]];
    const m = this.presenting
      ? new Matrix4().set(1, 0, 0, -sx, 0, 0, 1, -sz, 0, -1, 0, sy, 0, 0, 0, 1)
      : new Matrix4();
    this.scene.world.matrixAutoUpdate = false;
    this.scene.world.matrix.copy(m);
    this.scene.world.updateMatrixWorld(true);
    // the camera board and the status line are the headset's: not drawn in the flat view
    this.panel.mesh.visible = Boolean(this.presenting);
    this.status.sprite.visible = Boolean(this.presenting);
  }

  xrToBase(p) {
    const v = new Vector3(...p).applyMatrix4(this.scene.world.matrix.clone().invert());
    return [v.x, v.y, v.z];
  }

  baseOf(object3d) {   // an object's position in the base frame (whatever the world transform)
    const v = object3d.getWorldPosition(new Vector3());
    return this.xrToBase([v.x, v.y, v.z]);
  }

  async start() {
    const session = await navigator.xr.requestSession("immersive-vr", { optionalFeatures: ["local-floor"] });
    const s = this.scene;
    this._flat = { position: s.camera.position.clone(), quaternion: s.camera.quaternion.clone(),
      up: s.camera.up.clone(), target: s.controls.target.clone(), fov: s.camera.fov, aspect: s.camera.aspect };
    this.renderer.xr.setReferenceSpaceType("local-floor");
    await this.renderer.xr.setSession(session);
    this.session = session;
    this.presenting = s.presenting = true;
    this._place();
    session.addEventListener("end", () => this._ended());
    this.renderer.setAnimationLoop((t, frame) => this._frame(t, frame));
    this.dispatchEvent(new CustomEvent("change"));
  }

  stop() {
    if (this.session) this.session.end();
  }

  _ended() {
    this.renderer.setAnimationLoop(null);
    this.session = null;
    this.presenting = this.scene.presenting = false;
    if (this.drive) this.setDrive(false);
    this._place();
    const s = this.scene, flat = this._flat;   // three moved the camera to the headset's pose: put it back
    if (flat) {
      s.camera.position.copy(flat.position); s.camera.quaternion.copy(flat.quaternion); s.camera.up.copy(flat.up);
      s.camera.fov = flat.fov; s.camera.aspect = flat.aspect; s.camera.updateProjectionMatrix();
      s.controls.target.copy(flat.target); s.controls.update();
    }
    s._resize();
    this.dispatchEvent(new CustomEvent("change"));
  }

  // Ask the daemon for the controller as the input device (select_input, an explicit switch).
  async setDrive(on, token = "") {
    if (token) await this.twin.request({ type: "auth", token });
    const reply = await this.twin.command("select_input", { value: on ? "xr" : "haptic" }, token);
    this.drive = on && reply.type === "ack";
    return reply;
  }

  _frame(t, frame) {
    const dt = this._lastT === null ? 0 : Math.min(0.1, (t - this._lastT) / 1000);
    this._lastT = t;
    this.xrFrames += 1;
    const ref = this.renderer.xr.getReferenceSpace();
    let i = 0;
    for (const source of (frame && this.session ? this.session.inputSources : [])) {
      const pose = source.gripSpace && frame.getPose(source.gripSpace, ref);
      const mesh = this.controllerMeshes[i++];
      if (!mesh) break;
      mesh.visible = Boolean(pose);
      if (!pose) continue;
      mesh.matrix.fromArray(pose.transform.matrix);
      const p = pose.transform.position;
      if (source.handedness === "left") this._walk(source.gamepad, dt);
      else this._drive(source.gamepad, this.xrToBase([p.x, p.y, p.z]));
    }
    this._status();
    this.renderer.render(this.scene.scene, this.scene.camera);
  }

  _pressed(gamepad, name) {   // rising edge of one button
    const now = Boolean(gamepad && gamepad.buttons[BUTTON[name]] && gamepad.buttons[BUTTON[name]].pressed);
    const was = this._buttons[name];
    this._buttons[name] = now;
    return now && !was;
  }

  _walk(gamepad, dt) {
    if (!gamepad || gamepad.axes.length < 4 || (this.twin.state && this.twin.state.teleop.engaged)) return;
    const [x, y] = [gamepad.axes[2], gamepad.axes[3]];   // forward on the stick is -y: the base's +y
    if (Math.hypot(x, y) < 0.15) return;
    this.walk[0] += x * WALK_M_S * dt;
    this.walk[1] -= y * WALK_M_S * dt;
    this._place();
  }

  _drive(gamepad, positionBase) {
    this.controllerBase = positionBase;
    if (this._pressed(gamepad, "b")) this.twin.command("stop");   // STOP needs no token
    if (this._pressed(gamepad, "a")) { this.walk = [0, 0]; this._place(); }
    if (this._pressed(gamepad, "thumbstick")) this.panel.mesh.position.set(positionBase[0], positionBase[1] + 0.25,
      positionBase[2] + 0.1);
    if (!this.drive || !gamepad) return;
    const squeeze = gamepad.buttons[BUTTON.squeeze], trigger = gamepad.buttons[BUTTON.trigger];
    this.seq = (this.seq + 1) >>> 0;
    this.twin.send({ type: "xr_input", seq: this.seq, t: performance.now() / 1000, position_m: positionBase,
      gripper: Math.min(1, Math.max(0, trigger ? trigger.value : 0)), engage: Boolean(squeeze && squeeze.pressed) });
    this.sent += 1;
  }

  _vibrate(feedback) {   // optional force feedback: a pulse on walls, following error and grasp
    if (!this.session || !feedback.engaged) return;
    const magnitude = Math.hypot(...feedback.force_n) + Math.abs(feedback.gripper_n);
    if (magnitude < 0.2) return;
    for (const source of this.session.inputSources) {
      const actuator = source.handedness === "right" && source.gamepad && source.gamepad.hapticActuators &&
        source.gamepad.hapticActuators[0];
      if (actuator && actuator.pulse) actuator.pulse(Math.min(1, magnitude / 8), 20);
    }
  }

  _controllerMesh() {   // drawn here: no controller models fetched from a CDN
    const group = new Group();
    const material = new MeshStandardMaterial({ color: 0x2a2f38, roughness: 0.6 });
    const handle = new Mesh(new CylinderGeometry(0.018, 0.022, 0.11, 16), material);
    handle.rotation.x = -Math.PI / 3;
    const ring = new Mesh(new CylinderGeometry(0.045, 0.045, 0.012, 24, 1, true),
      new MeshBasicMaterial({ color: 0x4e8fd6 }));
    ring.position.set(0, 0.03, -0.04);
    group.add(handle, ring);
    group.matrixAutoUpdate = false;
    group.visible = false;
    return group;
  }

  _makePanel() {   // the camera's frames on a board in the scene, with their age
    const canvas = document.createElement("canvas");
    canvas.width = 640; canvas.height = 400;
    const texture = new CanvasTexture(canvas);
    const mesh = new Mesh(new BoxGeometry(0.48, 0.005, 0.30), new MeshBasicMaterial({ map: texture }));
    mesh.position.set(0.45, 0.25, 0.55);     // base frame: beside the arm, facing the operator (-y)
    mesh.name = "camera-panel";
    mesh.visible = false;                    // shown while presenting (_place)
    return { canvas, texture, mesh, updates: 0 };
  }

  async showFrame(frame, ageS) {
    const bitmap = await createImageBitmap(frame.jpeg);
    const { canvas, texture } = this.panel;
    const ctx = canvas.getContext("2d");
    ctx.drawImage(bitmap, 0, 0, canvas.width, 360);
    ctx.fillStyle = "#0f141c"; ctx.fillRect(0, 360, canvas.width, 40);
    ctx.fillStyle = "#fff"; ctx.font = "26px sans-serif";
    ctx.fillText(`${frame.id || "camera"} · age ${ageS === null ? "–" : (ageS * 1000).toFixed(0) + " ms"}`, 12, 390);
    texture.needsUpdate = true;
    this.panel.updates += 1;
  }

  _makeStatus() {   // what the side panel says, where a VR user can read it
    const canvas = document.createElement("canvas");
    canvas.width = 1024; canvas.height = 128;
    const sprite = new Sprite(new SpriteMaterial({ map: new CanvasTexture(canvas), depthTest: false }));
    sprite.scale.set(0.8, 0.1, 1);
    sprite.position.set(0, 0.2, 0.75);
    sprite.renderOrder = 20;
    sprite.visible = false;                  // shown while presenting (_place)
    return { canvas, sprite, text: null };
  }

  _status() {
    const teleop = (this.twin.state && this.twin.state.teleop) || {};
    let text = teleop.engaged ? "ENGAGED" : `not engaged${teleop.hold_reason ? " · hold: " + teleop.hold_reason : ""}`;
    if (teleop.engaged && teleop.following === false) {
      text = `Arm not following: ${teleop.limit || "?"} · ${((teleop.following_error_m || 0) * 100).toFixed(1)} cm`;
    }
    text += ` · input ${teleop.input || "?"}${this.drive ? " (this controller)" : ""}`;
    if (text === this.status.text) return;
    this.status.text = text;
    const ctx = this.status.canvas.getContext("2d");
    ctx.clearRect(0, 0, 1024, 128);
    ctx.fillStyle = teleop.engaged && teleop.following !== false ? "rgba(20,90,40,0.85)" : "rgba(120,30,30,0.85)";
    ctx.fillRect(0, 0, 1024, 128);
    ctx.fillStyle = "#fff"; ctx.font = "bold 44px sans-serif"; ctx.textBaseline = "middle";
    ctx.fillText(text, 20, 64);
    this.status.sprite.material.map.needsUpdate = true;
  }
}

// The 3D twin: arm from DH forward kinematics, gripper, tool target, force arrow, workspace, objects.
//
// Drawn directly in the robot base frame (right-handed, Z up): the camera's "up" is +Z,
// so no frame conversion happens in the browser. Units are metres.

import {
  AmbientLight, BoxGeometry, CanvasTexture, Color, CylinderGeometry, DirectionalLight,
  EdgesGeometry, GridHelper, Group, LineBasicMaterial, LineSegments, Matrix4, Mesh,
  MeshBasicMaterial, MeshStandardMaterial, OrbitControls, PerspectiveCamera, Quaternion,
  Scene, SphereGeometry, Sprite, SpriteMaterial, Vector3, WebGLRenderer, AxesHelper,
} from "./vendor/three.bundle.min.js";
import { linkFrames, multiply, positionOf, translation } from "./kinematics.js";
import { instrumentModel } from "./models.js";

const ARM_COLOR = 0xff8c1a;      // orange links: the tests look for this colour
const JOINT_COLOR = 0x3a4a5c;
const TARGET_COLOR = 0x22cc55;          // the arm follows the operator's target
const TARGET_LIMITED_COLOR = 0xf7b267;  // catching up at the speed limit
const TARGET_STUCK_COLOR = 0xff3b30;    // held back: singularity, reach, joint limit, workspace
const FORCE_COLOR = 0xe02020;
const FORCE_ARROW_M_PER_N = 0.02;   // 8 N (the default cap) draws 16 cm long
const FORCE_SHOWN_MIN_N = 0.05;
export const CLASS_COLORS = {
  cell_scraper: 0xe6194b, micro_tube: 0x3cb44b, needle_holder: 0x4363d8,
  pasteur_pipette: 0xf032e6, pipettor: 0x911eb4, centrifuge_tube: 0x00b5c8,
  vacuum_tube: 0x9a6324, swab: 0x808000,
};
const FINGER_STROKE_M = 0.085;   // Robotiq 2F-85 full opening

function matrixFromRowMajor(m) {
  return new Matrix4().set(...m);
}

// A cylinder of radius r between points p and q (arrays).
function placeBetween(mesh, p, q) {
  const a = new Vector3(...p), b = new Vector3(...q);
  const length = a.distanceTo(b);
  mesh.visible = length > 1e-6;
  if (!mesh.visible) return;
  mesh.position.copy(a).add(b).multiplyScalar(0.5);
  mesh.scale.set(1, length, 1);
  const dir = b.sub(a).normalize();
  mesh.quaternion.copy(new Quaternion().setFromUnitVectors(new Vector3(0, 1, 0), dir));
}

const LABEL_WIDTH = 0.40;   // m, a label's width for the whole canvas (1024 px); each is cut to its text

function labelSprite(text, color) {
  const canvas = document.createElement("canvas");
  canvas.width = 1024; canvas.height = 96;   // room for the longest class name and a distance
  const sprite = new Sprite(new SpriteMaterial({ map: new CanvasTexture(canvas), depthTest: false }));
  sprite.userData.canvas = canvas;
  sprite.center.set(0, 0);                   // anchored at its bottom-left corner, beside the marker
  sprite.scale.set(LABEL_WIDTH, 0.0375, 1);
  sprite.renderOrder = 10;
  setLabel(sprite, text, color);
  return sprite;
}

function setLabel(sprite, text, color) {
  if (sprite.userData.text === text) return;
  sprite.userData.text = text;
  const canvas = sprite.userData.canvas;
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  ctx.font = "bold 40px sans-serif";
  const width = Math.min(canvas.width, ctx.measureText(text).width + 42);
  ctx.fillStyle = "rgba(15, 20, 28, 0.82)";
  ctx.fillRect(0, 0, width, canvas.height);
  ctx.fillStyle = "#" + new Color(color).getHexString();
  ctx.fillRect(0, 0, 12, canvas.height);
  ctx.fillStyle = "#ffffff";
  ctx.textBaseline = "middle";
  ctx.fillText(text, 26, canvas.height / 2);
  // Show only the part drawn on: the sprite as wide as its text, the texture cropped to it (the
  // rest of the canvas is not drawn at all, so no renderer shows it as a dark box).
  const fraction = width / canvas.width;
  sprite.material.map.repeat.set(fraction, 1);
  sprite.scale.x = LABEL_WIDTH * fraction;
  sprite.material.map.needsUpdate = true;
}

export class TwinScene {
  constructor(container) {
    this.container = container;
    this.renderer = new WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    container.appendChild(this.renderer.domElement);
    this.scene = new Scene();
    this.scene.background = new Color(0x1b222c);
    // Everything of the twin lives in `world`, in the base frame. Identity on the flat screen;
    // in VR, xr.js sets it to base -> WebXR local-floor (docs/xr.md).
    this.world = new Group();
    this.world.name = "base-frame";
    this.scene.add(this.world);
    this.camera = new PerspectiveCamera(45, 1, 0.01, 20);
    this.camera.up.set(0, 0, 1);                 // base frame: Z up
    this.camera.position.set(0.9, -0.9, 0.7);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.target.set(0, 0, 0.2);
    this.controls.enableDamping = true;
    this.controls.update();

    this.scene.add(new AmbientLight(0xffffff, 0.55));
    const sun = new DirectionalLight(0xffffff, 1.6);
    sun.position.set(1, -1.5, 2.5);
    this.world.add(sun);

    const grid = new GridHelper(2, 20, 0x56657a, 0x2c3644);
    grid.rotation.x = Math.PI / 2;               // GridHelper lies in XZ; the floor is XY
    this.world.add(grid);
    this.world.add(new AxesHelper(0.15));        // base frame: X red, Y green, Z blue

    this.arm = new Group();
    this.world.add(this.arm);
    this.linkMeshes = [];
    this.jointMeshes = [];
    this.armMaterial = new MeshStandardMaterial({ color: ARM_COLOR, roughness: 0.5, metalness: 0.1 });
    this.jointMaterial = new MeshStandardMaterial({ color: JOINT_COLOR, roughness: 0.6 });
    this.gripper = this._makeGripper();
    this.world.add(this.gripper);

    this.target = new Mesh(new SphereGeometry(0.018, 20, 12),
      new MeshBasicMaterial({ color: TARGET_COLOR, transparent: true, opacity: 0.85 }));
    this.target.visible = false;
    this.world.add(this.target);
    this.forceArrow = this._makeArrow(FORCE_COLOR);
    this.world.add(this.forceArrow.group);

    this.workspace = new Group();
    this.world.add(this.workspace);
    this.objects = new Map();   // id -> {group, label}
    this.classSizes = {};       // class -> [height, width], m (hello.viewer.class_size_m)
    this.presenting = false;    // in an immersive session xr.js draws every XR frame
    this.kinematics = null;
    this.framesRendered = 0;
    this.lastJointPositions = [];

    // Draw only when something changed (a state, the orbit camera, a resize): an idle
    // viewer costs no CPU, which matters on the operator's machine beside the server.
    this.dirty = true;
    this.controls.addEventListener("change", () => { this.dirty = true; });
    this._resize();
    window.addEventListener("resize", () => this._resize());
    const loop = () => {
      if (this.presenting) { requestAnimationFrame(loop); return; }   // the XR loop draws
      this.controls.update();   // damping: emits "change" while the camera still glides
      if (this.dirty) {
        this.dirty = false;
        this.renderer.render(this.scene, this.camera);
        this.framesRendered += 1;
      }
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
  }

  _resize() {
    const width = Math.max(1, this.container.clientWidth);
    const height = Math.max(1, this.container.clientHeight);
    this.renderer.setSize(width, height);
    this.camera.aspect = width / height;
    this.camera.updateProjectionMatrix();
    this.dirty = true;
  }

  _makeGripper() {
    const group = new Group();
    const material = new MeshStandardMaterial({ color: 0x9aa4b1, roughness: 0.4, metalness: 0.4 });
    const palm = new Mesh(new BoxGeometry(0.03, 0.11, 0.06), material);
    palm.position.set(0, 0, 0.06);
    group.add(palm);
    this.fingers = [0, 1].map(() => {
      const finger = new Mesh(new BoxGeometry(0.02, 0.012, 0.06), material);
      group.add(finger);
      return finger;
    });
    group.matrixAutoUpdate = false;
    group.visible = false;
    return group;
  }

  // hello.kinematics and hello.workspace: rebuild the arm's meshes and the workspace.
  configure(hello) {
    this.kinematics = hello.kinematics;
    this.classSizes = (hello.viewer && hello.viewer.class_size_m) || {};
    this._lastKey = null;
    this.dirty = true;
    for (const mesh of [...this.linkMeshes, ...this.jointMeshes]) this.arm.remove(mesh);
    const reach = Math.abs(hello.kinematics.a2) + Math.abs(hello.kinematics.a3);
    const radius = Math.max(0.02, 0.09 * reach);
    this.linkMeshes = Array.from({ length: 7 }, () => {
      const mesh = new Mesh(new CylinderGeometry(radius * 0.8, radius * 0.8, 1, 24), this.armMaterial);
      this.arm.add(mesh);
      return mesh;
    });
    this.jointMeshes = Array.from({ length: 6 }, () => {
      const mesh = new Mesh(new CylinderGeometry(radius, radius, radius * 2.4, 24), this.jointMaterial);
      this.arm.add(mesh);
      return mesh;
    });
    this.workspace.clear();
    const ws = hello.workspace;
    if (ws) {
      const sphere = new LineSegments(
        new EdgesGeometry(new SphereGeometry(ws.radius_m, 16, 10), 1),
        new LineBasicMaterial({ color: 0x4e8fd6, transparent: true, opacity: 0.22 }));
      sphere.position.set(...ws.center_m);
      this.workspace.add(sphere);
      if (ws.keepout_radius_m) {
        const keepout = new Mesh(new SphereGeometry(ws.keepout_radius_m, 24, 16),
          new MeshBasicMaterial({ color: 0xff3344, transparent: true, opacity: 0.10, depthWrite: false }));
        keepout.position.set(...ws.center_m);
        this.workspace.add(keepout);
      }
      if (typeof ws.floor_z_m === "number") {
        const floor = new Mesh(new BoxGeometry(2 * ws.radius_m, 2 * ws.radius_m, 0.001),
          new MeshBasicMaterial({ color: 0x4e8fd6, transparent: true, opacity: 0.10, depthWrite: false }));
        floor.position.set(ws.center_m[0], ws.center_m[1], ws.floor_z_m);
        this.workspace.add(floor);
      }
    }
  }

  // state.robot.q and .gripper, state.teleop.target and .force, state.objects.
  update(state) {
    if (!this.kinematics || !state.robot) return;
    // A still arm sends the same numbers 50 times a second: redraw only on a change.
    const teleop = state.teleop || {};
    const key = JSON.stringify([state.robot.q, state.robot.gripper, teleop.target, teleop.following, teleop.limit,
      teleop.force, state.objects]);
    if (key === this._lastKey) return;
    this._lastKey = key;
    this.dirty = true;
    const q = state.robot.q;
    if (Array.isArray(q) && q.length === 6) this._updateArm(q, state.robot.gripper || 0);
    const target = teleop.target;
    this.target.visible = Array.isArray(target) && target.length === 3;
    if (this.target.visible) {
      this.target.position.set(...target);
      this.target.material.color.setHex(teleop.following !== false ? TARGET_COLOR
        : teleop.limit === "speed" ? TARGET_LIMITED_COLOR : TARGET_STUCK_COLOR);
    }
    const force = teleop.force;
    this._updateArrow(this.forceArrow, this.target.visible ? target : null, force && force.base_n);
    this._updateObjects(state.objects || []);
  }

  // The force felt at the handle (teleop.force.base_n, N, base frame) as an arrow from the target marker.
  _makeArrow(color) {
    const material = new MeshBasicMaterial({ color });
    const shaft = new Mesh(new CylinderGeometry(0.004, 0.004, 1, 10), material);
    const head = new Mesh(new CylinderGeometry(0, 0.012, 0.03, 14), material);
    const group = new Group();
    group.add(shaft, head);
    group.visible = false;
    return { group, shaft, head, lengthM: 0, direction: [0, 0, 0] };
  }

  _updateArrow(arrow, origin, forceN) {
    const magnitude = Array.isArray(forceN) && forceN.length === 3 ? Math.hypot(...forceN) : 0;
    arrow.group.visible = origin !== null && magnitude >= FORCE_SHOWN_MIN_N;
    if (!arrow.group.visible) { arrow.lengthM = 0; return; }
    const dir = forceN.map((f) => f / magnitude);
    const lengthM = magnitude * FORCE_ARROW_M_PER_N;
    const tip = origin.map((o, i) => o + dir[i] * lengthM);
    const neck = origin.map((o, i) => o + dir[i] * Math.max(0, lengthM - 0.03));
    placeBetween(arrow.shaft, origin, neck);
    arrow.head.position.set(...tip.map((t, i) => t - dir[i] * 0.015));
    arrow.head.quaternion.copy(new Quaternion().setFromUnitVectors(new Vector3(0, 1, 0), new Vector3(...dir)));
    arrow.lengthM = lengthM;
    arrow.direction = dir;
  }

  _updateArm(q, gripperClosed) {
    const frames = linkFrames(this.kinematics, q);
    const points = frames.map(positionOf);
    this.lastJointPositions = points;
    // Base plinth from z=0 up to the shoulder, then one link per DH segment.
    placeBetween(this.linkMeshes[0], [0, 0, 0], [0, 0, this.kinematics.d1 * 0.5]);
    for (let i = 0; i < 6; i++) placeBetween(this.linkMeshes[i + 1], points[i], points[i + 1]);
    // Joint i turns about the z axis of frame i-1, through its origin.
    for (let i = 0; i < 6; i++) {
      const axis = matrixFromRowMajor(frames[i]);
      const mesh = this.jointMeshes[i];
      mesh.position.set(...points[i]);
      if (i === 0) mesh.position.set(0, 0, this.kinematics.d1 * 0.6);
      const rot = new Quaternion().setFromRotationMatrix(axis);
      mesh.quaternion.copy(rot).multiply(new Quaternion().setFromAxisAngle(new Vector3(1, 0, 0), Math.PI / 2));
    }
    // Gripper on the flange: fingers along flange Y, opening = stroke * (1 - closed).
    this.gripper.visible = true;
    this.gripper.matrix.copy(matrixFromRowMajor(frames[6]));
    const gap = FINGER_STROKE_M * (1 - Math.min(1, Math.max(0, gripperClosed)));
    const tcpZ = (this.kinematics.tcp2flange_m || [0, 0, 0.15])[2];
    this.fingers[0].position.set(0, gap / 2 + 0.006, tcpZ - 0.02);
    this.fingers[1].position.set(0, -gap / 2 - 0.006, tcpZ - 0.02);
    this.tcpPosition = positionOf(multiply(frames[6], translation(...(this.kinematics.tcp2flange_m || [0, 0, 0]))));
  }

  _updateObjects(objects) {
    const seen = new Set();
    for (const obj of objects) {
      if (!Array.isArray(obj.position)) continue;
      seen.add(obj.id);
      let entry = this.objects.get(obj.id);
      const color = CLASS_COLORS[obj.class] || 0xffffff;
      if (!entry) {
        const group = new Group();
        const size = this.classSizes[obj.class] || [0.06, 0.024];
        group.add(instrumentModel(obj.class, size, color));   // real size, upright along base Z
        group.userData.class = obj.class;
        const label = labelSprite("", color);
        label.position.set(size[1] / 2 + 0.01, 0, size[0] / 2 + 0.01);
        group.add(label);
        this.world.add(group);
        entry = { group, label };
        this.objects.set(obj.id, entry);
      }
      entry.group.position.set(...obj.position);
      setLabel(entry.label, objectLabel(obj), color);
      fade(entry.group, obj.visible === false ? 0.35 : obj.stale ? 0.65 : 1.0);  // out of view / not re-detected
    }
    for (const [id, entry] of this.objects) {
      if (!seen.has(id)) {
        this.scene.remove(entry.group);
        this.objects.delete(id);
      }
    }
  }
}

function fade(group, opacity) {
  group.traverse((node) => {
    if (!node.material) return;
    node.material.transparent = opacity < 1;
    node.material.opacity = opacity;
  });
}

// "centrifuge_tube 0.97 · 41 cm": the mask distance when present, else the box one.
export function objectLabel(obj) {
  const distance = typeof obj.distance_mask === "number" ? obj.distance_mask : obj.distance_bbox;
  const score = typeof obj.score === "number" ? obj.score.toFixed(2) : "?";
  const where = typeof distance === "number" ? ` · ${(distance * 100).toFixed(1)} cm` : "";
  return `${obj.class} ${score}${where}`;
}

// Simple 3D models of the instrument classes at their real size (hello.viewer.class_size_m, from
// grasplook/vision/classes.py: [height, width], m), built from a few primitives, upright along the
// base frame's Z and centred on the object's position (the detector's base-frame point).

import { BoxGeometry, CylinderGeometry, Group, Mesh, MeshStandardMaterial, SphereGeometry } from "./vendor/three.bundle.min.js";

// One part: a primitive along Z from z0 to z1 (fractions of the height, 0 = bottom), radius or
// half-width as a fraction of the width.
const PARTS = {
  centrifuge_tube: [["cyl", 0.12, 1.0, 0.5], ["cone", 0.0, 0.12, 0.5], ["cyl", 0.9, 1.0, 0.55, 0x3060c0]],
  vacuum_tube: [["cyl", 0.0, 0.85, 0.5], ["cyl", 0.85, 1.0, 0.55, 0xd03030]],
  micro_tube: [["cone", 0.0, 0.35, 0.45], ["cyl", 0.35, 0.9, 0.45], ["cyl", 0.9, 1.0, 0.5]],
  pasteur_pipette: [["cone", 0.0, 0.55, 0.25], ["cyl", 0.55, 0.8, 0.3], ["sphere", 0.8, 1.0, 0.5]],
  pipettor: [["cone", 0.0, 0.25, 0.2], ["box", 0.25, 0.85, 0.5], ["cyl", 0.85, 1.0, 0.25]],
  swab: [["cyl", 0.0, 0.85, 0.3], ["sphere", 0.85, 1.0, 0.5, 0xf0f0f0]],
  needle_holder: [["box", 0.0, 0.6, 0.15], ["ring", 0.6, 0.8, 0.5], ["ring", 0.8, 1.0, 0.5]],
  cell_scraper: [["box", 0.0, 0.1, 0.5], ["cyl", 0.1, 1.0, 0.25]],
};
const DEFAULT_PARTS = [["cyl", 0.0, 1.0, 0.5]];

export function instrumentModel(className, [heightM, widthM], color) {
  const model = new Group();
  model.name = `model:${className}`;
  const body = new MeshStandardMaterial({ color, emissive: color, emissiveIntensity: 0.3, roughness: 0.5 });
  for (const [kind, z0, z1, across, partColor] of PARTS[className] || DEFAULT_PARTS) {
    const material = partColor === undefined ? body
      : new MeshStandardMaterial({ color: partColor, roughness: 0.5 });
    const h = Math.max(1e-3, (z1 - z0) * heightM);
    const r = Math.max(5e-4, across * widthM);
    let mesh;
    if (kind === "box") mesh = new Mesh(new BoxGeometry(2 * r, Math.min(2 * r, widthM * 0.4), h), material);
    else if (kind === "sphere") mesh = new Mesh(new SphereGeometry(Math.min(r, h / 2), 16, 10), material);
    else if (kind === "ring") {
      mesh = new Mesh(new CylinderGeometry(r * 0.6, r * 0.6, Math.min(h, widthM * 0.2), 16, 1, true), material);
    } else {
      mesh = new Mesh(new CylinderGeometry(r, kind === "cone" ? r * 0.15 : r, h, 20), material);
      mesh.rotation.x = Math.PI / 2;   // three's cylinders run along Y; the base frame's up is Z
      if (kind === "cone") mesh.rotation.x = -Math.PI / 2;   // the narrow end down
    }
    mesh.position.z = (z0 + z1) / 2 * heightM - heightM / 2;
    model.add(mesh);
  }
  model.userData.sizeM = [heightM, widthM];
  return model;
}

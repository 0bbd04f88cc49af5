/**
 * The three.js scene of an avatar document: one group per body, one mesh per geom, MuJoCo's
 * cameras and lights. Nothing here is specific to the shipped avatar: any document renders.
 * @module scene
 */

import * as THREE from "three";

/** Geom groups MuJoCo shows by default (0-2). */
const VISIBLE_GROUPS = new Set([0, 1, 2]);
const FLOOR_SIZE = 50;

const quaternion = (wxyz) => new THREE.Quaternion(wxyz[1], wxyz[2], wxyz[3], wxyz[0]);

/**
 * A three.js geometry for one MuJoCo geom (MuJoCo's size semantics; capsule and cylinder along z).
 * @param {{type: string, size: number[]}} geom the geom.
 * @returns {THREE.BufferGeometry|null} null for a type this page cannot draw (mesh, height field).
 */
export function geomGeometry(geom) {
  const [a, b, c] = geom.size;
  switch (geom.type) {
    case "sphere":
      return new THREE.SphereGeometry(a, 16, 8);
    case "ellipsoid":
      return new THREE.SphereGeometry(1, 16, 8).scale(a, b, c);
    case "capsule":
      return new THREE.CapsuleGeometry(a, 2 * b, 4, 16).rotateX(Math.PI / 2);
    case "cylinder":
      return new THREE.CylinderGeometry(a, a, 2 * b, 16).rotateX(Math.PI / 2);
    case "box":
      return new THREE.BoxGeometry(2 * a, 2 * b, 2 * c);
    case "plane":
      return new THREE.PlaneGeometry(2 * (a || FLOOR_SIZE), 2 * (b || FLOOR_SIZE));
    default:
      return null;
  }
}

/** The scene of one avatar and what updates it. */
export class AvatarView {
  /**
   * @param {object} avatar a validated avatar document.
   * @param {object} [options] settings.
   * @param {string} [options.camera] the camera's name (default: the document's first).
   */
  constructor(avatar, { camera } = {}) {
    this.avatar = avatar;
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0, 0, 0);
    this.bodies = avatar.bodies.map((body) => {
      const group = new THREE.Group();
      group.name = body.name;
      this.scene.add(group);
      return group;
    });
    this.meshes = new Map();
    this.drawn = 0;
    this.skipped = [];
    for (const geom of avatar.geoms) {
      if (!VISIBLE_GROUPS.has(geom.group)) continue;
      const geometry = geomGeometry(geom);
      if (geometry === null) {
        this.skipped.push(geom.name || geom.type);
        continue;
      }
      const [r, g, b, alpha] = geom.rgba;
      const material = new THREE.MeshLambertMaterial({ color: new THREE.Color(r, g, b), transparent: alpha < 1, opacity: alpha });
      const mesh = new THREE.Mesh(geometry, material);
      mesh.position.fromArray(geom.pos);
      mesh.quaternion.copy(quaternion(geom.quat));
      mesh.name = geom.name;
      this.bodies[geom.body].add(mesh);
      this.drawn += 1;
      if (geom.name) this.meshes.set(geom.name, mesh);
    }
    const cameras = avatar.cameras;
    this.cameraSpec = cameras.find((c) => c.name === camera) ?? cameras[0];
    const clip = avatar.clip ?? { znear: 0.05, zfar: 100 };
    this.camera = new THREE.PerspectiveCamera(this.cameraSpec.fovy_deg, 4 / 3, clip.znear, clip.zfar);
    this.bodies[this.cameraSpec.body].add(this.camera);
    this.camera.position.fromArray(this.cameraSpec.pos);
    this.camera.quaternion.copy(quaternion(this.cameraSpec.quat));
    // MuJoCo's lighting, approximately: the headlight is ambient plus a light along the view;
    // three.js divides direct light by pi (MuJoCo's fixed pipeline does not), ambient light not.
    const head = avatar.headlight ?? { ambient: [0.1, 0.1, 0.1], diffuse: [0.4, 0.4, 0.4] };
    const ambient = avatar.lights.reduce((sum, l) => sum.map((v, i) => v + l.ambient[i]), head.ambient.slice());
    this.scene.add(new THREE.AmbientLight(new THREE.Color(...ambient), 1));
    const headlight = new THREE.DirectionalLight(new THREE.Color(...head.diffuse), Math.PI);
    headlight.position.set(0, 0, 0);
    headlight.target.position.set(0, 0, -1);
    this.camera.add(headlight, headlight.target);
    for (const light of avatar.lights) {
      const color = new THREE.Color(...light.diffuse);
      const lamp = light.directional
        ? new THREE.DirectionalLight(color, Math.PI)
        : new THREE.SpotLight(color, Math.PI, 0, THREE.MathUtils.degToRad(light.cutoff_deg), 0.3, 0);
      lamp.position.fromArray(light.pos);
      lamp.target.position.set(light.pos[0] + light.dir[0], light.pos[1] + light.dir[1], light.pos[2] + light.dir[2]);
      this.bodies[light.body].add(lamp, lamp.target);
    }
    this.highlighted = new Map();
  }

  /**
   * Move the bodies to a forward-kinematics result.
   * @param {{xpos: number[][], xquat: number[][]}} fk from {@link import("./kinematics.js").forwardKinematics}.
   */
  update(fk) {
    this.bodies.forEach((group, b) => {
      group.position.fromArray(fk.xpos[b]);
      group.quaternion.copy(quaternion(fk.xquat[b]));
    });
    this.scene.updateMatrixWorld(true);
  }

  /**
   * Paint some geoms in one flat colour (unlit), e.g. to find them in a screenshot; `[]` undoes it.
   * @param {string[]} names geom names.
   * @param {number[]} [rgb=[1, 0, 1]] the colour, 0-1.
   * @returns {string[]} the names found.
   */
  highlight(names, rgb = [1, 0, 1]) {
    for (const [mesh, material] of this.highlighted) mesh.material = material;
    this.highlighted.clear();
    const found = [];
    for (const name of names) {
      const mesh = this.meshes.get(name);
      if (mesh === undefined) continue;
      this.highlighted.set(mesh, mesh.material);
      mesh.material = new THREE.MeshBasicMaterial({ color: new THREE.Color(...rgb) });
      found.push(name);
    }
    return found;
  }

  /**
   * Where a geom's centre appears on screen.
   * @param {string} name a geom name.
   * @returns {number[]|null} [x, y] in 0-1 of the canvas from its top left, null if unknown.
   */
  project(name) {
    const mesh = this.meshes.get(name);
    if (mesh === undefined) return null;
    const p = new THREE.Vector3().setFromMatrixPosition(mesh.matrixWorld).project(this.camera);
    return [(p.x + 1) / 2, (1 - p.y) / 2];
  }

  /** Free the GPU resources. */
  dispose() {
    this.scene.traverse((node) => {
      if (node.isMesh) {
        node.geometry.dispose();
        node.material.dispose();
      }
    });
  }
}

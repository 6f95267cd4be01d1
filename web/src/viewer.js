// The three.js scene: every chunk packed into a few large buffers (packed.js: one draw call
// per slab, one clay material), the wireframe overlay drawn from the same buffers (the
// toggle that shows the adaptive detail), the orbit camera, the brush ring under the
// pointer (with its mirror images and faint symmetry planes when symmetry is on, tinted
// while Shift smooths or Ctrl inverts) and the other participants' cursors: a ring of their
// brush radius in their colour, labelled with their name and tool.
//
// Camera (OrbitControls): right drag or a left drag that starts off the model rotates,
// middle drag or Shift + left drag off the model pans, the wheel zooms. A left drag that
// starts on the model sculpts (main.js), so the controls are disabled for that drag.

import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { CSS2DObject, CSS2DRenderer } from 'three/examples/jsm/renderers/CSS2DRenderer.js';
import { PackedMesh } from './packed.js';

const FRAME_SAMPLES = 256;  // JavaScript time of the newest rendered frames (frameTimes())
import { TOOLS } from './brush.js';
import { participantHue } from './people.js';

const TOOL_NAMES = new Map(TOOLS.map(([name, value]) => [value, name]));
// the brush ring's colour: sculpting, smoothing (Shift held), inverted (Ctrl held)
const RING_COLORS = { normal: 0xffe08a, smooth: 0x8ad2ff, invert: 0xff8a8a };
// the mirror images of a point under X, Y, Z symmetry: every sign combination but (1,1,1)
const MIRRORS = [[-1, 1, 1], [1, -1, 1], [1, 1, -1], [-1, -1, 1], [-1, 1, -1], [1, -1, -1], [-1, -1, -1]];

export class Viewer {
  constructor(container) {
    this.container = container;
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
    this.renderer.domElement.id = 'view';
    container.appendChild(this.renderer.domElement);
    this.labels = new CSS2DRenderer();
    this.labels.domElement.className = 'labels';
    container.appendChild(this.labels.domElement);

    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x23272e);
    this.camera = new THREE.PerspectiveCamera(40, 1, 0.01, 100);
    this.camera.position.set(0, 0.6, 4);

    this.scene.add(new THREE.HemisphereLight(0xf4efe6, 0x2a2d35, 0.45));
    const key = new THREE.DirectionalLight(0xfff4e8, 2.6);
    // note: the lights (and their targets) ride with the camera: the side in view is lit
    key.position.set(-2.2, 2.6, 0.8);
    key.target.position.set(0, 0, -3);
    const rim = new THREE.DirectionalLight(0x9fb8ff, 1.0);
    rim.position.set(2, -1.5, -4);
    rim.target.position.set(0, 0, -3);
    this.camera.add(key, key.target, rim, rim.target);
    this.scene.add(this.camera);

    this.material = new THREE.MeshStandardMaterial({
      color: 0xc9ad8f, roughness: 0.62, metalness: 0.0,
      polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 1,
    });
    this.wireMaterial = new THREE.LineBasicMaterial({ color: 0x101820, transparent: true, opacity: 0.45 });
    this.chunkGroup = new THREE.Group();
    this.wireGroup = new THREE.Group();
    this.wireGroup.visible = false;
    this.scene.add(this.chunkGroup, this.wireGroup);
    this.packed = new PackedMesh({
      group: this.chunkGroup, wireGroup: this.wireGroup, material: this.material, wireMaterial: this.wireMaterial,
    });

    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableDamping = true;
    this.controls.dampingFactor = 0.15;
    this.controls.mouseButtons = { LEFT: THREE.MOUSE.ROTATE, MIDDLE: THREE.MOUSE.PAN, RIGHT: THREE.MOUSE.ROTATE };

    // the brush ring under the pointer
    this.ring = new THREE.Mesh(
      new THREE.RingGeometry(0.93, 1, 64),
      new THREE.MeshBasicMaterial({ color: 0xffe08a, transparent: true, opacity: 0.8, side: THREE.DoubleSide, depthTest: false }));
    this.ring.renderOrder = 10;
    this.ring.visible = false;
    this.scene.add(this.ring);
    // its mirror images (one per sign combination) and the symmetry planes x/y/z = 0
    this.mirrorRings = MIRRORS.map((signs) => {
      const m = new THREE.Mesh(this.ring.geometry, this.ring.material);
      m.renderOrder = 10;
      m.visible = false;
      m.userData.signs = signs;
      this.scene.add(m);
      return m;
    });
    this.planeMaterial = new THREE.MeshBasicMaterial({
      color: 0x9fc4ff, transparent: true, opacity: 0.08, side: THREE.DoubleSide, depthWrite: false,
    });
    this.planeGeometry = new THREE.PlaneGeometry(1, 1);
    this.planes = ['x', 'y', 'z'].map((axis) => {
      const m = new THREE.Mesh(this.planeGeometry, this.planeMaterial);
      // PlaneGeometry lies in z = 0: turn it into x = 0 or y = 0
      if (axis === 'x') m.rotation.y = Math.PI / 2;
      if (axis === 'y') m.rotation.x = Math.PI / 2;
      m.visible = false;
      this.scene.add(m);
      return m;
    });
    this.symmetry = [false, false, false];
    this.ringState = null;  // { point, normal, radius } of the ring shown

    this.cursors = new Map();  // participant id -> { ring, label, el }
    this.cursorGeometry = new THREE.RingGeometry(0.9, 1, 48);
    this.raycaster = new THREE.Raycaster();
    this.scale = 1;

    this.resize();
    new ResizeObserver(() => this.resize()).observe(container);
    // note: render on demand (a change, the camera moving): a still page costs nothing,
    // and with software GL the main thread stays free for input
    this.frames = 0;
    this.frameMs = new Float64Array(FRAME_SAMPLES);  // ring buffer, the newest at frames - 1
    this.dirty = true;
    // note: while a snapshot decodes nothing is drawn: a partial frame costs as much as a
    // whole one, and with software GL that time is taken from the decoding
    this.holding = false;
    this.controls.addEventListener('change', () => { this.dirty = true; });
    const loop = () => {
      this.raf = requestAnimationFrame(loop);
      const t0 = performance.now();
      this.controls.update();
      if (!this.dirty || this.holding) return;
      this.renderFrame(t0);
    };
    loop();
  }

  // The render loop's work for one frame after controls.update() (timed from `t0`, before
  // that update: frameTimes()).
  renderFrame(t0 = performance.now()) {
    this.dirty = false;
    this.renderer.render(this.scene, this.camera);
    this.labels.render(this.scene, this.camera);
    this.frameMs[this.frames % FRAME_SAMPLES] = performance.now() - t0;
    this.frames += 1;
  }

  resize() {
    const w = Math.max(1, this.container.clientWidth);
    const h = Math.max(1, this.container.clientHeight);
    this.renderer.setSize(w, h, false);
    this.renderer.domElement.style.width = `${w}px`;
    this.renderer.domElement.style.height = `${h}px`;
    this.labels.setSize(w, h);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.dirty = true;
  }

  // Frames the session grid (a cube twice the base mesh's size) on a new session.
  frame(grid) {
    const range = grid.range || 4;
    const o = grid.origin || { x: -range / 2, y: -range / 2, z: -range / 2 };
    const center = new THREE.Vector3(o.x + range / 2, o.y + range / 2, o.z + range / 2);
    const radius = range / 4;  // the base mesh's bounding radius, about
    this.scale = radius;
    const dist = (radius / Math.sin(THREE.MathUtils.degToRad(this.camera.fov / 2))) * 1.6;
    const dir = new THREE.Vector3(0.35, 0.3, 1).normalize();
    this.controls.target.copy(center);
    this.camera.position.copy(center).addScaledVector(dir, dist);
    this.camera.near = dist / 100;
    this.camera.far = dist * 20;
    this.camera.updateProjectionMatrix();
    this.controls.update();
    for (const plane of this.planes) plane.scale.setScalar(radius * 3);
    this.dirty = true;
  }

  // Chunk `id`'s geometry ({ positions, normals, indices }: copied into the packed buffers).
  setChunk(id, geometry) {
    this.dirty = true;
    this.packed.set(id, geometry);
  }

  removeChunk(id) {
    this.dirty = true;
    this.packed.remove(id);
  }

  setWireframe(on) {
    this.wireGroup.visible = on;
    this.packed.setWireframe(on);
    this.dirty = true;
  }

  // The JavaScript time (ms) of the newest `n` rendered frames, oldest first.
  frameTimes(n = FRAME_SAMPLES) {
    const k = Math.min(n, this.frames, FRAME_SAMPLES);
    const out = [];
    for (let i = this.frames - k; i < this.frames; ++i) out.push(this.frameMs[i % FRAME_SAMPLES]);
    return out;
  }

  // The first hit of the ray through client pixel (x, y): { point, normal } in world space
  // (the geometric normal of the hit face, facing the camera), or null.
  pick(clientX, clientY) {
    const ray = this.setRay(clientX, clientY);
    const hit = this.packed.raycast(ray);
    if (!hit) return null;
    if (hit.normal.dot(ray.direction) > 0) hit.normal.negate();
    return { point: hit.point, normal: hit.normal };
  }

  setRay(clientX, clientY) {
    const rect = this.renderer.domElement.getBoundingClientRect();
    const ndc = new THREE.Vector2(
      ((clientX - rect.left) / rect.width) * 2 - 1,
      -((clientY - rect.top) / rect.height) * 2 + 1);
    this.raycaster.setFromCamera(ndc, this.camera);
    return this.raycaster.ray;
  }

  // Where the ray through (x, y) meets the plane through `point` facing the camera (Grab).
  onViewPlane(clientX, clientY, point) {
    const ray = this.setRay(clientX, clientY);
    const n = new THREE.Vector3();
    this.camera.getWorldDirection(n);
    const plane = new THREE.Plane().setFromNormalAndCoplanarPoint(n, point);
    return ray.intersectPlane(plane, new THREE.Vector3());
  }

  // World size of one screen pixel at `point` (Dab.pixel_size_world).
  pixelSize(point) {
    const dist = this.camera.position.distanceTo(point);
    const h = this.renderer.domElement.clientHeight || 1;
    return (2 * dist * Math.tan(THREE.MathUtils.degToRad(this.camera.fov / 2))) / h;
  }

  // The brush ring at `hit` ({ point, normal }) with `radius`, or none (null). Redrawn in
  // the next frame; its mirror images follow under symmetry.
  showRing(hit, radius) {
    this.ringState = hit ? { point: hit.point.clone(), normal: hit.normal.clone(), radius } : null;
    this.placeRings();
  }

  // The same ring, another radius ([ and ], F + drag): drawn in the next frame.
  resizeRing(radius) {
    if (!this.ringState) return;
    this.ringState.radius = radius;
    this.placeRings();
  }

  // Symmetry across x/y/z = 0 ([bool, bool, bool]): mirrored rings and faint planes.
  setSymmetry(axes) {
    this.symmetry = axes.slice(0, 3);
    this.planes.forEach((plane, i) => { plane.visible = this.symmetry[i]; });
    this.placeRings();
  }

  // 'normal', 'smooth' (Shift held) or 'invert' (Ctrl held): the ring's colour.
  setRingMode(mode) {
    const color = RING_COLORS[mode] ?? RING_COLORS.normal;
    if (this.ring.material.color.getHex() === color) return;
    this.ring.material.color.setHex(color);
    this.dirty = true;
  }

  placeRings() {
    this.dirty = true;
    const s = this.ringState;
    this.ring.visible = !!s;
    for (const m of this.mirrorRings) m.visible = false;
    if (!s) return;
    const z = new THREE.Vector3(0, 0, 1);
    const place = (mesh, signs) => {
      const [sx, sy, sz] = signs;
      mesh.position.set(s.point.x * sx, s.point.y * sy, s.point.z * sz);
      mesh.scale.setScalar(s.radius);
      const n = new THREE.Vector3(s.normal.x * sx, s.normal.y * sy, s.normal.z * sz).normalize();
      mesh.quaternion.setFromUnitVectors(z, n);
      mesh.visible = true;
    };
    place(this.ring, [1, 1, 1]);
    for (const m of this.mirrorRings) {
      const signs = m.userData.signs;
      // note: an image exists for a combination of the enabled axes only (the server's mirror)
      if (signs.every((sgn, i) => sgn === 1 || this.symmetry[i])) place(m, signs);
    }
  }

  // Other participants: [{ participantId, displayName, cursor }]; `ownId` is skipped.
  setPresence(participants, ownId) {
    this.dirty = true;
    const seen = new Set();
    for (const p of participants) {
      if (p.participantId === ownId) continue;
      seen.add(p.participantId);
      let c = this.cursors.get(p.participantId);
      if (!c) {
        const color = new THREE.Color().setHSL(participantHue(p.participantId), 0.7, 0.6);
        // a ring of their brush radius, facing the camera (their surface normal is not sent)
        const ring = new THREE.Mesh(this.cursorGeometry, new THREE.MeshBasicMaterial({
          color, transparent: true, opacity: 0.9, side: THREE.DoubleSide, depthTest: false,
        }));
        ring.renderOrder = 9;
        ring.onBeforeRender = (renderer, scene, camera) => { ring.quaternion.copy(camera.quaternion); };
        const el = document.createElement('div');
        el.className = 'cursor-label';
        el.style.borderColor = `#${color.getHexString()}`;
        const label = new CSS2DObject(el);
        label.center.set(0, 1.4);
        ring.add(label);
        this.scene.add(ring);
        c = { ring, label, el };
        this.cursors.set(p.participantId, c);
      }
      // note: names are not identities: the server's participant id tells two "ada"s apart
      const tool = TOOL_NAMES.get(p.strokingTool || p.brushTool);
      c.el.textContent = `${p.displayName} #${p.participantId}${tool ? ` · ${tool}` : ''}`;
      // a cursor that gives no radius shows a small ring
      c.ring.scale.setScalar(p.brushRadius > 0 ? p.brushRadius : this.scale * 0.025);
      c.radius = p.brushRadius || 0;
      if (p.cursor) {
        c.ring.position.set(p.cursor.x || 0, p.cursor.y || 0, p.cursor.z || 0);
        c.ring.visible = true;
        c.el.style.display = '';
      } else {
        c.ring.visible = false;
        c.el.style.display = 'none';
      }
    }
    for (const [id, c] of this.cursors) {
      if (seen.has(id)) continue;
      this.scene.remove(c.ring);
      c.ring.material.dispose();
      c.el.remove();
      this.cursors.delete(id);
    }
  }

  dispose() {
    cancelAnimationFrame(this.raf);
    this.controls.dispose();
    this.setPresence([], 0);
    this.packed.dispose();
    this.material.dispose();
    this.wireMaterial.dispose();
    this.cursorGeometry.dispose();
    this.ring.geometry.dispose();
    this.ring.material.dispose();
    this.planeGeometry.dispose();
    this.planeMaterial.dispose();
    this.renderer.dispose();
  }
}

// The 3-D replay of one recorded evaluation: the robot's trunk and legs from the frames the
// console computed (joint angles and trunk pose through the robot description), its path on
// the floor, and play / pause / scrub / speed. World frame: x, y on the floor, z up.
import * as THREE from 'three-bundle';

const LEG_COLOURS = [0x2e90fa, 0x12b76a, 0xf79009, 0x9e77ed];

export class Replay {
  constructor(canvas, ui) {
    this.canvas = canvas;
    this.ui = ui;
    this.frames = [];
    this.index = 0;
    this.playing = false;
    this.time = 0;
    this.renderer = null;
    try {
      this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    } catch (e) {
      ui.status.textContent = `3-D view unavailable (WebGL: ${e.message})`;
      return;
    }
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xf2f4f7);
    this.camera = new THREE.PerspectiveCamera(45, canvas.width / canvas.height, 0.01, 100);
    this.camera.up.set(0, 0, 1);
    this.camera.position.set(-1.2, -1.6, 1.0);
    this.controls = new THREE.OrbitControls(this.camera, canvas);
    this.controls.target.set(0, 0, 0.2);
    this.controls.update();
    this.scene.add(new THREE.AmbientLight(0xffffff, 0.7));
    const sun = new THREE.DirectionalLight(0xffffff, 1.2);
    sun.position.set(2, -3, 5);
    this.scene.add(sun);
    const grid = new THREE.GridHelper(8, 32, 0x98a2b3, 0xd0d5dd);
    grid.rotation.x = Math.PI / 2; // the helper lies in x–z; the floor here is x–y
    this.scene.add(grid);
    this.robot = new THREE.Group();
    this.scene.add(this.robot);
    this.path = null;
    ui.play.onclick = () => this.toggle();
    ui.scrub.oninput = () => { this.seek(Number(ui.scrub.value)); };
    // Draw only when something changed: a software-rendered WebGL canvas redrawn 60 times a
    // second would take a core from the robot's computer.
    this.dirty = true;
    this.controls.addEventListener('change', () => { this.dirty = true; });
    this.last = null;
    const tick = (now) => {
      if (this.playing && this.frames.length) {
        const dt = this.last === null ? 0 : (now - this.last) / 1000;
        this.time += dt * Number(ui.speed.value);
        const end = this.frames[this.frames.length - 1].t;
        if (this.time >= end) { this.time = end; this.playing = false; ui.play.textContent = 'Play'; }
        let i = this.index;
        while (i + 1 < this.frames.length && this.frames[i + 1].t <= this.time) i += 1;
        while (i > 0 && this.frames[i].t > this.time) i -= 1;
        this.show(i);
      }
      this.last = now;
      this.controls.update();
      if (this.dirty) {
        this.renderer.render(this.scene, this.camera);
        this.dirty = false;
      }
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }

  /** Loads a replay (`{experiment, attempt, geometry, frames}`) and shows its first frame. */
  load(replay) {
    if (!this.renderer) return;
    this.frames = replay.frames;
    this.geometry = replay.geometry;
    this.robot.clear();
    const g = replay.geometry;
    const trunk = new THREE.Mesh(
      new THREE.BoxGeometry(...g.trunk_size_m),
      new THREE.MeshStandardMaterial({ color: 0x344054, transparent: true, opacity: 0.85 }),
    );
    trunk.position.set(...g.trunk_centre_m);
    this.trunk = new THREE.Group();
    this.trunk.add(trunk);
    this.robot.add(this.trunk);
    // Per leg three links (coxa, femur, tibia) as cylinders, and a foot sphere.
    this.links = [];
    this.feet = [];
    const unitCylinder = new THREE.CylinderGeometry(1, 1, 1, 12);
    for (let leg = 0; leg < 4; leg += 1) {
      const mat = new THREE.MeshStandardMaterial({ color: LEG_COLOURS[leg] });
      const links = [];
      for (let j = 0; j < 3; j += 1) {
        const m = new THREE.Mesh(unitCylinder, mat);
        m.scale.set(j === 0 ? 0.018 : 0.014, 1, j === 0 ? 0.018 : 0.014);
        this.robot.add(m);
        links.push(m);
      }
      this.links.push(links);
      const foot = new THREE.Mesh(new THREE.SphereGeometry(g.foot_radius_m, 16, 12), mat);
      this.robot.add(foot);
      this.feet.push(foot);
    }
    if (this.path) this.scene.remove(this.path);
    const pts = [];
    for (const f of this.frames) pts.push(f.trunk_position_m[0], f.trunk_position_m[1], 0.001);
    const pathGeometry = new THREE.BufferGeometry();
    pathGeometry.setAttribute('position', new THREE.Float32BufferAttribute(pts, 3));
    this.path = new THREE.Line(pathGeometry, new THREE.LineBasicMaterial({ color: 0xc8102e }));
    this.scene.add(this.path);
    const first = this.frames[0];
    if (first) {
      this.controls.target.set(first.trunk_position_m[0], first.trunk_position_m[1], 0.15);
      this.camera.position.set(first.trunk_position_m[0] - 1.2, first.trunk_position_m[1] - 1.6, 1.0);
    }
    this.ui.scrub.max = String(Math.max(0, this.frames.length - 1));
    this.ui.scrub.disabled = this.ui.play.disabled = this.frames.length === 0;
    this.time = first ? first.t : 0;
    this.playing = false;
    this.ui.play.textContent = 'Play';
    const tracked = first && first.tracked ? 'trunk pose from the position source' : 'trunk attitude from the IMU';
    this.ui.status.textContent = `${this.frames.length} frames, ${tracked}`;
    this.ui.status.dataset.frames = String(this.frames.length);
    this.show(0);
  }

  toggle() {
    if (!this.frames.length) return;
    if (!this.playing && this.index >= this.frames.length - 1) this.seek(0);
    this.playing = !this.playing;
    this.last = null;
    this.ui.play.textContent = this.playing ? 'Pause' : 'Play';
  }

  seek(i) {
    if (!this.frames.length) return;
    this.show(Math.min(Math.max(0, i), this.frames.length - 1));
    this.time = this.frames[this.index].t;
  }

  show(i) {
    this.index = i;
    const f = this.frames[i];
    if (!f) return;
    const [w, x, y, z] = f.trunk_orientation;
    this.trunk.position.set(...f.trunk_position_m);
    this.trunk.quaternion.set(x, y, z, w);
    const up = new THREE.Vector3(0, 1, 0);
    for (let leg = 0; leg < 4; leg += 1) {
      const p = f.legs[leg].map((q) => new THREE.Vector3(...q));
      for (let j = 0; j < 3; j += 1) {
        const a = p[j]; const b = p[j + 1];
        const d = new THREE.Vector3().subVectors(b, a);
        const m = this.links[leg][j];
        m.position.copy(a).addScaledVector(d, 0.5);
        m.scale.y = Math.max(d.length(), 1e-4);
        m.quaternion.setFromUnitVectors(up, d.clone().normalize());
      }
      this.feet[leg].position.copy(p[3]);
    }
    this.ui.scrub.value = String(i);
    this.ui.time.textContent = `${f.t.toFixed(2)} s`;
    this.dirty = true;
  }
}

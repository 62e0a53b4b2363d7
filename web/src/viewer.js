// papilio's web viewer: plays the flights' animated glTF with an orbit camera,
// play/pause, a time slider, playback speed, the tracks as lines, and each
// run's summary and plots. Served by `papilio view`; works offline.
import * as THREE from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";

const state = { ready: false, playing: true, speed: 1, time: 0, duration: 0, errors: [] };
window.papilioViewer = state;  // read by the browser tests

const canvas = document.getElementById("scene");
const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xcfe3f5);
const camera = new THREE.PerspectiveCamera(45, 1, 0.005, 500);  // fov: see frameTheButterfly
const controls = new OrbitControls(camera, canvas);
scene.add(new THREE.HemisphereLight(0xffffff, 0x557744, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
sun.position.set(2, 5, 3);
scene.add(sun);
scene.add(groundGrid(40, 80, 0x6a8a5a, 0x8aa878));

// The ground: a grid of size metres with divisions squares a side, its centre lines in
// centreColour. Each line is drawn as short segments, one per square: a renderer may
// drop a whole segment that passes behind the camera (headless Chromium's SwiftShader
// does), and one long line a side of the grid always would.
function groundGrid(size, divisions, centreColour, colour) {
  const step = size / divisions;
  const half = size / 2;
  const positions = [];
  const colours = [];
  const centre = new THREE.Color(centreColour);
  const other = new THREE.Color(colour);
  for (let i = 0; i <= divisions; i++) {
    const across = -half + i * step;
    const tint = i === divisions / 2 ? centre : other;
    for (let j = 0; j < divisions; j++) {
      const from = -half + j * step;
      positions.push(across, 0, from, across, 0, from + step,  // along z
                     from, 0, across, from + step, 0, across);  // along x
      for (let k = 0; k < 4; k++) colours.push(tint.r, tint.g, tint.b);
    }
  }
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute("position", new THREE.Float32BufferAttribute(positions, 3));
  geometry.setAttribute("color", new THREE.Float32BufferAttribute(colours, 3));
  return new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ vertexColors: true,
                                                                       toneMapped: false }));
}

const play = document.getElementById("play");
const slider = document.getElementById("time");
const speed = document.getElementById("speed");
const clockLabel = document.getElementById("clock");
let mixer = null;
let action = null;
let framing = null;  // api/camera: the follow camera's rule and look-at paths (papilio.framing)
const followBox = document.getElementById("follow");
const followed = document.getElementById("followed");  // which flight the camera follows
const lastTarget = new THREE.Vector3();

function resize() {
  const { clientWidth: w, clientHeight: h } = canvas;
  renderer.setSize(w, h, false);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
}
window.addEventListener("resize", resize);

play.addEventListener("click", () => {
  state.playing = !state.playing;
  play.textContent = state.playing ? "Pause" : "Play";
});
speed.addEventListener("change", () => { state.speed = Number(speed.value); });
slider.addEventListener("input", () => {
  state.time = (Number(slider.value) / 1000) * state.duration;
  if (mixer) mixer.setTime(state.time);
});

function addTracks(runs) {
  for (const run of runs) {
    const points = run.track.map(([x, y, z]) => new THREE.Vector3(x, y, z));
    const line = new THREE.Line(new THREE.BufferGeometry().setFromPoints(points),
                                new THREE.LineBasicMaterial({ color: 0xd9402a }));
    scene.add(line);
  }
}

// Each course's points: translucent spheres of the pass radius, orange until the
// flight passes a point, then green (as papilio render draws them).
const targets = [];  // { mesh, reached_s }
state.targets = 0;
function addTargets(runs) {
  for (const run of runs) {
    if (!run.targets) continue;
    run.targets.forEach(([x, y, z], k) => {
      const mesh = new THREE.Mesh(
        new THREE.SphereGeometry(run.target_radius_m, 24, 16),
        new THREE.MeshStandardMaterial({ color: 0xf28c1a, transparent: true, opacity: 0.35,
                                         depthWrite: false }));
      mesh.position.set(x, y, z);
      scene.add(mesh);
      targets.push({ mesh, reached_s: run.reached_s ? run.reached_s[k] : null });
    });
  }
  state.targets = targets.length;
}

// Each moving target (a follow flight's): an orange sphere of its radius on flight.glb's
// animated empty node of that name, so the animation carries it.
state.movingTargets = 0;
function addMovingTargets(runs, root) {
  for (const run of runs) {
    if (!run.moving_target) continue;
    const node = root.getObjectByName(run.moving_target);
    if (!node) {
      state.errors.push(`flight.glb has no node ${run.moving_target}`);
      continue;
    }
    node.add(new THREE.Mesh(
      new THREE.SphereGeometry(run.target_radius_m, 24, 16),
      new THREE.MeshStandardMaterial({ color: 0xf28c1a, transparent: true, opacity: 0.35,
                                       depthWrite: false })));
    state.movingTargets++;
  }
}

function colourTargets(time) {
  for (const target of targets) {
    const passed = target.reached_s !== null && target.reached_s <= time;
    target.mesh.material.color.setHex(passed ? 0x33bf4d : 0xf28c1a);
  }
}

function showRuns(runs) {
  const panel = document.getElementById("runs");
  for (const run of runs) {
    const section = document.createElement("section");
    const title = document.createElement("h2");
    title.textContent = run.name;
    section.appendChild(title);
    const table = document.createElement("table");
    for (const [key, value] of Object.entries(run.summary)) {
      if (typeof value === "object") continue;
      const row = table.insertRow();
      row.insertCell().textContent = key;
      row.insertCell().textContent =
        typeof value === "number" ? Number(value.toPrecision(6)).toString() : String(value);
    }
    section.appendChild(table);
    for (const plot of run.plots) {
      const image = document.createElement("img");
      image.src = plot;
      image.alt = plot;
      section.appendChild(image);
    }
    panel.appendChild(section);
  }
}

async function start() {
  resize();
  const runs = await (await fetch("api/runs")).json();
  framing = await (await fetch("api/camera")).json();
  showRuns(runs);
  runs.forEach((run, index) => followed.add(new Option(`${index + 1}: ${run.name}`, index)));
  followed.addEventListener("change", frameTheButterfly);
  addTracks(runs);
  addTargets(runs);
  const gltf = await new GLTFLoader().loadAsync("flight.glb");
  scene.add(gltf.scene);
  addMovingTargets(runs, gltf.scene);
  mixer = new THREE.AnimationMixer(gltf.scene);
  const clip = gltf.animations[0];
  action = mixer.clipAction(clip);
  action.play();
  state.duration = clip.duration;
  mixer.setTime(0);
  frameTheButterfly();
  state.ready = true;
}

// The follow camera's look-at point at a flight time: each flight's lookat is
// sampled evenly over it, linear in between; the one followed is chosen.
function lookAt(time, target) {
  const flight = framing.flights[Number(followed.value) || 0];
  const path = flight.lookat;
  const last = path.length - 1;  // at least 1: a flight has two samples or more
  const u = THREE.MathUtils.clamp(time / flight.duration_s, 0, 1) * last;
  const i = Math.min(Math.floor(u), last - 1);
  return target.fromArray(path[i]).lerp(new THREE.Vector3().fromArray(path[i + 1]), u - i);
}

// papilio's framing rule: from MuJoCo's free-camera azimuth and elevation, at the
// distance where the wingspan spans framing.wingspan_share of the viewport's width.
function frameTheButterfly() {
  camera.fov = framing.fovy_deg;
  camera.updateProjectionMatrix();
  const distance = framing.wingspan_m / (2 * framing.wingspan_share
    * Math.tan(THREE.MathUtils.degToRad(framing.fovy_deg) / 2) * camera.aspect);
  const az = THREE.MathUtils.degToRad(framing.azimuth_deg);
  const el = THREE.MathUtils.degToRad(framing.elevation_deg);
  // MuJoCo's view direction (x, y, z) = (cos el cos az, cos el sin az, sin el) is
  // glTF's (x, z, -y); the camera stands `distance` behind the look-at point
  const back = new THREE.Vector3(-Math.cos(el) * Math.cos(az), -Math.sin(el),
                                 Math.cos(el) * Math.sin(az));
  lookAt(state.time, lastTarget);
  controls.target.copy(lastTarget);
  camera.position.copy(lastTarget).addScaledVector(back, distance);
  controls.update();
}

const clock = new THREE.Clock();
function frame() {
  const dt = clock.getDelta();
  if (mixer && state.playing) {
    state.time = (state.time + dt * state.speed) % Math.max(state.duration, 1e-6);
    mixer.setTime(state.time);
    slider.value = String(Math.round((state.time / state.duration) * 1000));
  }
  clockLabel.textContent = `${state.time.toFixed(2)} / ${state.duration.toFixed(2)} s`;
  colourTargets(state.time);
  if (framing && followBox.checked) {  // carry the camera along, keeping the user's view
    const target = lookAt(state.time, new THREE.Vector3());
    const step = target.clone().sub(lastTarget);
    camera.position.add(step);
    controls.target.add(step);
    lastTarget.copy(target);
  }
  controls.update();
  renderer.render(scene, camera);
  requestAnimationFrame(frame);
}

start().catch((error) => {
  state.errors.push(String(error));
  console.error(error);
});
requestAnimationFrame(frame);

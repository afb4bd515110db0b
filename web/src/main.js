// The mcoo map viewer: one page over /api/v1 of the serving `mcoo serve`.
// Loads one pinned map version (?version=N, else the latest at load time):
// the point cloud (binary PLY export), object ellipsoids coloured by class,
// the keyframe trajectory and the road graph; searches, highlights and
// flies to results; shows a node's attributes on click.
//
// The scene is rendered on demand (after a camera change, a data change or
// during a flight), not 60 times a second: a software WebGL renderer and a
// laptop on battery both thank it for that.

import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { Api, ApiError } from './api.js';
import { parsePly } from './ply.js';
import { ClassColors, cssColor, SRGB_TO_LINEAR } from './colors.js';

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(window.location.search);

// ---------------------------------------------------------------- state --

// What the page shows; also the handle the browser test reads
// (web/tests/viewer.test.mjs).
const viewer = {
  state: 'loading',
  version: null,
  stats: { objects: 0, points: 0, keyframes: 0, roads: 0, intersections: 0 },
  errors: [],
  lastSearch: null,
  selected: null,
  flying: false,
  frames: 0,
};
window.mcooViewer = viewer;

function setState(state) {
  viewer.state = state;
  document.body.dataset.state = state;
}

function setStatus(text, { error = false } = {}) {
  const line = $('status');
  line.textContent = text;
  line.classList.toggle('error', error);
  line.title = text;
}

function reportError(what, error) {
  const message = error instanceof ApiError || error instanceof Error ? error.message : String(error);
  viewer.errors.push(`${what}: ${message}`);
  console.error(what, error);
  setStatus(`Error: ${what}: ${message}`, { error: true });
}

function escapeHtml(text) {
  return String(text).replace(/[&<>"']/g, (c) => ({
    '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;',
  })[c]);
}

const formatNumber = (value, digits = 2) =>
  (typeof value === 'number' && Number.isFinite(value) ? value.toFixed(digits) : String(value));
const formatVector = (v, digits = 2) =>
  (Array.isArray(v) ? `[${v.map((x) => formatNumber(x, digits)).join(', ')}]` : '—');

// ------------------------------------------------------------------ api --

let requestedVersion = null;
if (params.has('version')) {
  const text = params.get('version');
  if (/^[1-9][0-9]*$/.test(text)) {
    requestedVersion = Number(text);
  } else {
    // Shown once the page is up; the latest version is loaded instead.
    viewer.errors.push(`?version=${text} is not a version number (an integer >= 1)`);
  }
}
const api = new Api({ token: params.get('token'), version: requestedVersion });

// ---------------------------------------------------------------- scene --

const canvas = $('view');
// preserveDrawingBuffer: the canvas can be read back (screenshots, the
// browser test's pixel check) after the frame was presented.
const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x15191e);

// World frame: x east, y north, z up.
const camera = new THREE.PerspectiveCamera(50, 1, 0.1, 20000);
camera.up.set(0, 0, 1);
camera.position.set(60, -80, 90);
const controls = new OrbitControls(camera, canvas);
controls.target.set(50, 50, 0);
controls.screenSpacePanning = false;
controls.maxPolarAngle = Math.PI * 0.495;

scene.add(new THREE.HemisphereLight(0xf0f4ff, 0x404650, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.6);
sun.position.set(0.5, -0.8, 1.5);
scene.add(sun);

const layers = {
  points: new THREE.Group(),
  objects: new THREE.Group(),
  trajectory: new THREE.Group(),
  roads: new THREE.Group(),
  intersections: new THREE.Group(),
  grid: new THREE.Group(),
};
for (const [name, group] of Object.entries(layers)) {
  group.name = name;
  scene.add(group);
}
// Highlights of search results and of the selected node (always drawn).
const highlights = new THREE.Group();
const selection = new THREE.Group();
scene.add(highlights, selection);

let renderQueued = false;
function requestRender() {
  if (renderQueued) return;
  renderQueued = true;
  requestAnimationFrame(renderFrame);
}

function renderFrame(now) {
  renderQueued = false;
  if (flight) stepFlight(now);
  renderer.render(scene, camera);
  viewer.frames += 1;
}

function resize() {
  const width = window.innerWidth;
  const height = window.innerHeight;
  renderer.setSize(width, height, false);
  camera.aspect = width / Math.max(height, 1);
  camera.updateProjectionMatrix();
  requestRender();
}
window.addEventListener('resize', resize);
controls.addEventListener('change', requestRender);
resize();

// -------------------------------------------------------------- flights --

let flight = null;

// Moves the camera so that the box `box` fills the view, keeping the current
// viewing direction (but not lower than ~25 degrees above the ground).
function flyToBox(box, { duration = 900 } = {}) {
  if (box.isEmpty()) return;
  const center = box.getCenter(new THREE.Vector3());
  const radius = Math.max(box.getSize(new THREE.Vector3()).length() / 2, 4);
  const distance = (radius / Math.sin(THREE.MathUtils.degToRad(camera.fov) / 2)) * 1.1;
  const direction = camera.position.clone().sub(controls.target);
  if (direction.lengthSq() < 1e-9) direction.set(0, -1, 1);
  direction.normalize();
  const minElevation = Math.sin(THREE.MathUtils.degToRad(25));
  if (direction.z < minElevation) {
    const horizontal = new THREE.Vector2(direction.x, direction.y);
    if (horizontal.lengthSq() < 1e-9) horizontal.set(0, -1);
    horizontal.normalize().multiplyScalar(Math.cos(Math.asin(minElevation)));
    direction.set(horizontal.x, horizontal.y, minElevation);
  }
  flight = {
    start: null,
    duration,
    fromPosition: camera.position.clone(),
    fromTarget: controls.target.clone(),
    toPosition: center.clone().addScaledVector(direction, distance),
    toTarget: center,
  };
  viewer.flying = true;
  requestRender();
}

function stepFlight(now) {
  if (flight.start === null) flight.start = now;
  const t = Math.min((now - flight.start) / flight.duration, 1);
  const ease = t < 0.5 ? 4 * t * t * t : 1 - Math.pow(-2 * t + 2, 3) / 2;
  camera.position.lerpVectors(flight.fromPosition, flight.toPosition, ease);
  controls.target.lerpVectors(flight.fromTarget, flight.toTarget, ease);
  controls.update();
  if (t >= 1) {
    flight = null;
    viewer.flying = false;
  } else {
    requestRender();
  }
}

// An object's bounding box from its ellipsoid (centre +- largest semi axis).
function objectBox(object, box = new THREE.Box3()) {
  const a = object.attributes;
  const r = Math.max(...a.semi_axes);
  return box.expandByPoint(new THREE.Vector3(a.center[0] - r, a.center[1] - r, a.center[2] - r))
    .expandByPoint(new THREE.Vector3(a.center[0] + r, a.center[1] + r, a.center[2] + r));
}

// ---------------------------------------------------------------- layers --

const sphere = new THREE.SphereGeometry(1, 24, 16);
const objectMaterial = new THREE.MeshLambertMaterial({ color: 0xffffff });
const objects = { nodes: [], indexById: new Map(), mesh: null, baseColors: [] };

// Set from the map's class list once /map answers.
let classColors = new ClassColors();

function classColor(label) {
  const [r, g, b] = classColors.of(label);
  return new THREE.Color().setRGB(r / 255, g / 255, b / 255, THREE.SRGBColorSpace);
}

function buildObjects(nodes) {
  layers.objects.clear();
  objects.nodes = nodes;
  objects.indexById = new Map(nodes.map((node, i) => [node.id, i]));
  objects.baseColors = nodes.map((node) => classColor(node.attributes.label));
  if (nodes.length === 0) return;
  const mesh = new THREE.InstancedMesh(sphere, objectMaterial, nodes.length);
  const matrix = new THREE.Matrix4();
  const position = new THREE.Vector3();
  const rotation = new THREE.Quaternion();
  const scale = new THREE.Vector3();
  nodes.forEach((node, i) => {
    const a = node.attributes;
    position.fromArray(a.center);
    rotation.fromArray(a.rotation).normalize(); // [qx, qy, qz, qw], map_from_object
    scale.fromArray(a.semi_axes);
    mesh.setMatrixAt(i, matrix.compose(position, rotation, scale));
    mesh.setColorAt(i, objects.baseColors[i]);
  });
  mesh.instanceMatrix.needsUpdate = true;
  mesh.instanceColor.needsUpdate = true;
  mesh.computeBoundingSphere();
  mesh.userData.ids = nodes.map((node) => node.id);
  objects.mesh = mesh;
  layers.objects.add(mesh);
}

// Greys out every object but `keep` (a Set of ids), or restores all colours.
function dimObjects(keep) {
  if (!objects.mesh) return;
  const grey = new THREE.Color(0x2a3038);
  const color = new THREE.Color();
  objects.nodes.forEach((node, i) => {
    color.copy(objects.baseColors[i]);
    if (keep && !keep.has(node.id)) color.lerp(grey, 0.88);
    objects.mesh.setColorAt(i, color);
  });
  objects.mesh.instanceColor.needsUpdate = true;
}

function buildPoints(ply) {
  layers.points.clear();
  if (ply.count === 0) return;
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(ply.positions, 3));
  if (ply.colors) {
    const colors = new Float32Array(ply.colors.length);
    for (let i = 0; i < colors.length; ++i) colors[i] = SRGB_TO_LINEAR[ply.colors[i]];
    geometry.setAttribute('color', new THREE.BufferAttribute(colors, 3));
  }
  geometry.computeBoundingSphere();
  // Round points: a disc texture with an alpha test (no blending, so no
  // sorting of 1e5 points).
  const material = new THREE.PointsMaterial({
    size: Number($('point-size').value),
    sizeAttenuation: true,
    vertexColors: Boolean(ply.colors),
    color: ply.colors ? 0xffffff : 0x9aa5b1,
    map: discTexture,
    alphaTest: 0.5,
  });
  layers.points.add(new THREE.Points(geometry, material));
}

function buildTrajectory(keyframes) {
  layers.trajectory.clear();
  const bySession = new Map();
  for (const keyframe of keyframes) {
    const session = keyframe.attributes.session ?? 0;
    if (!bySession.has(session)) bySession.set(session, []);
    bySession.get(session).push(keyframe);
  }
  const palette = [0xff4fd8, 0x4fe3ff, 0xb6ff4f, 0xffa64f];
  let index = 0;
  const all = [];
  for (const list of bySession.values()) {
    list.sort((a, b) => (a.attributes.timestamp_ns - b.attributes.timestamp_ns) ||
                        (a.attributes.frame_index - b.attributes.frame_index));
    const positions = new Float32Array(list.length * 3);
    list.forEach((keyframe, i) => {
      positions.set(keyframe.attributes.position, 3 * i);
      all.push(...keyframe.attributes.position);
    });
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
    const color = palette[index++ % palette.length];
    layers.trajectory.add(new THREE.Line(geometry, new THREE.LineBasicMaterial({ color })));
  }
  if (all.length > 0) {
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.Float32BufferAttribute(all, 3));
    layers.trajectory.add(new THREE.Points(geometry, new THREE.PointsMaterial({
      color: 0xffffff, size: 4, sizeAttenuation: false,
    })));
  }
}

// Road centre lines, slightly above the road surface so that the road's
// points do not hide them.
function buildRoads(segments) {
  layers.roads.clear();
  const positions = [];
  for (const segment of segments) {
    const line = segment.attributes.centerline || [];
    for (let i = 0; i + 1 < line.length; ++i) {
      positions.push(line[i][0], line[i][1], line[i][2] + 0.08,
                     line[i + 1][0], line[i + 1][1], line[i + 1][2] + 0.08);
    }
  }
  if (positions.length === 0) return;
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.Float32BufferAttribute(positions, 3));
  layers.roads.add(new THREE.LineSegments(geometry,
    new THREE.LineBasicMaterial({ color: 0xf2f5f8 })));
}

const intersectionGeometry = new THREE.CylinderGeometry(1, 1, 0.4, 32).rotateX(Math.PI / 2);
const intersections = { nodes: [], mesh: null };

function buildIntersections(nodes) {
  layers.intersections.clear();
  intersections.nodes = nodes;
  if (nodes.length === 0) return;
  const mesh = new THREE.InstancedMesh(intersectionGeometry,
    new THREE.MeshLambertMaterial({ color: 0xcfd8e3 }), nodes.length);
  const matrix = new THREE.Matrix4();
  const rings = [];
  nodes.forEach((node, i) => {
    const [x, y, z] = node.attributes.position;
    matrix.makeScale(1.6, 1.6, 1).setPosition(x, y, z + 0.2);
    mesh.setMatrixAt(i, matrix);
    const r = node.attributes.radius_m || 0;
    if (r > 0) {
      for (let k = 0; k < 48; ++k) {
        const a0 = (k / 48) * Math.PI * 2;
        const a1 = ((k + 1) / 48) * Math.PI * 2;
        rings.push(x + r * Math.cos(a0), y + r * Math.sin(a0), z + 0.1,
                   x + r * Math.cos(a1), y + r * Math.sin(a1), z + 0.1);
      }
    }
  });
  mesh.instanceMatrix.needsUpdate = true;
  mesh.computeBoundingSphere();
  mesh.userData.ids = nodes.map((node) => node.id);
  intersections.mesh = mesh;
  layers.intersections.add(mesh);
  if (rings.length > 0) {
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.Float32BufferAttribute(rings, 3));
    layers.intersections.add(new THREE.LineSegments(geometry,
      new THREE.LineBasicMaterial({ color: 0xcfd8e3, transparent: true, opacity: 0.45 })));
  }
}

function buildGrid(bounds) {
  layers.grid.clear();
  const min = bounds?.min ?? [-50, -50, 0];
  const max = bounds?.max ?? [50, 50, 0];
  const extent = Math.max(max[0] - min[0], max[1] - min[1], 20);
  const size = Math.ceil((extent + 40) / 10) * 10;
  const grid = new THREE.GridHelper(size, size / 10, 0x3b4653, 0x262d36);
  grid.rotation.x = Math.PI / 2; // GridHelper lies in XZ; the ground is XY.
  grid.position.set((min[0] + max[0]) / 2, (min[1] + max[1]) / 2, Math.min(min[2], 0) - 0.05);
  layers.grid.add(grid);
}

// Objects stand on the ground: the grid goes to the median height of their
// lowest points (ellipsoid centre minus its vertical semi-extent) once they
// are loaded, when there are a few. (A SLAM map's frame is its first
// keyframe, about a body height above the road, and its lowest points are
// noise below it.)
function placeGridOnObjects(nodes) {
  if (nodes.length < 3 || layers.grid.children.length === 0) return;
  const bottoms = nodes.map((node) => {
    const a = node.attributes;
    const q = new THREE.Quaternion().fromArray(a.rotation).normalize();
    const r = new THREE.Matrix4().makeRotationFromQuaternion(q).elements; // column-major
    // Row 2 (z) of the rotation: elements 2, 6, 10.
    const extent = Math.hypot(r[2] * a.semi_axes[0], r[6] * a.semi_axes[1], r[10] * a.semi_axes[2]);
    return a.center[2] - extent;
  }).filter(Number.isFinite).sort((x, y) => x - y);
  if (bottoms.length < 3) return;
  layers.grid.children[0].position.z = bottoms[Math.floor(bottoms.length / 2)] - 0.05;
  requestRender();
}

// ----------------------------------------------------------- highlights --

// A round marker sprite drawn once on a canvas (no image file to fetch).
const dotTexture = (() => {
  const size = 64;
  const c = document.createElement('canvas');
  c.width = c.height = size;
  const g = c.getContext('2d');
  g.fillStyle = '#ffffff';
  g.beginPath();
  g.arc(size / 2, size / 2, size / 2 - 4, 0, Math.PI * 2);
  g.fill();
  g.lineWidth = 6;
  g.strokeStyle = '#000000';
  g.stroke();
  const texture = new THREE.CanvasTexture(c);
  texture.colorSpace = THREE.SRGBColorSpace;
  return texture;
})();

// A plain white disc for round points.
const discTexture = (() => {
  const size = 32;
  const c = document.createElement('canvas');
  c.width = c.height = size;
  const g = c.getContext('2d');
  g.fillStyle = '#ffffff';
  g.beginPath();
  g.arc(size / 2, size / 2, size / 2 - 1, 0, Math.PI * 2);
  g.fill();
  return new THREE.CanvasTexture(c);
})();

// An outline shell around the ellipsoid, a pin above it and a marker that
// keeps its screen size, so that a result is visible from across the map.
function markObject(group, object, color) {
  const a = object.attributes;
  const outline = new THREE.Mesh(sphere, new THREE.MeshBasicMaterial({
    color, side: THREE.BackSide,
  }));
  const grow = 1.25;
  outline.position.fromArray(a.center);
  outline.quaternion.fromArray(a.rotation).normalize();
  outline.scale.set(a.semi_axes[0] * grow + 0.08, a.semi_axes[1] * grow + 0.08,
                    a.semi_axes[2] * grow + 0.08);
  outline.userData.id = object.id;
  const top = a.center[2] + Math.max(...a.semi_axes);
  const pinHeight = 4;
  const pinGeometry = new THREE.BufferGeometry().setFromPoints([
    new THREE.Vector3(a.center[0], a.center[1], top),
    new THREE.Vector3(a.center[0], a.center[1], top + pinHeight),
  ]);
  const pin = new THREE.Line(pinGeometry, new THREE.LineBasicMaterial({ color }));
  const marker = new THREE.Sprite(new THREE.SpriteMaterial({
    map: dotTexture, color, sizeAttenuation: false, depthTest: false,
  }));
  marker.position.set(a.center[0], a.center[1], top + pinHeight);
  marker.scale.set(0.022, 0.022, 1);
  marker.renderOrder = 10;
  marker.userData.id = object.id;
  group.add(outline, pin, marker);
}

// Eigen-decomposition of a symmetric 3x3 matrix (cyclic Jacobi): the
// eigenvalues and the eigenvectors as the columns of a THREE.Matrix4's
// rotation part.
function symmetricEigen3(m) {
  const a = m.map((row) => row.slice());
  const v = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];
  for (let sweep = 0; sweep < 50; sweep += 1) {
    const off = Math.abs(a[0][1]) + Math.abs(a[0][2]) + Math.abs(a[1][2]);
    if (off <= 1e-15 * (Math.abs(a[0][0]) + Math.abs(a[1][1]) + Math.abs(a[2][2]))) break;
    for (const [p, q] of [[0, 1], [0, 2], [1, 2]]) {
      if (a[p][q] === 0) continue;
      const theta = (a[q][q] - a[p][p]) / (2 * a[p][q]);
      const t = Math.sign(theta || 1) / (Math.abs(theta) + Math.sqrt(theta * theta + 1));
      const c = 1 / Math.sqrt(t * t + 1);
      const sn = t * c;
      for (let k = 0; k < 3; k += 1) {
        const akp = a[k][p];
        const akq = a[k][q];
        a[k][p] = c * akp - sn * akq;
        a[k][q] = sn * akp + c * akq;
      }
      for (let k = 0; k < 3; k += 1) {
        const apk = a[p][k];
        const aqk = a[q][k];
        a[p][k] = c * apk - sn * aqk;
        a[q][k] = sn * apk + c * aqk;
      }
      for (let k = 0; k < 3; k += 1) {
        const vkp = v[k][p];
        const vkq = v[k][q];
        v[k][p] = c * vkp - sn * vkq;
        v[k][q] = sn * vkp + c * vkq;
      }
    }
  }
  return { values: [a[0][0], a[1][1], a[2][2]], vectors: v };
}

// The 3-sigma ellipsoid of an object's centre covariance (metadata
// `centre_covariance`, m^2), as a wireframe around its centre; null when the
// node has none or it is malformed.
function uncertaintyShell(node, color) {
  const cov = node.metadata?.centre_covariance;
  const center = node.attributes?.center;
  if (!Array.isArray(cov) || cov.length !== 3 || !Array.isArray(center)) return null;
  if (!cov.every((row) => Array.isArray(row) && row.length === 3 &&
                          row.every((x) => Number.isFinite(x)))) return null;
  const { values, vectors } = symmetricEigen3(cov);
  if (!values.every((x) => x > 0)) return null;
  const basis = new THREE.Matrix4().set(
    vectors[0][0], vectors[0][1], vectors[0][2], 0,
    vectors[1][0], vectors[1][1], vectors[1][2], 0,
    vectors[2][0], vectors[2][1], vectors[2][2], 0,
    0, 0, 0, 1);
  if (basis.determinant() < 0) basis.scale(new THREE.Vector3(1, 1, -1));
  // Drawn over everything: the shell is often inside the object's own.
  const shell = new THREE.Mesh(sphere, new THREE.MeshBasicMaterial({
    color, wireframe: true, depthTest: false, transparent: true, opacity: 0.8,
  }));
  shell.renderOrder = 9;
  shell.position.fromArray(center);
  shell.quaternion.setFromRotationMatrix(basis);
  shell.scale.set(...values.map((x) => 3 * Math.sqrt(x)));
  shell.userData.uncertainty = true;
  return shell;
}

function clearGroup(group) {
  for (const child of group.children) {
    // The unit sphere is shared by every ellipsoid; the rest is per marker.
    if (child.geometry && child.geometry !== sphere) child.geometry.dispose();
    child.material?.dispose();
  }
  group.clear();
}

// -------------------------------------------------------------- search --

function renderResults(answer, text) {
  const list = $('results');
  list.replaceChildren();
  for (const [rank, result] of answer.results.entries()) {
    const item = document.createElement('li');
    item.dataset.id = String(result.id);
    const score = typeof result.score === 'number' ? result.score.toFixed(2) : '';
    item.innerHTML = `<span class="rank">${rank + 1}.</span><span class="swatch" style="background:${cssColor(classColors.of(result.label || ''))}"></span>` +
      `<span class="name">${escapeHtml(result.label || result.type)}</span>` +
      `<span class="score">${score}</span><span class="id muted">#${result.id}</span>`;
    item.title = `${result.type} ${result.id} at ${formatVector(result.position)}`;
    item.addEventListener('click', () => selectNode(result.id, { fly: true }));
    list.append(item);
  }
  const method = answer.method ? `, ${answer.method}` : '';
  const took = typeof answer.took_ms === 'number' ? `, ${answer.took_ms.toFixed(1)} ms` : '';
  $('search-info').textContent = answer.results.length === 0
    ? `No match for ${text}${method ? ` (${answer.method})` : ''}.`
    : `${answer.results.length} result${answer.results.length === 1 ? '' : 's'} for ${text} (${answer.layer || 'object'}${method}${took})`;
  $('clear-search').hidden = false;
}

async function runSearch(text) {
  text = text.trim();
  if (!text) {
    clearSearch();
    return;
  }
  $('search').value = text;
  setStatus(`Searching “${text}”…`);
  try {
    showSearch(await api.search(text, 100), `“${text}”`);
  } catch (error) {
    reportError(`search “${text}”`, error);
  }
}

// The objects whose embeddings are nearest a node's own (the node first,
// at similarity 1).
async function searchSimilar(id, label) {
  const what = `objects like ${label ? `“${label}” ` : ''}#${id}`;
  setStatus(`Searching ${what}…`);
  try {
    const details = await api.nodeWithEmbedding(id);
    const embedding = details.node.embedding;
    if (!Array.isArray(embedding) || embedding.length === 0) {
      setStatus(`#${id} has no embedding`);
      return;
    }
    const layer = details.node.layer === 'point' ? 'segment' : 'object';
    $('search').value = '';
    showSearch(await api.searchEmbedding(embedding, 20, layer), what);
  } catch (error) {
    reportError(`search ${what}`, error);
  }
}

// Lists a search answer, highlights and frames its results.
function showSearch(answer, what) {
  const ids = answer.results.map((result) => result.id);
  viewer.lastSearch = { text: what, ids, method: answer.method, count: ids.length };
  renderResults(answer, what);
  clearGroup(highlights);
  const box = new THREE.Box3();
  for (const result of answer.results) {
    const index = objects.indexById.get(result.id);
    if (index !== undefined) {
      markObject(highlights, objects.nodes[index], 0xffd23f);
      objectBox(objects.nodes[index], box);
    } else if (Array.isArray(result.position)) {
      box.expandByPoint(new THREE.Vector3().fromArray(result.position));
    }
  }
  dimObjects(ids.length > 0 ? new Set(ids) : null);
  if (!box.isEmpty()) flyToBox(box);
  setStatus(ids.length > 0
    ? `${ids.length} result${ids.length === 1 ? '' : 's'} for ${what} highlighted`
    : `Nothing matches ${what}`);
  requestRender();
}

function clearSearch() {
  viewer.lastSearch = null;
  $('results').replaceChildren();
  $('search-info').textContent = '';
  $('clear-search').hidden = true;
  clearGroup(highlights);
  dimObjects(null);
  requestRender();
}

$('search-form').addEventListener('submit', (event) => {
  event.preventDefault();
  runSearch($('search').value);
});
$('clear-search').addEventListener('click', () => {
  $('search').value = '';
  clearSearch();
});

// ------------------------------------------------------ attribute panel --

const nodeLink = (id, text) =>
  `<span class="link" data-node="${escapeHtml(id)}">${escapeHtml(text ?? `#${id}`)}</span>`;

function attributeRows(node) {
  const a = node.attributes || {};
  const rows = [];
  const add = (name, value) => rows.push([name, value]);
  add('id', `<code>${node.id}</code>`);
  add('type', escapeHtml(`${node.type} (${node.layer} layer)`));
  if (node.label) add('label', escapeHtml(node.label));
  switch (node.type) {
    case 'object':
    case 'segment':
      add('score', formatNumber(a.label_score, 3));
      add('centre', formatVector(a.center));
      if (typeof node.metadata?.centre_sigma_m === 'number') {
        // The estimator's uncertainty of the centre (largest standard deviation).
        add('centre σ', `${formatNumber(node.metadata.centre_sigma_m, 2)} m`);
      }
      if (a.semi_axes) add('semi axes', `${formatVector(a.semi_axes)} m`);
      if (a.half_extent) add('half extent', `${formatVector(a.half_extent)} m`);
      if (a.rotation) add('rotation', `${formatVector(a.rotation, 3)} (qx qy qz qw)`);
      add('observations', escapeHtml(a.observation_count));
      if (a.first_seen_ns !== undefined) {
        add('seen', `${formatNumber(a.first_seen_ns / 1e9, 1)} – ${formatNumber(a.last_seen_ns / 1e9, 1)} s`);
      }
      if (a.point_count !== undefined) add('points', escapeHtml(a.point_count));
      if (a.session) add('session', nodeLink(a.session));
      break;
    case 'keyframe':
      add('position', formatVector(a.position));
      add('rotation', `${formatVector(a.rotation, 3)} (qx qy qz qw)`);
      add('time', `${formatNumber(a.timestamp_ns / 1e9, 2)} s (frame ${a.frame_index})`);
      if (a.session) add('session', nodeLink(a.session));
      break;
    case 'road_segment':
      add('width', `${formatNumber(a.width_m, 1)} m`);
      add('centre line', `${(a.centerline || []).length} points`);
      break;
    case 'intersection':
      add('position', formatVector(a.position));
      add('radius', `${formatNumber(a.radius_m, 1)} m`);
      break;
    default:
      for (const [name, value] of Object.entries(a)) {
        if (name === 'points') continue;
        add(escapeHtml(name), escapeHtml(typeof value === 'object' ? JSON.stringify(value) : value));
      }
  }
  if (node.has_embedding !== undefined) {
    add('embedding', node.has_embedding
      ? `yes — <span class="link" id="similar" data-similar="${escapeHtml(node.id)}">find similar objects</span>`
      : 'no');
  }
  return rows;
}

function renderPanel(details) {
  const node = details.node;
  const rows = attributeRows(node)
    .map(([name, value]) => `<tr><td>${name}</td><td>${value}</td></tr>`).join('');
  const parts = [`<h2>${escapeHtml(node.label || node.type)}</h2><table>${rows}</table>`];
  if (node.metadata && Object.keys(node.metadata).length > 0) {
    parts.push(`<div class="heading">Metadata</div><code>${escapeHtml(JSON.stringify(node.metadata))}</code>`);
  }
  parts.push('<div class="heading">Parent</div>');
  parts.push(details.parent
    ? `<ul><li>${nodeLink(details.parent.id, `${details.parent.label || details.parent.type} (${details.parent.type})`)}</li></ul>`
    : '<ul><li class="muted">none</li></ul>');
  if (details.children_total > 0) {
    const shown = details.children.slice(0, 20).map((child) =>
      `<li>${nodeLink(child.id, `${child.label || child.type} (${child.type})`)}</li>`).join('');
    const more = details.children_total > 20 ? `<li class="muted">… ${details.children_total - 20} more</li>` : '';
    parts.push(`<div class="heading">Children (${details.children_total})</div><ul>${shown}${more}</ul>`);
  }
  const edges = details.edges || [];
  const byType = new Map();
  for (const edge of edges) byType.set(edge.type, (byType.get(edge.type) || 0) + 1);
  const summary = [...byType.entries()].map(([type, count]) => `${escapeHtml(type)} ${count}`).join(', ');
  const edgeItems = edges.slice(0, 40).map((edge) => {
    const other = edge.source === node.id ? edge.target : edge.source;
    const arrow = edge.source === node.id ? '→' : '←';
    const weight = typeof edge.weight === 'number' ? ` <span class="muted">(${formatNumber(edge.weight, 2)})</span>` : '';
    return `<li>${escapeHtml(edge.type)} ${arrow} ${nodeLink(other)}${weight}</li>`;
  }).join('');
  const moreEdges = edges.length > 40 ? `<li class="muted">… ${edges.length - 40} more</li>` : '';
  parts.push(`<div class="heading">Edges (${edges.length}${summary ? `: ${summary}` : ''})</div><ul>${edgeItems}${moreEdges}</ul>`);
  $('panel-body').innerHTML = parts.join('');
  $('panel').hidden = false;
  $('panel').dataset.id = String(node.id);
}

$('panel-body').addEventListener('click', (event) => {
  const similar = event.target.closest('[data-similar]');
  if (similar) {
    const node = viewer.selected?.node;
    searchSimilar(Number(similar.dataset.similar), node?.label);
    return;
  }
  const link = event.target.closest('[data-node]');
  if (link) selectNode(Number(link.dataset.node), { fly: true });
});
$('panel-close').addEventListener('click', () => {
  $('panel').hidden = true;
  viewer.selected = null;
  clearGroup(selection);
  for (const item of $('results').children) item.classList.remove('selected');
  requestRender();
});

let selectSerial = 0;
async function selectNode(id, { fly = false } = {}) {
  const serial = ++selectSerial;
  for (const item of $('results').children) {
    item.classList.toggle('selected', item.dataset.id === String(id));
  }
  clearGroup(selection);
  const index = objects.indexById.get(id);
  if (index !== undefined) {
    markObject(selection, objects.nodes[index], 0x4fe3ff);
    if (fly) flyToBox(objectBox(objects.nodes[index]));
  }
  requestRender();
  try {
    const details = await api.node(id);
    if (serial !== selectSerial) return; // A later click won.
    viewer.selected = details;
    renderPanel(details);
    const shell = uncertaintyShell(details.node, 0xff8c42);
    if (shell) {
      selection.add(shell);
      requestRender();
    }
    if (index === undefined && fly && Array.isArray(details.node.position)) {
      const p = new THREE.Vector3().fromArray(details.node.position);
      flyToBox(new THREE.Box3(p.clone().subScalar(6), p.clone().addScalar(6)));
    }
    setStatus(`Selected ${details.node.type} ${details.node.label ? `“${details.node.label}” ` : ''}#${id}`);
  } catch (error) {
    reportError(`node ${id}`, error);
  }
}

// --------------------------------------------------------------- picking --

const raycaster = new THREE.Raycaster();
let pointerDown = null;
canvas.addEventListener('pointerdown', (event) => {
  pointerDown = { x: event.clientX, y: event.clientY };
});
canvas.addEventListener('pointerup', (event) => {
  if (!pointerDown) return;
  const moved = Math.hypot(event.clientX - pointerDown.x, event.clientY - pointerDown.y);
  pointerDown = null;
  if (moved > 4) return; // A drag of the orbit controls, not a click.
  pick(event.clientX, event.clientY);
});

// The node under a screen position: object ellipsoids and the result
// markers first, then intersections.
function nodeAt(clientX, clientY) {
  const rect = canvas.getBoundingClientRect();
  const ndc = new THREE.Vector2(((clientX - rect.left) / rect.width) * 2 - 1,
    -((clientY - rect.top) / rect.height) * 2 + 1);
  raycaster.setFromCamera(ndc, camera);
  const targets = [];
  if (layers.objects.visible && objects.mesh) targets.push(objects.mesh);
  targets.push(...highlights.children.filter((child) => child.isSprite));
  if (layers.intersections.visible && intersections.mesh) targets.push(intersections.mesh);
  const hits = raycaster.intersectObjects(targets, false);
  for (const hit of hits) {
    if (hit.object.userData.id !== undefined) return hit.object.userData.id;
    if (hit.instanceId !== undefined && hit.object.userData.ids) {
      return hit.object.userData.ids[hit.instanceId];
    }
  }
  return null;
}

function pick(clientX, clientY) {
  const id = nodeAt(clientX, clientY);
  if (id !== null) selectNode(id);
}

// Client pixel position of a node's centre (for the browser test and for
// anyone scripting the page), or null when it is off screen.
viewer.screenPositionOf = (id) => {
  const index = objects.indexById.get(id);
  if (index === undefined) return null;
  const p = new THREE.Vector3().fromArray(objects.nodes[index].attributes.center).project(camera);
  if (p.z < -1 || p.z > 1 || Math.abs(p.x) > 1 || Math.abs(p.y) > 1) return null;
  const rect = canvas.getBoundingClientRect();
  return { x: rect.left + ((p.x + 1) / 2) * rect.width, y: rect.top + ((1 - p.y) / 2) * rect.height };
};
viewer.nodeAt = nodeAt;
viewer.search = runSearch;
viewer.searchSimilar = searchSimilar;
viewer.select = selectNode;

// ------------------------------------------------------- layers, legend --

for (const box of document.querySelectorAll('#layers input[data-layer]')) {
  box.addEventListener('change', () => {
    layers[box.dataset.layer].visible = box.checked;
    requestRender();
  });
}
$('point-size').addEventListener('input', () => {
  for (const child of layers.points.children) child.material.size = Number($('point-size').value);
  requestRender();
});

function renderLegend(labels) {
  const legend = $('legend');
  legend.replaceChildren();
  for (const entry of labels.filter((l) => l.type === 'object')) {
    const item = document.createElement('li');
    item.dataset.label = entry.label;
    item.dataset.color = cssColor(classColors.of(entry.label));
    item.innerHTML = `<span class="swatch" style="background:${item.dataset.color}"></span>` +
      `${escapeHtml(entry.label)} <span class="muted">${entry.count}</span>`;
    item.title = `Search “${entry.label}”`;
    item.addEventListener('click', () => runSearch(entry.label));
    legend.append(item);
  }
}

// -------------------------------------------------------------- versions --

function renderVersions(map) {
  const select = $('version');
  select.replaceChildren();
  const latest = document.createElement('option');
  latest.value = '';
  latest.textContent = `latest (v${map.latest_version})`;
  select.append(latest);
  for (const info of [...map.versions].reverse()) {
    const option = document.createElement('option');
    option.value = String(info.version);
    const when = info.time ? info.time.replace('T', ' ').replace('Z', ' UTC') : '';
    option.textContent = `v${info.version} · ${info.command || 'commit'} · ${when} · ${info.node_count} nodes`;
    option.title = info.message || '';
    select.append(option);
  }
  select.value = requestedVersion === null ? '' : String(requestedVersion);
  select.disabled = false;
}

$('version').addEventListener('change', () => {
  const value = $('version').value;
  const next = new URLSearchParams(window.location.search);
  if (value) next.set('version', value); else next.delete('version');
  window.location.search = next.toString();
});

// Versions committed while the page is open: offered in the selector (the
// scene stays on its pinned version until the user picks another).
let knownLatest = null;
async function pollVersions() {
  try {
    const health = await api.health();
    if (knownLatest !== null && health.latest_version > knownLatest) {
      knownLatest = health.latest_version;
      const map = await api.map({ version: undefined });
      renderVersions(map);
      setStatus(`Version ${health.latest_version} of the map was committed; pick it in the version list`);
    }
  } catch (error) {
    // Polling errors are not worth a red status line; the next poll retries.
  }
}

// ------------------------------------------------------------------ load --

function frameBounds(bounds) {
  if (!bounds) return;
  const box = new THREE.Box3(new THREE.Vector3().fromArray(bounds.min),
    new THREE.Vector3().fromArray(bounds.max));
  // Look from the south, ~50 degrees above the ground.
  const center = box.getCenter(new THREE.Vector3());
  const radius = Math.max(box.getSize(new THREE.Vector3()).length() / 2, 10);
  const distance = radius / Math.sin(THREE.MathUtils.degToRad(camera.fov) / 2) * 0.85;
  const direction = new THREE.Vector3(0.25, -0.62, 0.75).normalize();
  controls.target.copy(center);
  camera.position.copy(center).addScaledVector(direction, distance);
  camera.far = Math.max(20000, distance * 10);
  camera.updateProjectionMatrix();
  controls.update();
  requestRender();
}

async function load() {
  const started = performance.now();
  setState('loading');
  setStatus('Loading map…');
  let map;
  try {
    map = await api.map();
  } catch (error) {
    reportError('map', error);
    setState('error');
    return;
  }
  // Pin the version for every later request.
  api.version = map.version;
  viewer.version = map.version;
  knownLatest = map.latest_version;
  $('map-name').textContent = `${map.environment?.name ?? ''} · v${map.version}`;
  document.title = `mcoo · ${map.environment?.name ?? 'map'} v${map.version}`;
  renderVersions(map);
  classColors = new ClassColors((map.labels || []).filter((l) => l.type === 'object').map((l) => l.label));
  renderLegend(map.labels || []);
  // The core extent (without the few far points a SLAM map triangulates
  // near the horizon) when the server gives one.
  const extent = map.summary?.core_bounds ?? map.summary?.bounds;
  buildGrid(extent);
  frameBounds(extent);

  const pageSize = Math.min(map.limits?.max_page_size || 1000, 1000);
  const progress = {};
  const showProgress = () => {
    const parts = Object.entries(progress).map(([name, text]) => `${name} ${text}`);
    setStatus(`Loading v${map.version}: ${parts.join(', ')}`);
  };
  const task = async (name, run) => {
    progress[name] = '…';
    showProgress();
    try {
      await run((done, total) => {
        progress[name] = total === undefined ? `${done}` : `${done}/${total}`;
        showProgress();
      });
      progress[name] = 'done';
      requestRender();
    } catch (error) {
      progress[name] = 'failed';
      viewer.errors.push(`${name}: ${error.message}`);
      console.error(name, error);
    }
  };
  await Promise.all([
    task('objects', async (onProgress) => {
      const nodes = await api.listAll('object', pageSize, onProgress);
      buildObjects(nodes);
      placeGridOnObjects(nodes);
      viewer.stats.objects = nodes.length;
      $('count-objects').textContent = String(nodes.length);
    }),
    task('points', async (onProgress) => {
      onProgress('downloading');
      const ply = parsePly(await api.points());
      buildPoints(ply);
      viewer.stats.points = ply.count;
      $('count-points').textContent = ply.count.toLocaleString('en');
    }),
    task('keyframes', async (onProgress) => {
      const nodes = await api.listAll('keyframe', pageSize, onProgress);
      buildTrajectory(nodes);
      viewer.stats.keyframes = nodes.length;
      $('count-keyframes').textContent = String(nodes.length);
    }),
    task('roads', async (onProgress) => {
      const nodes = await api.listAll('road_segment', pageSize, onProgress);
      buildRoads(nodes);
      viewer.stats.roads = nodes.length;
      $('count-roads').textContent = String(nodes.length);
    }),
    task('intersections', async (onProgress) => {
      const nodes = await api.listAll('intersection', pageSize, onProgress);
      buildIntersections(nodes);
      viewer.stats.intersections = nodes.length;
      $('count-intersections').textContent = String(nodes.length);
    }),
  ]);
  requestRender();
  const seconds = ((performance.now() - started) / 1000).toFixed(2);
  const s = viewer.stats;
  const summary = `${map.environment?.name ?? 'map'} v${map.version}${map.version < map.latest_version ? ` (latest v${map.latest_version})` : ''}: ` +
    `${s.objects} objects, ${s.points.toLocaleString('en')} points, ${s.keyframes} keyframes, ` +
    `${s.roads} road segments, ${s.intersections} intersections, loaded in ${seconds} s`;
  if (viewer.errors.length > 0) {
    setStatus(`${summary}. Errors: ${viewer.errors.join('; ')}`, { error: true });
  } else {
    setStatus(summary);
  }
  setState('ready');
  setInterval(pollVersions, 10000);
}

load();

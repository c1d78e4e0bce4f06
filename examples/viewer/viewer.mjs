// den's glTF viewer (three.js, pinned in package.json). Query parameters (all optional but model):
//   model     URL of the .glb (relative to this page or absolute on this server)
//   camera    JSON of a pinhole camera as in den's scene.json: {"width", "height", "fx", "fy", "cx", "cy",
//             "camera_to_world": 16 numbers, row-major, OpenCV convention (x right, y down, z forward)}; pixel
//             (0, 0) is the top-left corner of the top-left pixel. Default: 512 x 512, looking at the model's
//             bounding sphere from +z.
//   lighting  "neutral" (default): three's RoomEnvironment as the image-based light (PMREM, sigma 0.04), no
//             punctual lights, Khronos PBR Neutral tone mapping (THREE.NeutralToneMapping, exposure 1), output
//             sRGB; "unlit": the base colour texture times baseColorFactor only (MeshBasicMaterial), no tone
//             mapping: the sRGB base colour itself, the display value a test can predict exactly.
//   background  "transparent" (default, alpha 0) or "black".
// The canvas is width x height CSS pixels at device pixel ratio 1, without antialiasing, so a pixel is covered
// exactly when its centre is (as den's camera rays through pixel centres). When the frame is drawn,
// document.title becomes "rendered" (or "error: ..." on failure) for a headless driver to wait on.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { RoomEnvironment } from 'three/addons/environments/RoomEnvironment.js';

const params = new URLSearchParams(window.location.search);

function fail(message) {
  document.title = `error: ${message}`;
  document.getElementById('status').textContent = message;
  console.error(message);
}

// OpenCV camera-to-world -> three's camera matrix (camera looks down -z with y up): flip the y and z axes.
function cameraMatrix(c2w) {
  const m = new THREE.Matrix4();
  m.set(...c2w);
  return m.multiply(new THREE.Matrix4().makeScale(1, -1, -1));
}

// Projection of a pinhole camera (pixels, origin at the top-left corner) into three's clip space.
function projectionMatrix(cam, near, far) {
  const { width: W, height: H, fx, fy, cx, cy } = cam;
  const p = new THREE.Matrix4();
  p.set(2 * fx / W, 0, 1 - 2 * cx / W, 0,
        0, 2 * fy / H, 2 * cy / H - 1, 0,
        0, 0, -(far + near) / (far - near), -2 * far * near / (far - near),
        0, 0, -1, 0);
  return p;
}

function defaultCamera(sphere) {
  const W = 512, H = 512, f = 1.2 * W;
  const d = sphere.radius * 3 + 1e-6;
  const c = sphere.center;
  // Looking down -z from +z: OpenCV axes x right, y down (world -y), z forward (world -z).
  return { width: W, height: H, fx: f, fy: f, cx: W / 2, cy: H / 2,
           camera_to_world: [1, 0, 0, c.x, 0, -1, 0, c.y, 0, 0, -1, c.z + d, 0, 0, 0, 1] };
}

function unlit(root) {
  root.traverse((o) => {
    if (!o.isMesh) return;
    const old = o.material;
    o.material = new THREE.MeshBasicMaterial({ map: old.map, color: old.color, side: old.side });
    old.dispose();
  });
}

async function main() {
  const model = params.get('model');
  if (!model) return fail('no ?model= given');
  const lighting = params.get('lighting') ?? 'neutral';
  if (!['neutral', 'unlit'].includes(lighting)) return fail(`unknown lighting ${lighting}`);
  const gltf = await new GLTFLoader().loadAsync(model);
  const scene = new THREE.Scene();
  scene.add(gltf.scene);
  scene.updateMatrixWorld(true);
  const sphere = new THREE.Box3().setFromObject(gltf.scene).getBoundingSphere(new THREE.Sphere());
  const cam = params.has('camera') ? JSON.parse(params.get('camera')) : defaultCamera(sphere);
  for (const k of ['width', 'height', 'fx', 'fy', 'cx', 'cy'])
    if (!(typeof cam[k] === 'number' && Number.isFinite(cam[k]))) return fail(`camera.${k} missing or not a number`);
  if (!(Array.isArray(cam.camera_to_world) && cam.camera_to_world.length === 16))
    return fail('camera.camera_to_world must be 16 numbers');

  const renderer = new THREE.WebGLRenderer({ antialias: false, alpha: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(1);
  renderer.setSize(cam.width, cam.height);
  renderer.outputColorSpace = THREE.SRGBColorSpace;
  renderer.toneMapping = THREE.NoToneMapping;
  const background = params.get('background') ?? 'transparent';
  renderer.setClearColor(0x000000, background === 'black' ? 1 : 0);
  document.body.appendChild(renderer.domElement);

  if (lighting === 'unlit') {
    unlit(gltf.scene);
  } else {
    renderer.toneMapping = THREE.NeutralToneMapping;
    renderer.toneMappingExposure = 1;
    const pmrem = new THREE.PMREMGenerator(renderer);
    scene.environment = pmrem.fromScene(new RoomEnvironment(), 0.04).texture;
    pmrem.dispose();
  }

  const camera = new THREE.PerspectiveCamera();
  camera.matrixAutoUpdate = false;
  camera.matrix.copy(cameraMatrix(cam.camera_to_world));
  camera.updateMatrixWorld(true);
  const eye = new THREE.Vector3().setFromMatrixPosition(camera.matrixWorld);
  const dist = eye.distanceTo(sphere.center);
  const near = Math.max(1e-4 * sphere.radius, 0.5 * (dist - sphere.radius));
  const far = 2 * (dist + sphere.radius);
  camera.projectionMatrix.copy(projectionMatrix(cam, near, far));
  camera.projectionMatrixInverse.copy(camera.projectionMatrix).invert();

  renderer.render(scene, camera);
  // Two animation frames: the canvas is composited before a screenshot is taken.
  await new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)));
  document.title = 'rendered';
}

main().catch((e) => fail(e && e.message ? e.message : String(e)));

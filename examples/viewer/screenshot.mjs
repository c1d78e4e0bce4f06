// Render a .glb in the viewer page with headless Chromium and save the frame as a PNG.
// Usage:
//   node screenshot.mjs --model FILE.glb --out SHOT.png [--camera CAMERA.json] [--lighting neutral|unlit]
//                       [--background transparent|black] [--chromium PATH] [--timeout-ms 120000]
// CAMERA.json is a pinhole camera as in den's scene.json ({"width", "height", "fx", "fy", "cx", "cy",
// "camera_to_world"}; OpenCV convention); without it the viewer's default camera (512 x 512) is used.
// The script serves this folder and the model over a local HTTP server (node's http module, 127.0.0.1, a free
// port), starts Chromium headless with SwiftShader WebGL (--use-angle=swiftshader --enable-unsafe-swiftshader),
// drives it over the DevTools protocol on a pipe (--remote-debugging-pipe): a viewport of the camera's size at
// device scale 1 and a transparent default background, navigates to index.html, waits until the page's title
// is "rendered", and captures the viewport. Prints {"out", "width", "height", "seconds"} as JSON. Exits non-zero
// (with the page's console on stderr) when the page reports an error or the timeout passes.
import { spawn } from 'node:child_process';
import { createReadStream, existsSync, mkdtempSync, readFileSync, rmSync, statSync, writeFileSync } from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const started = Date.now();

function option(name, fallback) {
  const i = process.argv.indexOf(`--${name}`);
  return i >= 0 && i + 1 < process.argv.length ? process.argv[i + 1] : fallback;
}
function die(message) {
  console.error(`screenshot.mjs: ${message}`);
  process.exit(1);
}

const model = option('model');
const out = option('out');
if (!model || !out) die('usage: node screenshot.mjs --model FILE.glb --out SHOT.png [--camera CAMERA.json] ...');
if (!existsSync(model)) die(`no such model file: ${model}`);
const cameraFile = option('camera');
const camera = cameraFile ? JSON.parse(readFileSync(cameraFile, 'utf8')) : null;
const width = camera ? camera.width : 512, height = camera ? camera.height : 512;
const lighting = option('lighting', 'neutral');
const background = option('background', 'transparent');
const chromium = option('chromium', process.env.CHROMIUM ?? 'chromium');
const timeoutMs = Number(option('timeout-ms', '120000'));

// ---- the local server: /model.glb is the model, everything else comes from this folder.
const types = { '.html': 'text/html', '.js': 'text/javascript', '.mjs': 'text/javascript', '.json': 'application/json',
                '.glb': 'model/gltf-binary', '.png': 'image/png' };
const server = http.createServer((req, res) => {
  const url = new URL(req.url, 'http://localhost');
  let file = url.pathname === '/model.glb' ? path.resolve(model) : path.join(here, decodeURIComponent(url.pathname));
  if (url.pathname !== '/model.glb' && !file.startsWith(here + path.sep)) file = '';
  if (!file || !existsSync(file) || !statSync(file).isFile()) {
    res.writeHead(404).end('not found');
    return;
  }
  res.writeHead(200, { 'Content-Type': types[path.extname(file)] ?? 'application/octet-stream',
                       'Cache-Control': 'no-store' });
  createReadStream(file).pipe(res);
});
await new Promise((resolve) => server.listen(0, '127.0.0.1', resolve));
const query = new URLSearchParams({ model: '/model.glb', lighting, background });
if (camera) query.set('camera', JSON.stringify(camera));
const pageUrl = `http://127.0.0.1:${server.address().port}/index.html?${query}`;

// ---- Chromium over the DevTools protocol on fds 3 (to the browser) and 4 (from it), NUL-separated JSON.
const profile = mkdtempSync(path.join(os.tmpdir(), 'den-viewer-chromium-'));
const flags = ['--headless=new', '--remote-debugging-pipe', `--user-data-dir=${profile}`, '--use-angle=swiftshader',
               '--enable-unsafe-swiftshader', '--hide-scrollbars', '--mute-audio', '--no-first-run',
               '--no-default-browser-check', '--disable-extensions', '--disable-dev-shm-usage', 'about:blank'];
if (typeof process.getuid === 'function' && process.getuid() === 0) flags.unshift('--no-sandbox');
const browser = spawn(chromium, flags, { stdio: ['ignore', 'ignore', 'pipe', 'pipe', 'pipe'] });
let browserLog = '';
browser.stderr.on('data', (d) => { browserLog += d; });
const console_ = [];
let finished = false;
// Stop the server and the browser (waiting for it to exit, so it no longer writes into its profile), then
// remove the profile.
async function cleanup() {
  server.close();
  if (browser.exitCode === null && browser.signalCode === null) {
    const exited = new Promise((r) => browser.once('exit', r));
    const grace = setTimeout(() => browser.kill('SIGKILL'), 5000);
    if (!finished) browser.kill('SIGKILL');
    await exited;
    clearTimeout(grace);
  }
  try {
    rmSync(profile, { recursive: true, force: true, maxRetries: 5, retryDelay: 100 });
  } catch (e) {
    console.error(`screenshot.mjs: could not remove ${profile}: ${e.message}`);
  }
}
browser.on('error', async (e) => { finished = true; await cleanup(); die(`cannot start ${chromium}: ${e.message}`); });
browser.on('exit', async (code) => {
  if (!finished) { finished = true; await cleanup(); die(`${chromium} exited (${code}) early:\n${browserLog.slice(-2000)}`); }
});

let nextId = 1;
const pending = new Map();
let buffered = '';
browser.stdio[4].on('data', (chunk) => {
  buffered += chunk.toString('utf8');
  let end;
  while ((end = buffered.indexOf('\0')) >= 0) {
    const msg = JSON.parse(buffered.slice(0, end));
    buffered = buffered.slice(end + 1);
    if (msg.id && pending.has(msg.id)) {
      const { resolve, reject } = pending.get(msg.id);
      pending.delete(msg.id);
      msg.error ? reject(new Error(`${msg.error.message} ${msg.error.data ?? ''}`)) : resolve(msg.result);
    } else if (msg.method === 'Runtime.consoleAPICalled') {
      console_.push(`console.${msg.params.type}: ${msg.params.args.map((a) => a.value ?? a.description).join(' ')}`);
    } else if (msg.method === 'Runtime.exceptionThrown') {
      console_.push(`exception: ${msg.params.exceptionDetails.exception?.description ?? msg.params.exceptionDetails.text}`);
    }
  }
});
function send(method, params = {}, sessionId) {
  const id = nextId++;
  browser.stdio[3].write(JSON.stringify({ id, method, params, ...(sessionId ? { sessionId } : {}) }) + '\0');
  return new Promise((resolve, reject) => pending.set(id, { resolve, reject }));
}
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

const timer = setTimeout(async () => {
  finished = true;
  await cleanup();
  die(`timed out after ${timeoutMs} ms\n${console_.join('\n')}`);
}, timeoutMs);

try {
  const { targetId } = await send('Target.createTarget', { url: 'about:blank' });
  const { sessionId } = await send('Target.attachToTarget', { targetId, flatten: true });
  const page = (method, params) => send(method, params, sessionId);
  await page('Runtime.enable');
  await page('Page.enable');
  await page('Emulation.setDeviceMetricsOverride', { width, height, deviceScaleFactor: 1, mobile: false });
  await page('Emulation.setDefaultBackgroundColorOverride', { color: { r: 0, g: 0, b: 0, a: 0 } });
  await page('Page.navigate', { url: pageUrl });
  let title = '';
  while (true) {
    const r = await page('Runtime.evaluate', { expression: 'document.title', returnByValue: true });
    title = r.result.value ?? '';
    if (title === 'rendered' || title.startsWith('error')) break;
    await sleep(50);
  }
  if (title !== 'rendered') throw new Error(`the viewer reports ${title}\n${console_.join('\n')}`);
  const shot = await page('Page.captureScreenshot', {
    format: 'png', clip: { x: 0, y: 0, width, height, scale: 1 }, captureBeyondViewport: false });
  writeFileSync(out, Buffer.from(shot.data, 'base64'));
  finished = true;
  send('Browser.close').catch(() => {});
} catch (e) {
  finished = true;
  clearTimeout(timer);
  browser.kill('SIGKILL');
  await cleanup();
  die(e.message);
}
clearTimeout(timer);
await cleanup();
console.log(JSON.stringify({ out, width, height, seconds: (Date.now() - started) / 1000 }));

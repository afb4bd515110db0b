#!/usr/bin/env node
// Browser test of the web viewer: makes a small ground-truth map with
// `mcoo synth --gt-map` (two versions), starts `mcoo serve` on a free
// loopback port with a bearer token, and drives Debian's chromium
// (headless, SwiftShader WebGL) through playwright-core:
//   - the viewer loads every layer of the pinned version (counts agree with
//     the API), with no page errors;
//   - the WebGL canvas is not blank (many distinct colours);
//   - a search ("fire hydrant") lists exactly the API's results and draws
//     their highlight markers;
//   - a click on a result, and a click on the object in the canvas, open the
//     attribute panel of that node;
//   - "find similar objects" lists the API's embedding search with the
//     node's vector (the node first, the other fire hydrants next);
//   - the version selector reloads the older version; a bad version and a
//     missing token are reported visibly;
// and saves screenshots as test artefacts (paths printed).
//
//   node web/tests/viewer.test.mjs --mcoo build/src/cli/mcoo [--out DIR]
//                                  [--chromium /usr/bin/chromium] [--keep]
//
// Exit codes: 0 passed, 1 failed, 77 skipped (node too old, web/'s npm
// packages or web/vendor missing: run scripts/build_web.sh; no chromium).

import { spawn, spawnSync } from 'node:child_process';
import { existsSync, mkdtempSync, mkdirSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';

const SKIP = 77;
// Generous: on a loaded 2-core machine a page load of three.js takes long.
const LOAD_MS = 240000;
const NAVIGATE = { waitUntil: 'commit', timeout: LOAD_MS };
const here = path.dirname(fileURLToPath(import.meta.url));
const webRoot = path.resolve(here, '..');

function parseArgs(argv) {
  const args = { mcoo: null, out: process.cwd(), chromium: process.env.MCOO_CHROMIUM || '/usr/bin/chromium', keep: false };
  for (let i = 0; i < argv.length; ++i) {
    const name = argv[i];
    const value = () => {
      if (i + 1 >= argv.length) throw new Error(`${name} needs a value`);
      return argv[++i];
    };
    if (name === '--mcoo') args.mcoo = value();
    else if (name === '--out') args.out = value();
    else if (name === '--chromium') args.chromium = value();
    else if (name === '--keep') args.keep = true;
    else throw new Error(`unknown argument ${name}`);
  }
  if (!args.mcoo) throw new Error('--mcoo PATH (the mcoo binary) is required');
  return args;
}

function skip(reason) {
  console.log(`SKIPPED: ${reason}`);
  process.exit(SKIP);
}

// ---------------------------------------------------------------- checks --

let passed = 0;
let failed = 0;
function check(condition, what, detail = '') {
  if (condition) {
    passed += 1;
    console.log(`  ok   ${what}`);
  } else {
    failed += 1;
    console.log(`  FAIL ${what}${detail ? `: ${detail}` : ''}`);
  }
  return condition;
}

// ---------------------------------------------------------------- server --

function run(command, args) {
  const result = spawnSync(command, args, { encoding: 'utf8' });
  if (result.status !== 0) {
    throw new Error(`${command} ${args.join(' ')} failed (${result.status}): ${result.stderr}`);
  }
  return result.stdout;
}

// Starts `mcoo serve --port 0` and reads the port it bound from its
// "serving ... at http://127.0.0.1:PORT/" line.
function startServer(mcoo, map, token) {
  const child = spawn(mcoo, ['serve', '--map', map, '--host', '127.0.0.1', '--port', '0',
    '--token', token, '--web', webRoot, '--refresh', '0.5'], { stdio: ['ignore', 'pipe', 'pipe'] });
  let log = '';
  child.stderr.on('data', (chunk) => { log += chunk; });
  const url = new Promise((resolve, reject) => {
    let out = '';
    child.stdout.on('data', (chunk) => {
      out += chunk;
      const match = out.match(/at (http:\/\/127\.0\.0\.1:\d+)\//);
      if (match) resolve(match[1]);
    });
    child.on('exit', (code) => reject(new Error(`mcoo serve exited (${code}): ${out}${log}`)));
    setTimeout(() => reject(new Error(`mcoo serve did not start in 30 s: ${out}${log}`)), 30000);
  });
  return { child, url, log: () => log };
}

async function getJson(url, token) {
  const response = await fetch(url, { headers: { Authorization: `Bearer ${token}` } });
  if (!response.ok) throw new Error(`${url}: HTTP ${response.status} ${await response.text()}`);
  return response.json();
}

// ---------------------------------------------------------------- pixels --

// Reads the WebGL canvas back through a 2D canvas (the viewer keeps its
// drawing buffer) at a reduced size and summarizes its colours.
async function canvasColours(page) {
  return page.evaluate(() => {
    const source = document.getElementById('view');
    const width = 320;
    const height = Math.round((source.height / source.width) * width);
    const scratch = document.createElement('canvas');
    scratch.width = width;
    scratch.height = height;
    const g = scratch.getContext('2d', { willReadFrequently: true });
    g.drawImage(source, 0, 0, width, height);
    const data = g.getImageData(0, 0, width, height).data;
    const counts = new Map();
    let yellow = 0;
    for (let i = 0; i < data.length; i += 4) {
      const [r, gr, b] = [data[i], data[i + 1], data[i + 2]];
      const key = ((r >> 4) << 8) | ((gr >> 4) << 4) | (b >> 4);
      counts.set(key, (counts.get(key) || 0) + 1);
      // The search highlight colour #ffd23f.
      if (r > 230 && gr > 180 && gr < 235 && b < 110) yellow += 1;
    }
    const total = width * height;
    const sorted = [...counts.values()].sort((a, b) => b - a);
    return {
      total,
      distinct: counts.size,
      // Colours covering at least 0.05 % of the canvas: not just edge noise.
      substantial: sorted.filter((n) => n >= total * 0.0005).length,
      background: sorted[0] / total,
      yellow,
    };
  });
}

// ------------------------------------------------------------------ main --

async function main() {
  const args = parseArgs(process.argv.slice(2));
  const major = Number(process.versions.node.split('.')[0]);
  if (major < 18) skip(`node ${process.versions.node} is older than 18`);
  if (!existsSync(args.chromium)) skip(`no chromium at ${args.chromium} (apt-get install chromium)`);
  if (!existsSync(path.join(webRoot, 'vendor/three/build/three.module.js'))) {
    skip('web/vendor has no three.js (run scripts/build_web.sh)');
  }
  let chromium;
  try {
    ({ chromium } = await import('playwright-core'));
  } catch (error) {
    skip(`playwright-core is not installed in web/node_modules (run scripts/build_web.sh): ${error.message}`);
  }
  if (!existsSync(args.mcoo)) throw new Error(`no mcoo binary at ${args.mcoo}`);
  const { parsePly } = await import(pathToFileURL(path.join(webRoot, 'src/ply.js')));
  const { exportLabelColor } = await import(pathToFileURL(path.join(webRoot, 'src/colors.js')));

  const work = mkdtempSync(path.join(tmpdir(), 'mcoo-web-test-'));
  const artefacts = path.resolve(args.out, 'web_viewer');
  mkdirSync(artefacts, { recursive: true });
  const map = path.join(work, 'map');
  console.log(`work dir ${work}`);
  // Version 1: 60 frames; version 2: 120 frames (more keyframes and points).
  run(args.mcoo, ['synth', '--out', path.join(work, 'seq1'), '--gt-map', map, '--no-images',
    '--frames', '60']);
  run(args.mcoo, ['synth', '--out', path.join(work, 'seq2'), '--gt-map', map, '--no-images',
    '--frames', '120']);

  const token = `test-${process.pid}-${Date.now()}`;
  const server = startServer(args.mcoo, map, token);
  let browser = null;
  try {
    const base = await server.url;
    const api = `${base}/api/v1`;
    console.log(`server ${base}`);
    const info = await getJson(`${api}/map`, token);
    const info1 = await getJson(`${api}/map?version=1`, token);
    const objectTotal = info.summary.node_types.object;
    check(info.latest_version === 2, 'the map has two versions', `latest ${info.latest_version}`);

    // The viewer's PLY reader against the JSON export of the same points
    // (an independent encoding: node-link JSON with flat arrays).
    const auth = { headers: { Authorization: `Bearer ${token}` } };
    const pointsPly = parsePly(await (await fetch(`${api}/export?format=ply&layer=point`, auth)).arrayBuffer());
    check(pointsPly.count === info.summary.map_points, 'PLY reader: point count equals the map summary',
      `${pointsPly.count} vs ${info.summary.map_points}`);
    const exported = await getJson(`${api}/export?format=json&layer=point&points=true`, token);
    const fromJson = [];
    for (const node of exported.nodes) {
      const points = node.attributes && node.attributes.points;
      if (!points) continue;
      for (let i = 0; i < points.positions.length; i += 3) {
        fromJson.push([...points.positions.slice(i, i + 3).map((v) => v.toFixed(3)),
          ...points.colors.slice(i, i + 3)].join(' '));
      }
    }
    const fromPly = [];
    for (let i = 0; i < pointsPly.count; ++i) {
      fromPly.push([...Array.from(pointsPly.positions.slice(3 * i, 3 * i + 3), (v) => v.toFixed(3)),
        ...pointsPly.colors.slice(3 * i, 3 * i + 3)].join(' '));
    }
    fromJson.sort();
    fromPly.sort();
    const samePoints = fromJson.length === fromPly.length && fromJson.every((p, i) => p === fromPly[i]);
    check(samePoints, 'PLY reader: positions and colours equal the JSON export',
      `${fromPly.length} vs ${fromJson.length} points, first ${fromPly[0]} vs ${fromJson[0]}`);

    // The fallback class colour is the C++ exports' LabelColor(): ellipsoid
    // vertices of the PLY export carry it.
    const withEllipsoids = parsePly(await (await fetch(
      `${api}/export?format=ply&layer=point,object&ellipsoids=true`, auth)).arrayBuffer());
    let colourMismatch = 0;
    let ellipsoidVertices = 0;
    for (let i = pointsPly.count; i < withEllipsoids.count; ++i) {
      const expected = exportLabelColor(withEllipsoids.labelNames[withEllipsoids.labels[i]]);
      ellipsoidVertices += 1;
      if (expected.some((c, k) => c !== withEllipsoids.colors[3 * i + k])) colourMismatch += 1;
    }
    check(ellipsoidVertices > 0 && colourMismatch === 0, 'fallback class colours equal the C++ LabelColor',
      `${colourMismatch} of ${ellipsoidVertices} ellipsoid vertices differ`);

    browser = await chromium.launch({
      executablePath: args.chromium,
      headless: true,
      args: ['--no-sandbox', '--disable-gpu', '--disable-background-networking',
        '--disable-component-update', '--disable-sync', '--no-first-run',
        '--use-gl=angle', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
    });
    const context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
    const page = await context.newPage();
    const pageErrors = [];
    page.on('pageerror', (error) => pageErrors.push(error.message));
    page.on('console', (message) => {
      if (message.type() === 'error') pageErrors.push(`console: ${message.text()}`);
    });
    const external = [];
    page.on('request', (request) => {
      if (!request.url().startsWith(base) && !request.url().startsWith('data:')) external.push(request.url());
    });
    const ready = () => page.waitForFunction(
      () => ['ready', 'error'].includes(document.body.dataset.state), null, { timeout: LOAD_MS });

    // --- load the latest version (token from the URL) ---
    console.log('load the viewer');
    await page.goto(`${base}/?token=${encodeURIComponent(token)}`, NAVIGATE);
    await ready();
    const state = await page.evaluate(() => ({
      state: window.mcooViewer.state, stats: window.mcooViewer.stats,
      errors: window.mcooViewer.errors, version: window.mcooViewer.version,
      status: document.getElementById('status').textContent,
    }));
    console.log(`  status: ${state.status}`);
    check(state.state === 'ready' && state.errors.length === 0, 'viewer loaded without errors',
      JSON.stringify(state.errors));
    check(state.version === 2, 'pinned to the latest version', String(state.version));
    check(state.stats.objects === objectTotal, 'every object is drawn',
      `${state.stats.objects} vs ${objectTotal}`);
    check(state.stats.points === info.summary.map_points, 'every map point is drawn',
      `${state.stats.points} vs ${info.summary.map_points}`);
    check(state.stats.keyframes === info.summary.node_types.keyframe, 'the whole trajectory is drawn',
      `${state.stats.keyframes} vs ${info.summary.node_types.keyframe}`);
    check(state.stats.roads === info.summary.node_types.road_segment &&
          state.stats.intersections === info.summary.node_types.intersection,
    'the road graph is drawn', JSON.stringify(state.stats));
    const legend = await page.$$eval('#legend li', (items) => items.map((item) => item.dataset.label));
    check(legend.length === info.labels.filter((l) => l.type === 'object').length && legend.includes('fire hydrant'),
      'the legend lists every object class', legend.join(', '));
    const swatches = await page.$$eval('#legend li', (items) => items.map((item) => item.dataset.color));
    check(new Set(swatches).size === swatches.length, 'every class has its own colour', swatches.join(' '));

    await page.waitForFunction(() => window.mcooViewer.frames > 0);
    const colours = await canvasColours(page);
    console.log(`  canvas: ${colours.distinct} distinct colours, ${colours.substantial} substantial, background ${(100 * colours.background).toFixed(1)} %`);
    check(colours.substantial >= 8 && colours.background < 0.97, 'the WebGL canvas is not blank',
      JSON.stringify(colours));
    const overview = path.join(artefacts, 'viewer-overview.png');
    await page.screenshot({ path: overview });
    console.log(`  screenshot ${overview}`);

    // --- search ---
    console.log('search "fire hydrant"');
    const expected = await getJson(`${api}/search?q=${encodeURIComponent('fire hydrant')}&k=100&version=2`, token);
    await page.fill('#search', 'fire hydrant');
    await page.press('#search', 'Enter');
    await page.waitForFunction(() => document.querySelectorAll('#results li').length > 0, null, { timeout: 30000 });
    await page.waitForFunction(() => !window.mcooViewer.flying, null, { timeout: 30000 });
    const listed = await page.$$eval('#results li', (items) => items.map((item) => ({
      id: Number(item.dataset.id), text: item.textContent,
    })));
    const expectedIds = expected.results.map((r) => r.id);
    check(expectedIds.length > 0, 'the API finds fire hydrants', String(expectedIds.length));
    check(JSON.stringify(listed.map((l) => l.id)) === JSON.stringify(expectedIds),
      'the result list is the API answer, in order', `${listed.length} listed vs ${expectedIds.length}`);
    check(listed.every((l) => l.text.includes('fire hydrant')), 'every listed result is a fire hydrant');
    const highlighted = await page.evaluate(() => window.mcooViewer.lastSearch);
    check(highlighted && highlighted.ids.length === expectedIds.length, 'the results are highlighted',
      JSON.stringify(highlighted));
    const afterSearch = await canvasColours(page);
    check(afterSearch.yellow > 0, 'highlight markers are visible on the canvas',
      `${afterSearch.yellow} highlight pixels`);
    const searchShot = path.join(artefacts, 'viewer-search.png');
    await page.screenshot({ path: searchShot });
    console.log(`  screenshot ${searchShot}`);

    // --- click a result in the list -> attribute panel ---
    console.log('click the first result');
    const first = expectedIds[0];
    await page.click(`#results li[data-id="${first}"]`);
    await page.waitForFunction((id) => document.getElementById('panel').dataset.id === String(id) &&
      !document.getElementById('panel').hidden, first, { timeout: 30000 });
    await page.waitForFunction(() => !window.mcooViewer.flying, null, { timeout: 30000 });
    const lookup = await getJson(`${api}/nodes/${first}?version=2`, token);
    const panel = await page.textContent('#panel');
    check(panel.includes('fire hydrant') && panel.includes(String(first)), 'the panel shows the result',
      panel.slice(0, 200));
    check(panel.includes(lookup.node.attributes.label_score.toFixed(3)) && panel.includes('semi axes') &&
          panel.includes('centre'), 'the panel shows score, centre and axes');
    check(lookup.parent && panel.includes(lookup.parent.label), 'the panel shows the parent',
      lookup.parent ? lookup.parent.label : 'no parent');
    check(panel.includes(`Edges (${lookup.edges.length}`), 'the panel shows the edges',
      `${lookup.edges.length} edges`);
    const panelShot = path.join(artefacts, 'viewer.png');
    await page.screenshot({ path: panelShot });
    console.log(`  screenshot ${panelShot}`);

    // --- "find similar objects": an embedding search with the node's vector ---
    console.log('find objects similar to the first result');
    check(lookup.node.has_embedding === true && panel.includes('find similar objects'),
      'the panel offers the similarity search for a node with an embedding');
    const withVector = await getJson(`${api}/nodes/${first}?embedding=true&version=2`, token);
    const similar = await (await fetch(`${api}/search`, {
      method: 'POST',
      headers: { Authorization: `Bearer ${token}`, 'Content-Type': 'application/json' },
      body: JSON.stringify({ embedding: withVector.node.embedding, k: 20, layer: 'object', version: 2 }),
    })).json();
    await page.click('#similar');
    await page.waitForFunction((expected) => {
      const items = [...document.querySelectorAll('#results li')];
      return items.length === expected && window.mcooViewer.lastSearch &&
        window.mcooViewer.lastSearch.method === 'embedding';
    }, similar.results.length, { timeout: 30000 });
    const similarListed = await page.$$eval('#results li', (items) => items.map((item) => Number(item.dataset.id)));
    check(similar.method === 'embedding' && similar.results.length === 20, 'the API answers the embedding search',
      `${similar.method}, ${similar.results.length} results`);
    check(JSON.stringify(similarListed) === JSON.stringify(similar.results.map((r) => r.id)),
      'the similar objects listed are the API answer, in order');
    check(similarListed[0] === first, 'the node itself is the most similar', String(similarListed[0]));
    const sameClass = similar.results.filter((r) => r.label === 'fire hydrant').length;
    const hydrants = expectedIds.length;
    check(similar.results.slice(0, hydrants).every((r) => r.label === 'fire hydrant'),
      'the nearest embeddings are the other fire hydrants', `${sameClass} of ${hydrants} in the top 20`);
    await page.waitForFunction(() => !window.mcooViewer.flying, null, { timeout: 30000 });
    const similarShot = path.join(artefacts, 'viewer-similar.png');
    await page.screenshot({ path: similarShot });
    console.log(`  screenshot ${similarShot}`);

    // --- click the object itself on the canvas ---
    console.log('click the object in the 3D view');
    await page.click('#panel-close');
    const second = expectedIds.length > 1 ? expectedIds[1] : first;
    await page.click(`#results li[data-id="${second}"]`);
    await page.waitForFunction(() => !window.mcooViewer.flying, null, { timeout: 30000 });
    await page.click('#panel-close');
    const where = await page.evaluate((id) => window.mcooViewer.screenPositionOf(id), second);
    check(where !== null, 'the flown-to object is on screen');
    if (where) {
      await page.mouse.click(where.x, where.y);
      const opened = await page.waitForFunction((id) => document.getElementById('panel').dataset.id === String(id) &&
        !document.getElementById('panel').hidden, second, { timeout: 15000 }).then(() => true, () => false);
      check(opened, 'a click on the ellipsoid opens its panel', `clicked at ${where.x.toFixed(0)},${where.y.toFixed(0)}`);
    }
    check(external.length === 0, 'the page fetched nothing outside the server', external.join(', '));

    // --- the version selector ---
    console.log('pick version 1');
    await page.selectOption('#version', '1');
    await page.waitForURL(/[?&]version=1/, NAVIGATE);
    await ready();
    const v1 = await page.evaluate(() => ({ version: window.mcooViewer.version, stats: window.mcooViewer.stats, errors: window.mcooViewer.errors }));
    check(v1.version === 1 && v1.errors.length === 0, 'the viewer reloaded version 1', JSON.stringify(v1));
    check(v1.stats.keyframes === info1.summary.node_types.keyframe && v1.stats.points === info1.summary.map_points,
      'version 1 shows its own keyframes and points',
      `${v1.stats.keyframes}/${info1.summary.node_types.keyframe} keyframes, ${v1.stats.points}/${info1.summary.map_points} points`);
    check(page.url().includes(`token=${encodeURIComponent(token)}`), 'the token survives the version switch');

    // A version committed while the page is open is offered (the page polls
    // /health every 10 s), and the scene stays on its pinned version.
    console.log('commit version 3 while the page is open');
    run(args.mcoo, ['synth', '--out', path.join(work, 'seq3'), '--gt-map', map, '--no-images',
      '--frames', '90']);
    const offered = await page.waitForSelector('#version option[value="3"]', { state: 'attached', timeout: 60000 })
      .then(() => true, () => false);
    const pinned = await page.evaluate(() => window.mcooViewer.version);
    check(offered && pinned === 1, 'a newly committed version appears in the selector', `offered ${offered}, pinned v${pinned}`);

    check(pageErrors.length === 0, 'no script or console errors in the page', pageErrors.join(' | '));

    // --- errors are visible ---
    console.log('bad version and missing token');
    await page.goto(`${base}/?token=${encodeURIComponent(token)}&version=999`, NAVIGATE);
    await ready();
    const bad = await page.evaluate(() => ({ state: document.body.dataset.state,
      status: document.getElementById('status').textContent,
      error: document.getElementById('status').classList.contains('error') }));
    check(bad.state === 'error' && bad.error && bad.status.includes('999'),
      'an unknown version is reported in the status line', bad.status);

    const fresh = await browser.newContext({ viewport: { width: 1280, height: 800 } });
    const asking = await fresh.newPage();
    let prompted = 0;
    asking.on('dialog', (dialog) => {
      prompted += 1;
      dialog.accept(token);
    });
    await asking.goto(`${base}/`, NAVIGATE);
    await asking.waitForFunction(() => ['ready', 'error'].includes(document.body.dataset.state), null, { timeout: LOAD_MS });
    const asked = await asking.evaluate(() => ({ state: window.mcooViewer.state, stats: window.mcooViewer.stats }));
    check(prompted === 1 && asked.state === 'ready' && asked.stats.objects === objectTotal,
      'without ?token the viewer asks for it once on 401, then loads', `${prompted} prompts, ${JSON.stringify(asked)}`);
    await fresh.close();

  } finally {
    if (browser) await browser.close();
    server.child.kill('SIGTERM');
    await new Promise((resolve) => {
      if (server.child.exitCode !== null) resolve();
      else server.child.on('exit', resolve);
    });
    if (!args.keep) rmSync(work, { recursive: true, force: true });
  }
  console.log(`\n${passed} passed, ${failed} failed`);
  return failed === 0 ? 0 : 1;
}

main().then((code) => process.exit(code), (error) => {
  console.error(`error: ${error.stack || error}`);
  process.exit(1);
});

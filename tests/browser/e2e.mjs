// End-to-end run of the web client in headless Chromium (driven by playwright-core).
// Usage: node e2e.mjs PAGE_URL OUT_DIR [SCENARIO]
// SCENARIO `main` (default):
// - loads the festival as a pilot that asks for a colour, waits for its own kite, saves two
//   screenshots of the same moment (no kite drawn, only the pilot's kite drawn);
// - holds the on-screen reel-out then reel-in button and reads the HUD's line length;
// - switches to the overview camera and projects every kite of the room;
// - loads `?room=thesis-single` and checks the room joined, the URL, a single join, that
//   picking another room does not join and that the join button then joins it once;
// - at 390x844 opens the room picker and the help and measures the panels' boxes.
// SCENARIO `unique-name`: two tabs join the festival with the same name.
// Prints one JSON line for the Rust test, which makes the assertions.
import { mkdtempSync, rmSync } from 'node:fs';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

// playwright-core is a devDependency of the web client; resolve it from there.
const require = createRequire(new URL('../../web-client/package.json', import.meta.url));
const { chromium } = require('playwright-core');

const [url, outDir, scenario = 'main'] = process.argv.slice(2);
if (!url || !outDir) {
  console.error('usage: node e2e.mjs PAGE_URL OUT_DIR [main|unique-name]');
  process.exit(2);
}
const executablePath = process.env.KITEFEST_CHROMIUM || '/usr/bin/chromium';
const profile = mkdtempSync(join(tmpdir(), 'kitefest-e2e-'));
/** The colour the pilot asks for (kept in localStorage as the page keeps it across visits). */
const ASKED_COLOR = '#e0189a';

const result = { pageErrors: [], consoleErrors: [], scenario };
let context;

function watch(page) {
  page.on('pageerror', (e) => result.pageErrors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') result.consoleErrors.push(m.text()); });
}

async function waitOwnKite(page) {
  await page.waitForFunction(() => {
    const k = window.kitefest;
    const s = k && k.buffer.latest();
    return s && k.ownKiteId !== null && s.kites.has(k.ownKiteId) && k.kiteInfo.has(k.ownKiteId);
  }, null, { timeout: 30000 });
}

async function mainScenario() {
  const page = context.pages()[0] || (await context.newPage());
  watch(page);
  // Render at full resolution whatever the frame rate, so screenshots are comparable.
  await page.addInitScript((c) => {
    if (!sessionStorage.getItem('e2e.seeded')) {
      localStorage.setItem('kitefest.color', c);
      sessionStorage.setItem('e2e.seeded', '1');
    }
  }, ASKED_COLOR);
  await page.goto(`${url}?name=e2e-pilot&scale=1`, { waitUntil: 'load' });
  await waitOwnKite(page);
  // Long enough for the camera to settle on the kite (frames are slow in software rendering).
  await page.waitForTimeout(2500);
  result.askedColor = ASKED_COLOR;
  result.ownKite = await page.evaluate(() => {
    const k = window.kitefest;
    const info = k.kiteInfo.get(k.ownKiteId);
    return { id: k.ownKiteId, color: info.color, name: info.name, faces: info.faces.length };
  });
  result.firstJoin = await page.evaluate(() => ({
    welcomes: window.kitefest.welcomes,
    joinsAsked: window.kitefest.joinsAsked,
    room: window.kitefest.welcome.room.name,
    welcomeName: window.kitefest.welcome.name ?? null,
    url: location.href,
  }));
  // Freeze the view for the pair of screenshots, so the only difference is the kites.
  await page.evaluate(() => {
    const k = window.kitefest;
    k.frozenAt = performance.now() / 1000;
    const sample = k.buffer.sample.bind(k.buffer);
    k.buffer.sample = () => sample(k.frozenAt);
    k.camera.frozen = true;
    const update = k.camera.update.bind(k.camera);
    k.camera.update = (...a) => (k.camera.frozen ? undefined : update(...a));
  });
  const settle = () => page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  await page.evaluate(() => { window.kitefest.renderer.hideKites = true; });
  await settle();
  result.withoutKites = join(outDir, 'browser-without-kites.png');
  await page.screenshot({ path: result.withoutKites });
  await page.evaluate(() => {
    const k = window.kitefest;
    k.renderer.hideKites = false;
    k.renderer.onlyKiteId = k.ownKiteId;
  });
  await settle();
  result.withKites = join(outDir, 'browser-with-kites.png');
  await page.screenshot({ path: result.withKites });
  await page.evaluate(() => {
    const k = window.kitefest;
    delete k.buffer.sample; // back to the prototype's live sampling
    delete k.camera.update;
    k.renderer.onlyKiteId = null;
  });

  // The on-screen reel buttons, held with the pointer as a finger would.
  const lineM = async () => {
    const text = await page.textContent('#hud-line');
    const v = parseFloat(text);
    if (!Number.isFinite(v)) throw new Error(`HUD line length is not a number: ${JSON.stringify(text)}`);
    return v;
  };
  const hold = async (selector, ms) => {
    const box = await page.locator(selector).boundingBox();
    await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
    await page.mouse.down();
    await page.waitForTimeout(ms);
    await page.mouse.up();
  };
  await page.waitForTimeout(500);
  result.lineBeforeM = await lineM();
  // Held long enough that a page drawing one frame a second (software rendering on a loaded
  // machine) still sends several reel inputs.
  await hold('#reel-out', 3000);
  await page.waitForTimeout(700);
  result.lineAfterReelOutM = await lineM();
  await hold('#reel-in', 3000);
  await page.waitForTimeout(700);
  result.lineAfterReelInM = await lineM();
  result.hud = await page.evaluate(() => Object.fromEntries(
    [...document.querySelectorAll('#hud span')].map((s) => [s.id, s.textContent]),
  ));

  // Overview camera: the camera button twice (pilot -> follow -> overview).
  await page.click('#camera-button');
  await page.click('#camera-button');
  await page.waitForFunction(() => window.kitefest.camera.mode === 'overview');
  await page.waitForTimeout(1500);
  result.overview = await page.evaluate(() => {
    const k = window.kitefest;
    const state = k.buffer.sample(performance.now() / 1000);
    const out = [];
    for (const [id, s] of state.kites) {
      const p = k.renderer.project(s.position);
      out.push({ id, inside: !!p && Math.abs(p[3]) <= 1 && Math.abs(p[4]) <= 1, ndc: p ? [p[3], p[4]] : null });
    }
    return { mode: k.camera.mode, button: document.getElementById('camera-button').textContent, kites: out };
  });
  result.overviewShot = join(outDir, 'browser-overview.png');
  await page.screenshot({ path: result.overviewShot });

  // The room in the URL is the room joined, joined once.
  const p2 = await context.newPage();
  watch(p2);
  await p2.goto(`${url}?room=thesis-single&name=url-pilot&role=spectator&scale=0.5`, { waitUntil: 'load' });
  await p2.waitForFunction(() => window.kitefest && window.kitefest.welcome, null, { timeout: 30000 });
  await p2.waitForTimeout(500);
  result.urlRoom = await p2.evaluate(() => ({
    room: window.kitefest.welcome.room.name,
    welcomes: window.kitefest.welcomes,
    joinsAsked: window.kitefest.joinsAsked,
    closes: window.kitefest.closes,
    joinHidden: document.getElementById('join').hidden,
    picker: [...document.getElementById('room').options].map((o) => o.textContent),
    description: document.getElementById('room-desc').textContent,
    roomList: window.kitefest.welcome.room.room_list || [],
  }));
  // SPH wind: the particles come with speeds (the snapshot's wind_speeds), which spread once the
  // sail disturbs the air; the page colours them by speed and shows the legend.
  // The state drawn is the snapshot the particles were last coloured for (the view runs about
  // 100 ms behind the newest).
  const drawn = () => {
    const k = window.kitefest;
    return k.buffer.states.find((s) => s.windParticles === k.renderer.particles.coloredFor);
  };
  await p2.waitForFunction((f) => {
    const s = eval(f)();
    const v = s && s.windSpeeds;
    return v && v.length > 10 && Math.max(...v) - Math.min(...v) >= 0.5;
  }, `(${drawn})`, { timeout: 60000, polling: 50 });
  result.windSpeeds = await p2.evaluate((f) => {
    const k = window.kitefest;
    const p = k.renderer.particles;
    const s = eval(f)();
    const n = p.geometry.drawRange.count;
    const colours = new Set();
    for (let i = 0; i < n * 3; i += 3) colours.add([p.col[i], p.col[i + 1], p.col[i + 2]].map((c) => c.toFixed(3)).join());
    const v = [...s.windSpeeds];
    return {
      particles: s.windParticles.length,
      speeds: v.length,
      minMs: Math.min(...v),
      maxMs: Math.max(...v),
      distinctSpeeds: new Set(v).size,
      drawn: n,
      distinctColours: colours.size,
      speedsShown: p.speedsShown,
      legendHidden: document.getElementById('legend').hidden,
      legendText: document.getElementById('legend').textContent.replace(/\s+/g, ' ').trim(),
      legendMs: p.legend,
    };
  }, `(${drawn})`);
  result.sphShot = join(outDir, 'browser-sph.png');
  await p2.screenshot({ path: result.sphShot });
  // Picking another room describes it and does not join; the join button joins it, once.
  await p2.click('#rooms-button');
  await p2.selectOption('#room', 'festival');
  await p2.waitForTimeout(700);
  result.afterPick = await p2.evaluate(() => ({
    room: window.kitefest.welcome && window.kitefest.welcome.room.name,
    welcomes: window.kitefest.welcomes,
    joinsAsked: window.kitefest.joinsAsked,
    closes: window.kitefest.closes,
    description: document.getElementById('room-desc').textContent,
  }));
  await p2.click('#join button[type=submit]');
  await p2.waitForFunction(() => window.kitefest.welcome && window.kitefest.welcome.room.name === 'festival', null, { timeout: 30000 });
  await p2.waitForTimeout(700);
  result.afterJoin = await p2.evaluate(() => ({
    room: window.kitefest.welcome.room.name,
    welcomes: window.kitefest.welcomes,
    joinsAsked: window.kitefest.joinsAsked,
    closes: window.kitefest.closes,
    url: location.href,
    joinHidden: document.getElementById('join').hidden,
  }));
  await p2.close();

  // A phone: the panels must not cover each other with the picker and the help open.
  const phone = await context.newPage();
  watch(phone);
  await phone.setViewportSize({ width: 390, height: 844 });
  await phone.goto(`${url}?name=phone&scale=0.5`, { waitUntil: 'load' });
  await waitOwnKite(phone);
  await phone.click('#rooms-button');
  await phone.click('#help-button');
  await phone.waitForTimeout(300);
  result.phone = await phone.evaluate(() => {
    const ids = ['bar', 'join', 'hud', 'hint', 'help', 'touch', 'status'];
    const boxes = {};
    for (const id of ids) {
      const el = document.getElementById(id);
      if (el.hidden) continue;
      const r = el.getBoundingClientRect();
      if (r.width && r.height) boxes[id] = { x: r.left, y: r.top, w: r.width, h: r.height };
    }
    return {
      boxes,
      viewport: [innerWidth, innerHeight],
      meta: document.querySelector('meta[name=viewport]').content,
      statusLive: document.getElementById('status').getAttribute('aria-live'),
    };
  });
  result.phoneShot = join(outDir, 'browser-phone.png');
  await phone.screenshot({ path: result.phoneShot });
  await phone.close();
}

async function uniqueNameScenario() {
  const a = context.pages()[0] || (await context.newPage());
  watch(a);
  await a.goto(`${url}?name=twin&scale=0.5`, { waitUntil: 'load' });
  await waitOwnKite(a);
  const b = await context.newPage();
  watch(b);
  await b.goto(`${url}?name=twin&scale=0.5`, { waitUntil: 'load' });
  await waitOwnKite(b);
  const names = async (p) => p.evaluate(() => {
    const k = window.kitefest;
    return { welcomeName: k.welcome.name ?? null, kiteName: k.kiteInfo.get(k.ownKiteId).name, who: document.getElementById('who').textContent };
  });
  result.first = await names(a);
  result.second = await names(b);
}

try {
  context = await chromium.launchPersistentContext(profile, {
    executablePath,
    headless: true,
    viewport: { width: 1000, height: 700 },
    deviceScaleFactor: 1,
    args: [
      '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync',
    ],
  });
  if (scenario === 'unique-name') await uniqueNameScenario();
  else await mainScenario();
  result.ok = true;
} catch (e) {
  result.ok = false;
  result.error = String(e && e.stack ? e.stack : e);
} finally {
  if (context) await context.close().catch(() => {});
  rmSync(profile, { recursive: true, force: true });
}
console.log(JSON.stringify(result));
process.exit(result.ok ? 0 : 1);

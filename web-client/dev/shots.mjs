// Screenshots of the three cameras in the festival and in an SPH room, and the page's frame
// rate in headless Chromium (software rendering), written into docs/results/.
// Usage (from the repository root, after `cargo build --release`):
//   node web-client/dev/shots.mjs [KITEFEST_BINARY] [--no-fps]
// Starts its own `kitefest serve` on free loopback ports (one with the festival's 8 kites,
// one with 200), drives Debian's Chromium with playwright-core and writes
//   docs/results/browser-{festival,sph}-{pilot,follow,overview}.png
//   docs/results/browser-fps.json   (frames/s: medians of 1 s windows, see `measure`)
import { mkdtempSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import { injectParticles, serve as serveWith } from './common.mjs';

const root = resolve(dirname(fileURLToPath(import.meta.url)), '../..');
const args = process.argv.slice(2);
const withFps = !args.includes('--no-fps');
const binary = args.find((a) => !a.startsWith('--')) || join(root, 'target/release/kitefest');
const out = join(root, 'docs/results');
/** Starts `kitefest serve` with extra arguments; resolves to { url, child }. */
const serve = (extra) => serveWith(binary, extra);

const profile = mkdtempSync(join(tmpdir(), 'kitefest-shots-'));
const browser = await chromium.launchPersistentContext(profile, {
  executablePath: process.env.KITEFEST_CHROMIUM || '/usr/bin/chromium',
  headless: true,
  viewport: { width: 1280, height: 800 },
  deviceScaleFactor: 1,
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync'],
});
// No first-visit hint on the pictures.
await browser.addInitScript(() => localStorage.setItem('kitefest.hinted', '1'));

async function open(url) {
  const page = await browser.newPage();
  page.on('pageerror', (e) => console.error('page error:', String(e)));
  await page.goto(url);
  await page.waitForFunction(() => {
    const k = window.kitefest;
    const s = k && k.buffer.latest();
    return s && s.kites.size > 0 && (k.ownKiteId === null || s.kites.has(k.ownKiteId));
  }, null, { timeout: 60000 });
  await page.waitForTimeout(3000);
  return page;
}

async function setCamera(page, mode) {
  await page.evaluate((m) => { window.kitefest.camera.setMode(m); }, mode);
  await page.evaluate(() => { document.getElementById('camera-button').textContent = `camera: ${window.kitefest.camera.mode}`; });
  // The camera eases over ~0.4 s of frames; frames are slow here.
  await page.waitForTimeout(2500);
}

/** Frames/s: the HUD's 1 s windows, `n` of them, median and all. */
async function measure(page, n = 5) {
  const v = [];
  await page.waitForTimeout(1500);
  for (let i = 0; i < n; i++) {
    await page.waitForTimeout(1100);
    v.push(await page.evaluate(() => window.kitefest.hud.fps));
  }
  const s = [...v].sort((a, b) => a - b);
  return { median: Number(s[Math.floor(n / 2)].toFixed(1)), windows: v.map((x) => Number(x.toFixed(1))) };
}

const servers = [];
const fps = { viewport: '1280x800', renderer: 'headless Chromium, --disable-gpu (SwiftShader software WebGL)', runs: {} };
try {
  const festival = await serve([]);
  servers.push(festival.child);
  const sph = { url: festival.url };
  for (const [name, url] of [['festival', `${festival.url}?name=photographer&scale=1`], ['sph', `${sph.url}?room=thesis-single&name=photographer&scale=1`]]) {
    const page = await open(url);
    for (const mode of ['pilot', 'follow', 'overview']) {
      await setCamera(page, mode);
      const path = join(out, `browser-${name}-${mode}.png`);
      await page.screenshot({ path });
      console.log('wrote', path);
      if (withFps) {
        for (const scale of [1, 0.5]) {
          await page.evaluate((s) => window.kitefest.renderer.setScale(s), scale);
          fps.runs[`${name} ${mode} scale ${scale}`] = await measure(page);
        }
        await page.evaluate(() => window.kitefest.renderer.setScale(1));
      }
    }
    if (withFps && name === 'sph') {
      await injectParticles(page, 30000);
      for (const mode of ['pilot', 'overview']) {
        await setCamera(page, mode);
        for (const scale of [1, 0.5]) {
          await page.evaluate((s) => window.kitefest.renderer.setScale(s), scale);
          fps.runs[`sph 30000 particles ${mode} scale ${scale}`] = await measure(page);
        }
      }
    }
    await page.close();
  }
  if (withFps) {
    const big = await serve(['--server-kites', '200']);
    servers.push(big.child);
    const page = await open(`${big.url}?name=photographer&scale=1&camera=overview`);
    fps.kites200 = await page.evaluate(() => window.kitefest.buffer.latest().kites.size);
    for (const scale of [1, 0.5]) {
      await page.evaluate((s) => window.kitefest.renderer.setScale(s), scale);
      fps.runs[`festival ${fps.kites200} kites overview scale ${scale}`] = await measure(page);
    }
    await page.evaluate(() => window.kitefest.renderer.setScale(1));
    await page.waitForTimeout(1500);
    await page.screenshot({ path: join(out, 'browser-festival-200-overview.png') });
    await page.close();
    fps.note = 'frames/s are medians of five 1 s windows of the page\'s own counter; the machine was shared with other builds (load average in loadavg)';
    fps.loadavg = (await import('node:os')).loadavg().map((x) => Number(x.toFixed(1)));
    writeFileSync(join(out, 'browser-fps.json'), `${JSON.stringify(fps, null, 2)}\n`);
    console.log(JSON.stringify(fps, null, 2));
  }
} finally {
  await browser.close();
  rmSync(profile, { recursive: true, force: true });
  for (const c of servers) c.kill();
}

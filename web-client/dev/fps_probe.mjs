// Where a frame's time goes in headless Chromium: for each view, the page's frames/s and,
// per frame, three.js' draw calls, triangles, points and line segments (renderer.info, load
// independent), and the milliseconds spent in the page's JavaScript for the frame
// (Renderer.draw: matrices, buffers, labels) and in WebGL's render call.
// Usage (from the repository root, after `cargo build --release`):
//   node web-client/dev/fps_probe.mjs [--flags "CHROMIUM FLAGS"] [--views festival,200,sph30k]
//        [--seconds 4] [--scale 1] [--web-dir DIR] [--breakdown] [--objects] [--objects200] [--shot PNG] [--shot200 PNG]
// --web-dir: serve another copy of the page (e.g. an earlier commit's `git archive`).
// --eval JS: run in each page before measuring (a variant to try).
// --breakdown: the festival view also with the scene hidden (clear only) and without the
// labels' canvas; --objects / --objects200: the festival / 200-kite view with each drawn object
// of the scene hidden in turn (what it costs a frame).
// The default flags are those of shots.mjs (`--disable-gpu`: SwiftShader behind the GPU
// process). Prints one JSON object: the flags, the load average, and per view the figures.
import { mkdtempSync, readFileSync, readdirSync, rmSync } from 'node:fs';
import { loadavg, tmpdir } from 'node:os';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import { injectParticles, serve as serveWith } from './common.mjs';

const root = resolve(dirname(fileURLToPath(import.meta.url)), '../..');
const args = process.argv.slice(2);
const opt = (name, dflt) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : dflt;
};
const BASE_FLAGS = ['--headless', '--no-sandbox', '--disable-quic', '--no-first-run',
  '--disable-background-networking', '--disable-component-update', '--disable-sync'];
const flags = opt('--flags', '--disable-gpu').split(/\s+/).filter(Boolean);
const views = opt('--views', 'festival,200,sph30k').split(',');
const seconds = Number(opt('--seconds', '4'));
/** The page's render scale (`?scale=`: fixed, not adapted). */
const scale = Number(opt('--scale', '1'));
const binary = join(root, 'target/release/kitefest');
const serve = (extra) =>
  serveWith(binary, [...(opt('--web-dir') ? ['--web-dir', opt('--web-dir')] : []), ...extra]);

/** Wraps the renderer's draw and WebGL render in timers and counts what a frame draws. */
function instrument() {
  const k = window.kitefest;
  const r = k.renderer;
  const probe = { frames: 0, drawMs: 0, renderMs: 0, info: null, t0: performance.now() };
  window.probe = probe;
  const render = r.gl.render.bind(r.gl);
  r.gl.render = (scene, cam) => {
    const t = performance.now();
    render(scene, cam);
    probe.renderMs += performance.now() - t;
    const i = r.gl.info.render;
    probe.info = { calls: i.calls, triangles: i.triangles, points: i.points, lines: i.lines };
  };
  const draw = r.draw.bind(r);
  r.draw = (...a) => {
    const t = performance.now();
    draw(...a);
    probe.drawMs += performance.now() - t;
    probe.frames++;
  };
}

/**
 * CPU time (ms) used so far by the browser's processes (its main process, found by the profile
 * directory on its command line, and all their descendants: GPU, renderer, utility), by
 * process type. Per frame it is a cost that a shared machine's load does not inflate the way
 * it does frames/s (Linux /proc; 100 clock ticks per second).
 */
function browserCpuMs() {
  const procs = [];
  for (const pid of readdirSync('/proc').filter((d) => /^\d+$/.test(d))) {
    try {
      const stat = readFileSync(`/proc/${pid}/stat`, 'utf8');
      const f = stat.slice(stat.lastIndexOf(')') + 2).split(' ');
      const cmd = readFileSync(`/proc/${pid}/cmdline`, 'utf8');
      procs.push({ pid: Number(pid), ppid: Number(f[1]), cpu: (Number(f[11]) + Number(f[12])) * 10, cmd });
    } catch { /* gone */ }
  }
  const mine = new Set(procs.filter((p) => p.cmd.includes(profile) && !p.cmd.includes('--type=')).map((p) => p.pid));
  for (let grew = true; grew;) {
    grew = false;
    for (const p of procs) if (!mine.has(p.pid) && mine.has(p.ppid)) { mine.add(p.pid); grew = true; }
  }
  const by = {};
  for (const p of procs) {
    if (!mine.has(p.pid)) continue;
    const m = /--type=([a-z-]+)/.exec(p.cmd);
    const type = m ? m[1] : 'browser';
    by[type] = (by[type] || 0) + p.cpu;
  }
  return by;
}

async function measure(page) {
  await page.evaluate(() => {
    const p = window.probe;
    Object.assign(p, { frames: 0, drawMs: 0, renderMs: 0, t0: performance.now() });
  });
  const cpu0 = browserCpuMs();
  await page.waitForTimeout(seconds * 1000);
  const cpu1 = browserCpuMs();
  const frames = await page.evaluate(() => window.probe.frames);
  const cpuMsPerFrame = {};
  for (const [k, v] of Object.entries(cpu1)) cpuMsPerFrame[k] = Number(((v - (cpu0[k] || 0)) / Math.max(frames, 1)).toFixed(1));
  const r = await page.evaluate(() => {
    const p = window.probe;
    const s = (performance.now() - p.t0) / 1000;
    const gl = window.kitefest.renderer.gl.getContext();
    const dbg = gl.getExtension('WEBGL_debug_renderer_info');
    return {
      fps: Number((p.frames / s).toFixed(1)),
      drawMsPerFrame: Number((p.drawMs / p.frames).toFixed(2)),
      renderCallMsPerFrame: Number((p.renderMs / p.frames).toFixed(2)),
      perFrame: p.info,
      scale: window.kitefest.renderer.scale,
      gpu: dbg ? gl.getParameter(dbg.UNMASKED_RENDERER_WEBGL) : null,
    };
  });
  return { ...r, cpuMsPerFrame };
}

const profile = mkdtempSync(join(tmpdir(), 'kitefest-probe-'));
const browser = await chromium.launchPersistentContext(profile, {
  executablePath: process.env.KITEFEST_CHROMIUM || '/usr/bin/chromium',
  headless: true,
  viewport: { width: 1280, height: 800 },
  deviceScaleFactor: 1,
  args: [...BASE_FLAGS, ...flags],
});
await browser.addInitScript(() => localStorage.setItem('kitefest.hinted', '1'));
const servers = [];
const result = { flags, loadavg: loadavg().map((x) => Number(x.toFixed(1))), views: {} };
try {
  const open = async (url) => {
    const page = await browser.newPage();
    page.on('pageerror', (e) => console.error('page error:', String(e)));
    // three.js reports a shader that fails to compile on the console and draws nothing with
    // it: a variant (--eval) that breaks its shader would otherwise look cheap.
    page.on('console', (m) => { if (m.type() === 'error') console.error('console error:', m.text().slice(0, 300)); });
    await page.goto(url);
    await page.waitForFunction(() => {
      const k = window.kitefest;
      const s = k && k.buffer.latest();
      return s && s.kites.size > 0 && (k.ownKiteId === null || s.kites.has(k.ownKiteId));
    }, null, { timeout: 60000 });
    await page.evaluate(instrument);
    // --eval: a variant to try, run in the page (e.g. a material changed).
    if (opt('--eval')) await page.evaluate(opt('--eval'));
    await page.waitForTimeout(2500);
    return page;
  };
  if (views.includes('festival')) {
    const s = await serve([]);
    servers.push(s.child);
    const page = await open(`${s.url}?name=probe&scale=${scale}`);
    result.views['festival pilot'] = await measure(page);
    if (opt('--shot')) await page.screenshot({ path: opt('--shot') });
    if (args.includes('--breakdown')) {
      // The same page drawing nothing but the clear colour, then without the labels' canvas.
      await page.evaluate(() => { window.kitefest.renderer.scene.visible = false; });
      result.views['festival, scene hidden (clear only)'] = await measure(page);
      await page.evaluate(() => { document.getElementById('labels').style.display = 'none'; });
      result.views['festival, clear only, no label canvas'] = await measure(page);
      await page.evaluate(() => {
        document.getElementById('labels').style.display = '';
        window.kitefest.renderer.scene.visible = true;
      });
      // Each drawn object of the scene hidden in turn: what it costs a frame.
      const names = await page.evaluate(() => window.kitefest.renderer.scene.children
        .map((o, i) => [i, `${o.type}${o.geometry ? ` ${o.geometry.type}` : ''}${o.children.length ? ` (${o.children.length})` : ''}`])
        .filter(([i]) => !window.kitefest.renderer.scene.children[i].isLight));
      for (const [i, name] of args.includes("--objects") ? names : []) {
        await page.evaluate((j) => { window.kitefest.renderer.scene.children[j].visible = false; }, i);
        result.views[`festival without #${i} ${name}`] = await measure(page);
        await page.evaluate((j) => { window.kitefest.renderer.scene.children[j].visible = true; }, i);
      }
    }
    await page.close();
  }
  if (views.includes('200')) {
    const s = await serve(['--server-kites', '200']);
    servers.push(s.child);
    const page = await open(`${s.url}?name=probe&scale=${scale}&camera=overview`);
    result.views['200 kites overview'] = await measure(page);
    if (args.includes('--objects200')) {
      const names = await page.evaluate(() => window.kitefest.renderer.scene.children
        .map((o, i) => [i, `${o.type}${o.geometry ? ` ${o.geometry.type}` : ''}`])
        .filter(([i]) => !window.kitefest.renderer.scene.children[i].isLight));
      for (const [i, name] of names) {
        await page.evaluate((j) => { window.kitefest.renderer.scene.children[j].visible = false; }, i);
        result.views[`200 without #${i} ${name}`] = await measure(page);
        await page.evaluate((j) => { window.kitefest.renderer.scene.children[j].visible = true; }, i);
      }
    }
    if (opt('--shot200')) await page.screenshot({ path: opt('--shot200') });
    await page.close();
  }
  if (views.includes('sph30k')) {
    const s = await serve([]);
    servers.push(s.child);
    const page = await open(`${s.url}?room=thesis-single&name=probe&scale=${scale}`);
    result.views['sph pilot'] = await measure(page);
    await injectParticles(page, 30000);
    result.views['sph 30000 particles pilot'] = await measure(page);
    await page.close();
  }
} finally {
  await browser.close();
  rmSync(profile, { recursive: true, force: true });
  for (const c of servers) c.kill();
}
result.loadavgAfter = loadavg().map((x) => Number(x.toFixed(1)));
console.log(JSON.stringify(result, null, 2));

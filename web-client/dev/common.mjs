// Pieces shared by the dev scripts that drive the page in headless Chromium (shots.mjs,
// fps_probe.mjs).
import { spawn } from 'node:child_process';
import { createInterface } from 'node:readline';

/** Starts `binary serve` on a free loopback port with `extra` flags; resolves to its url and child. */
export function serve(binary, extra) {
  return new Promise((ok, fail) => {
    const child = spawn(binary, ['serve', '--addr', '127.0.0.1:0', ...extra], { stdio: ['ignore', 'pipe', 'ignore'] });
    child.on('error', fail);
    const lines = createInterface({ input: child.stdout });
    lines.once('line', (line) => {
      const m = /listening on (http:\/\/127\.0\.0\.1:\d+\/)/.exec(line);
      if (!m) fail(new Error(`unexpected first line: ${line}`));
      else ok({ url: m[1], child });
      lines.on('line', () => {});
    });
  });
}

/** Replaces the page's wind particles by `n` points around its first kite (made once). */
export async function injectParticles(page, n) {
  await page.evaluate((count) => {
    const k = window.kitefest;
    const sample = k.buffer.sample.bind(k.buffer);
    let pts = null;
    k.buffer.sample = (t) => {
      const s = sample(t);
      if (!s) return s;
      if (!pts) {
        const c = s.kites.values().next().value.position;
        pts = [];
        for (let i = 0; i < count; i++) {
          pts.push([c[0] - 3 + Math.random() * 6, c[1] - 2 + Math.random() * 4, c[2] - 2 + Math.random() * 4]);
        }
      }
      return { ...s, windParticles: pts };
    };
  }, n);
}

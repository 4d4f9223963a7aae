// Drives Debian's chromium (headless, playwright-core) against trocar view's page for the view
// tests (tests/integration/view_test.cpp) and prints one JSON line of what the page showed.
//   node tools/view/web/test/view_probe.js live URL SECONDS SCREENSHOT.png
//   node tools/view/web/test/view_probe.js replay FILE.html TIME_S SCREENSHOT.png
// The screenshot's pixels are counted in a second page (a 2-D canvas): "nonblank" is the share of
// pixels of the 3-D scene that differ from the background.
'use strict';
const { chromium } = require('playwright-core');

const [mode, target, arg, shot] = process.argv.slice(2);
const FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
  '--disable-background-networking', '--disable-component-update', '--disable-sync', '--enable-unsafe-swiftshader',
  '--use-angle=swiftshader'];

async function nonblank(browser, png) {
  const page = await browser.newPage();
  const share = await page.evaluate(async (b64) => {
    const img = new Image();
    img.src = 'data:image/png;base64,' + b64;
    await img.decode();
    const c = document.createElement('canvas');
    c.width = img.width; c.height = img.height;
    const g = c.getContext('2d');
    g.drawImage(img, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    let differ = 0;
    for (let i = 0; i < d.length; i += 4) {
      if (Math.abs(d[i] - 0x1e) + Math.abs(d[i + 1] - 0x22) + Math.abs(d[i + 2] - 0x28) > 40) ++differ;
    }
    return differ / (d.length / 4);
  }, png.toString('base64'));
  await page.close();
  return share;
}

(async () => {
  const userDir = require('fs').mkdtempSync(require('os').tmpdir() + '/trocar-view-chromium-');
  const context = await chromium.launchPersistentContext(userDir, {
    executablePath: process.env.TROCAR_CHROMIUM || '/usr/bin/chromium', headless: true, args: FLAGS,
    viewport: { width: 1280, height: 760 } });
  const browser = context;
  const page = context.pages()[0] || await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  let out = {};
  try {
    if (mode === 'live') {
      await page.goto(target);
      await page.waitForFunction(() => window.trocarView && window.trocarView.tip && window.trocarView.updates > 5,
        null, { timeout: 15000 });
      const seconds = Number(arg);
      const start = await page.evaluate(() => ({ n: window.trocarView.arrivals.length, d: window.trocarView.delays_ms.length }));
      await page.waitForTimeout(seconds * 1000);
      out = await page.evaluate((start) => {
        const v = window.trocarView;
        const a = v.arrivals.slice(start.n), d = v.delays_ms.slice(start.d).sort((x, y) => x - y);
        const q = (p) => d.length ? d[Math.min(d.length - 1, Math.floor(p * d.length))] : null;
        return { tip: v.tip, q: v.q, js_seq: v.js_seq, js_utime: v.js_utime, updates: v.updates,
          rate_hz: a.length > 1 ? (a.length - 1) / ((a[a.length - 1] - a[0]) / 1000) : 0,
          delay_p50_ms: q(0.5), delay_p99_ms: q(0.99), delay_samples: d.length,
          readout: document.getElementById('readout').textContent, mode: document.getElementById('mode').textContent,
          step: document.getElementById('step').textContent, arm: document.getElementById('arm').textContent,
          rendered: v.rendered };
      }, start);
      // The tip readout and the state it came from, read at one instant.
      Object.assign(out, await page.evaluate(() => ({ tip: window.trocarView.tip, q: window.trocarView.q,
        js_seq: window.trocarView.js_seq, readout: document.getElementById('readout').textContent })));
    } else {
      await page.goto('file://' + require('path').resolve(target));
      await page.waitForFunction(() => window.trocarView && window.trocarView.seek, null, { timeout: 15000 });
      out = await page.evaluate((t) => {
        const v = window.trocarView;
        const step = v.seek(Number(t));
        return { step, step_text: document.getElementById('step').textContent, t: v.t, duration: v.duration,
          steps: v.steps, tip: v.tip, js_seq: v.js_seq };
      }, arg);
    }
    await page.waitForTimeout(300);
    const png = await page.screenshot({ path: shot });
    const box = await page.evaluate(() => { const r = document.getElementById('scene').getBoundingClientRect();
      return { x: r.x, y: r.y, width: r.width, height: r.height }; });
    out.nonblank = await nonblank(browser, await page.screenshot({ clip: box }));
    out.screenshot_bytes = png.length;
  } catch (e) {
    out.error = String(e);
  }
  out.page_errors = errors;
  process.stdout.write(JSON.stringify(out) + '\n');
  await context.close();
  require('fs').rmSync(userDir, { recursive: true, force: true });
})();

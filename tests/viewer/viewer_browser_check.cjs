// Drives Debian's chromium (headless) through puppeteer-core against a running
// `egocap view`: opens a frame, checks on the canvases' pixels that the
// overlays are drawn (and gone when toggled off), presses → and sees the next
// frame, saves a screenshot, and fails on any console error, page error or
// failed request. It may start before the viewer does: it waits (30 s at
// most) for the frame's URL to answer. Run by tests/viewer/viewer_browser_test.cpp:
//   node viewer_browser_check.cjs <puppeteer-core dir> <frame 0 URL> <screenshot.png>
// Prints one JSON line with what it measured; exit status 0 only when every check passed.
'use strict';
const [puppeteerDir, url, screenshot] = process.argv.slice(2);
const http = require('http');
const puppeteer = require(puppeteerDir);

// Pixels of each overlay's colour (viewer/web/app.js COLOURS) on the canvases of one kind.
function countColours(selector) {
  const near = (d, i, r, g, b) => Math.abs(d[i] - r) < 60 && Math.abs(d[i + 1] - g) < 60 && Math.abs(d[i + 2] - b) < 60;
  const out = { canvases: 0, board: 0, detections: 0, visible: 0, occluded: 0 };
  for (const c of document.querySelectorAll(selector)) {
    out.canvases += 1;
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    for (let i = 0; i < d.length; i += 4) {
      if (near(d, i, 255, 0, 255)) out.board += 1;
      else if (near(d, i, 255, 235, 59)) out.detections += 1;
      else if (near(d, i, 0, 229, 255)) out.visible += 1;
      else if (near(d, i, 255, 145, 0)) out.occluded += 1;
    }
  }
  return out;
}

function waitForServer(target, timeoutMs) {
  const deadline = Date.now() + timeoutMs;
  return new Promise((resolve, reject) => {
    const attempt = () => {
      const req = http.get(target, (res) => {
        res.resume();
        if (res.statusCode === 200) resolve();
        else reject(new Error(`${target}: HTTP ${res.statusCode}`));
      });
      req.on('error', () => {
        if (Date.now() > deadline) reject(new Error(`${target}: no answer in ${timeoutMs} ms`));
        else setTimeout(attempt, 50);
      });
    };
    attempt();
  });
}

(async () => {
  const problems = [];
  const tStart = Date.now();
  const browser = await puppeteer.launch({
    executablePath: '/usr/bin/chromium',
    headless: true,
    defaultViewport: { width: 1280, height: 1000 },
    args: ['--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage', '--no-first-run', '--no-default-browser-check'],
  });
  const result = { launch_ms: Date.now() - tStart };
  try {
    const page = (await browser.pages())[0] || (await browser.newPage());
    result.page_ms = Date.now() - tStart;
    page.on('console', (m) => { if (m.type() === 'error') problems.push(`console error: ${m.text()}`); });
    page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
    page.on('requestfailed', (r) => problems.push(`request failed: ${r.url()} ${r.failure() ? r.failure().errorText : ''}`));
    page.on('response', (r) => { if (r.status() >= 400) problems.push(`HTTP ${r.status()}: ${r.url()}`); });

    // The browser starts while the test makes the store and starts the viewer: wait for it to answer.
    await waitForServer(url, 30000);
    result.server_up_ms = Date.now() - tStart;
    const t0 = Date.now();
    await page.goto(url, { waitUntil: 'load' });
    await page.waitForFunction(() => document.body.dataset.ready === '1', { timeout: 8000 });
    result.frame_ready_ms = Date.now() - t0;
    await page.waitForFunction(() => document.body.dataset.detections !== undefined, { timeout: 8000 });
    result.detections_ready_ms = Date.now() - t0;
    const staticOn = await page.evaluate(countColours, 'figure canvas[data-camera^="cam"]');
    const fisheyeOn = await page.evaluate(countColours, 'figure canvas[data-camera^="fisheye"]');
    result.counted_ms = Date.now() - t0;
    await page.screenshot({ path: screenshot, optimizeForSpeed: true });
    result.screenshot_ms = Date.now() - t0;
    if (staticOn.canvases !== 8) problems.push(`expected 8 static views, got ${staticOn.canvases}`);
    if (fisheyeOn.canvases !== 2) problems.push(`expected 2 fisheye views, got ${fisheyeOn.canvases}`);

    // → : the next frame, with its URL and its overlays.
    const first = await page.evaluate(() => Number(document.body.dataset.frame));
    const t1 = Date.now();
    await page.keyboard.press('ArrowRight');
    await page.waitForFunction((f) => document.body.dataset.ready === '1' && Number(document.body.dataset.frame) === f + 1,
      { timeout: 8000 }, first);
    result.next_frame_ms = Date.now() - t1;
    result.path_after_right = await page.evaluate(() => location.pathname);
    if (!result.path_after_right.endsWith(`/frame/${first + 1}`)) problems.push(`→ led to ${result.path_after_right}`);
    const next = await page.evaluate(countColours, 'figure canvas[data-camera^="fisheye"]');
    if (next.visible < 50) problems.push('labels not drawn on the next frame');
    result.next_counted_ms = Date.now() - t0;

    // Every overlay off: its colours must (nearly) leave the canvases.
    await page.$$eval('#toggles input[data-overlay]', (boxes) => boxes.forEach((b) => { if (b.checked) b.click(); }));
    await page.evaluate(() => new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve))));
    const staticOff = await page.evaluate(countColours, 'figure canvas[data-camera^="cam"]');
    const fisheyeOff = await page.evaluate(countColours, 'figure canvas[data-camera^="fisheye"]');
    result.off_counted_ms = Date.now() - t0;
    Object.assign(result, { staticOn, staticOff, fisheyeOn, fisheyeOff, next_fisheye: next });
    // Frame 0's counts against frame 1's with the overlays off: the same studio, so a fair baseline.
    if (staticOn.board < 50 || staticOff.board > staticOn.board / 10) problems.push('reprojected board not drawn (or not toggled)');
    if (staticOn.detections < 20 || staticOff.detections > staticOn.detections / 10) problems.push('detected corners not drawn (or not toggled)');
    if (fisheyeOn.visible < 50 || fisheyeOff.visible > fisheyeOn.visible / 10) problems.push('visible labels not drawn (or not toggled)');
  } catch (e) {
    problems.push(`exception: ${e.message}`);
  } finally {
    // Killing the browser is as good as closing it here and half a second faster.
    browser.process().kill('SIGKILL');
  }
  result.total_ms = Date.now() - tStart;
  result.problems = problems;
  console.log(JSON.stringify(result));
  process.exit(problems.length ? 1 : 0);
})();

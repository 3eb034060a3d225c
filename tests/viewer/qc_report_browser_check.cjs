// Opens an `egocap qc report` page (a file:// URL) in Debian's chromium
// (headless) through puppeteer-core: the page must load with no console error,
// no page error and no request but the file itself and data: URLs (the report
// is self-contained), and say it is ready. It saves three screenshots: the
// first shown frame's views with every overlay on (<out>/views_on.png), the
// same element with every overlay toggled off (<out>/views_off.png), and the
// whole page (<out>/page.png); the C++ test counts the overlays' colours on
// their pixels. Run by tests/viewer/qc_report_browser_test.cpp:
//   node qc_report_browser_check.cjs <puppeteer-core dir> <report.html> <out dir>
// Prints one JSON line with what it saw; exit status 0 only when every check passed.
'use strict';
const path = require('path');
const [puppeteerDir, report, outDir] = process.argv.slice(2);
const puppeteer = require(puppeteerDir);

(async () => {
  const problems = [];
  const result = {};
  const browser = await puppeteer.launch({
    executablePath: '/usr/bin/chromium',
    headless: true,
    defaultViewport: { width: 1400, height: 1000 },
    args: ['--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage', '--no-first-run', '--no-default-browser-check'],
  });
  try {
    const page = (await browser.pages())[0] || (await browser.newPage());
    const url = 'file://' + path.resolve(report);
    page.on('console', (m) => { if (m.type() === 'error') problems.push(`console error: ${m.text()}`); });
    page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
    page.on('requestfailed', (r) => problems.push(`request failed: ${r.url().slice(0, 120)}`));
    page.on('request', (r) => {
      const u = r.url();
      if (u !== url && !u.startsWith('data:')) problems.push(`the report asked for another resource: ${u.slice(0, 120)}`);
    });
    await page.goto(url, { waitUntil: 'load' });
    await page.waitForFunction(() => document.body.dataset.ready === '1', { timeout: 8000 });
    Object.assign(result, await page.evaluate(() => ({
      title: document.title,
      sequences: document.querySelectorAll('section.sequence').length,
      verdicts: [...document.querySelectorAll('section.sequence')].map((s) => s.dataset.verdict),
      frames: [...document.querySelectorAll('.frame')].map((f) => Number(f.dataset.frame)),
      views: document.querySelectorAll('svg[data-camera]').length,
      images_drawn: [...document.querySelectorAll('svg[data-camera] image')].filter((i) => i.getBBox().width > 0).length,
      timelines: document.querySelectorAll('svg.timeline').length,
      flag_marks: document.querySelectorAll('svg.timeline rect.flag').length,
      pck_tables: document.querySelectorAll('table.pck').length,
      pck_curves: document.querySelectorAll('svg.pck polyline').length,
      label_dots: document.querySelectorAll('.frame .ov.labels circle').length,
      tracker_marks: document.querySelectorAll('.frame .ov.tracker path').length,
    })));
    const views = await page.$('.frame .views');
    if (!views) throw new Error('no frame views on the page');
    await views.screenshot({ path: path.join(outDir, 'views_on.png') });
    await page.screenshot({ path: path.join(outDir, 'page.png'), fullPage: true });
    await page.$$eval('#toggles input[data-overlay]', (boxes) => boxes.forEach((b) => { if (b.checked) b.click(); }));
    await page.evaluate(() => new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve))));
    result.hidden_label_dots = await page.evaluate(
      () => [...document.querySelectorAll('.frame .ov.labels')].filter((g) => getComputedStyle(g).display !== 'none').length);
    await views.screenshot({ path: path.join(outDir, 'views_off.png') });
  } catch (e) {
    problems.push(`exception: ${e.message}`);
  } finally {
    browser.process().kill('SIGKILL');
  }
  result.problems = problems;
  console.log(JSON.stringify(result));
  process.exit(problems.length ? 1 : 0);
})();

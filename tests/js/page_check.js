// Opens a page in headless Chromium (playwright-core, the system's chromium), waits for its
// <model-viewer> to load the model, and prints a JSON report: console errors, page errors, the
// viewer's load result; it saves a screenshot of the page and one of the viewer.
// usage: node page_check.js PAGE.html PAGE.png VIEWER.png [CHROMIUM]
const { chromium } = require('playwright-core');
const [page_path, page_png, viewer_png, exe] = process.argv.slice(2);
(async () => {
  const browser = await chromium.launch({ executablePath: exe || '/usr/bin/chromium', args: [
    '--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync', '--disable-quic'] });
  const page = await browser.newPage({ viewport: { width: 1200, height: 900 } });
  const errors = [];
  page.on('console', m => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('pageerror', e => errors.push(String(e)));
  await page.goto('file://' + page_path, { waitUntil: 'load' });
  const loaded = await page.evaluate(() => new Promise(resolve => {
    const v = document.querySelector('model-viewer');
    if (!v) return resolve('no model-viewer element');
    if (v.loaded) return resolve(true);
    v.addEventListener('load', () => resolve(true));
    v.addEventListener('error', e => resolve('error: ' + JSON.stringify(e.detail)));
    setTimeout(() => resolve('timeout'), 30000);
  }));
  await page.waitForTimeout(1500);  // a few animation frames
  await page.screenshot({ path: page_png, fullPage: true });
  if (loaded === true) await page.locator('model-viewer').screenshot({ path: viewer_png });
  console.log(JSON.stringify({ loaded, errors }));
  await browser.close();
})().catch(e => { console.error(String(e)); process.exit(1); });

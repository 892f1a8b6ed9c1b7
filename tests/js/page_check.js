// Opens a page in headless Chromium (playwright-core, the system's chromium), waits for its
// <model-viewer> to load the model, and prints a JSON report: console errors, page errors, the
// viewer's load result; it saves a screenshot of the page and one of the viewer.
// usage: node page_check.js PAGE.html PAGE.png VIEWER.png [CHROMIUM]
const { open, viewerLoaded } = require('./chromium');
const [page_path, page_png, viewer_png, exe] = process.argv.slice(2);
(async () => {
  const { browser, page, errors } = await open(exe, { width: 1200, height: 900 });
  await page.goto('file://' + page_path, { waitUntil: 'load' });
  const loaded = await viewerLoaded(page);
  await page.waitForTimeout(1500);  // a few animation frames
  await page.screenshot({ path: page_png, fullPage: true });
  if (loaded === true) await page.locator('model-viewer').screenshot({ path: viewer_png });
  console.log(JSON.stringify({ loaded, errors }));
  await browser.close();
})().catch(e => { console.error(String(e)); process.exit(1); });

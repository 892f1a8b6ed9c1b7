// Opens the `dam live --serve` page in headless Chromium (playwright-core, the system's chromium),
// waits for its <model-viewer> to load the character and for frames to arrive over the WebSocket,
// reads the morph target influences the page set on the mesh twice, 0.6 s apart, and prints a JSON
// report (load result, console and page errors, both readings). It prints a line once the character
// has loaded, for the stream to start then. No screenshot: under software WebGL one took 1-36 s
// while the stream re-rendered the page, and that the viewer draws is page_check.js's to check.
// usage: node live_check.js URL [CHROMIUM]
const { open, viewerLoaded } = require('./chromium');
const [url, exe] = process.argv.slice(2);
(async () => {
  const { browser, page, errors } = await open(exe, { width: 900, height: 800 });
  await page.goto(url, { waitUntil: 'load' });
  const loaded = await viewerLoaded(page);
  console.log(JSON.stringify({ event: 'loaded' }));  // the test starts the stream on this line
  const reading = () => page.evaluate(() => ({ frames: window.live.frames, last: window.live.last,
    weights: window.live.weights, applied: window.live.applied }));
  let first = null, second = null;
  try {
    await page.waitForFunction(() => Object.keys(window.live.applied).length > 0, null, { timeout: 30000 });
    first = await reading();
    await page.waitForTimeout(600);
    second = await reading();
  } catch (e) { errors.push(String(e)); }
  console.log(JSON.stringify({ loaded, errors, first, second }));
  await browser.close();
})().catch(e => { console.error(String(e)); process.exit(1); });

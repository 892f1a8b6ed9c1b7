// Opens a page in headless Chromium (playwright-core, the system's chromium), waits for every
// <model-viewer> to load its model, and prints a JSON report: console errors, page errors, the
// viewers' load results; it saves a screenshot of the page, one of the first viewer (VIEWER.png)
// and one of each viewer (VIEWER-<id>.png). A page with a recording (#voice, #play) is also
// played, sought to the middle and paused: the report gives the audio's and each viewer's time.
// usage: node page_check.js PAGE.html PAGE.png VIEWER.png [CHROMIUM]
const { open, viewerLoaded } = require('./chromium');
const [page_path, page_png, viewer_png, exe] = process.argv.slice(2);
(async () => {
  const { browser, page, errors } = await open(exe, { width: 1200, height: 900 });
  // generous: software WebGL (swiftshader) on shared cores takes tens of seconds per viewer's first frame
  page.setDefaultTimeout(150000);
  await page.goto('file://' + page_path, { waitUntil: 'load', timeout: 150000 });
  const loaded = await viewerLoaded(page, 150000);
  await page.waitForTimeout(1500);  // a few animation frames
  let sync = null;
  if (await page.$('#voice')) {
    await page.evaluate(() => new Promise(resolve => {   // the recording ready to play
      const a = document.getElementById('voice');
      if (a.readyState >= 3) return resolve(); a.addEventListener('canplaythrough', resolve, { once: true });
      setTimeout(resolve, 10000);
    }));
    // each step waits for what it did to show: the page's thread is slow under software WebGL
    await page.click('#play');
    await page.waitForFunction(() => document.getElementById('voice').currentTime > 0.2);
    const played = await page.evaluate(() => document.getElementById('voice').currentTime);
    // seek to the middle and pause with the page's button as soon as the seek is done: a stalled
    // page thread would otherwise let the recording play on to its end
    const middle = await page.evaluate(() => new Promise(resolve => {
      const a = document.getElementById('voice');
      a.addEventListener('seeked', () => { document.getElementById('play').click(); resolve(a.duration / 2); },
                         { once: true });
      a.currentTime = a.duration / 2;
    }));
    await page.waitForFunction(() => document.getElementById('voice').paused);
    await page.evaluate(() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r))));
    sync = await page.evaluate(() => {
      const a = document.getElementById('voice');
      return { audio: a.currentTime, duration: a.duration, paused: a.paused,
               button: document.getElementById('play').textContent,
               viewers: Array.from(document.querySelectorAll('model-viewer')).map(v => ({ id: v.id, time: v.currentTime,
                 animation: v.animationName || null, duration: v.duration })) };
    });
    Object.assign(sync, { played, middle });
  }
  const video = await page.evaluate(() => Array.from(document.querySelectorAll('video')).map(
    v => ({ src: v.getAttribute('src'), muted: v.muted, controls: v.controls, autoplay: v.autoplay })));
  await page.screenshot({ path: page_png, fullPage: true });
  if (loaded === true) {
    const viewers = await page.$$('model-viewer');
    for (let i = 0; i < viewers.length; i++) {
      const id = await viewers[i].getAttribute('id');
      await viewers[i].screenshot({ path: viewer_png.replace(/\.png$/, '-' + id + '.png') });
      if (i === 0) await viewers[i].screenshot({ path: viewer_png });
    }
  }
  console.log(JSON.stringify({ loaded, errors, sync, video }));
  await browser.close();
})().catch(e => { console.error(String(e)); process.exit(1); });

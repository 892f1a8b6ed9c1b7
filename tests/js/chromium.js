// What both page checks share: headless Chromium (the system's, through playwright-core) with
// software WebGL, a page that collects console and page errors, and the wait for <model-viewer>.
const { chromium } = require('playwright-core');

async function open(exe, viewport) {
  const browser = await chromium.launch({ executablePath: exe || '/usr/bin/chromium', args: [
    '--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync', '--disable-quic',
    '--autoplay-policy=no-user-gesture-required'] });
  const page = await browser.newPage({ viewport });
  const errors = [];
  page.on('console', m => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('pageerror', e => errors.push(String(e)));
  return { browser, page, errors };
}

// true once every <model-viewer> of the page has loaded its model, else why not: 'no model-viewer
// element', or each viewer's result (true, 'timeout', 'error: ...')
function viewerLoaded(page, timeout = 30000) {
  return page.evaluate(ms => Promise.all(Array.from(document.querySelectorAll('model-viewer')).map(
    v => new Promise(resolve => {
      if (v.loaded) return resolve(true);
      v.addEventListener('load', () => resolve(true));
      v.addEventListener('error', e => resolve('error: ' + JSON.stringify(e.detail)));
      setTimeout(() => resolve('timeout'), ms);
    }))).then(r => r.length === 0 ? 'no model-viewer element' : r.every(x => x === true) ? true : r), timeout);
}

module.exports = { open, viewerLoaded };

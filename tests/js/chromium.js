// What both page checks share: headless Chromium (the system's, through playwright-core) with
// software WebGL, a page that collects console and page errors, and the wait for <model-viewer>.
const { chromium } = require('playwright-core');

async function open(exe, viewport) {
  const browser = await chromium.launch({ executablePath: exe || '/usr/bin/chromium', args: [
    '--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync', '--disable-quic'] });
  const page = await browser.newPage({ viewport });
  const errors = [];
  page.on('console', m => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('pageerror', e => errors.push(String(e)));
  return { browser, page, errors };
}

// true once the page's <model-viewer> has loaded its model, else why not ('timeout', 'error: ...')
function viewerLoaded(page) {
  return page.evaluate(() => new Promise(resolve => {
    const v = document.querySelector('model-viewer');
    if (!v) return resolve('no model-viewer element');
    if (v.loaded) return resolve(true);
    v.addEventListener('load', () => resolve(true));
    v.addEventListener('error', e => resolve('error: ' + JSON.stringify(e.detail)));
    setTimeout(() => resolve('timeout'), 30000);
  }));
}

module.exports = { open, viewerLoaded };

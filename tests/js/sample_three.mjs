// Open tests/js/three_page.html in the system chromium (headless, driven by
// playwright-core; no browser is ever downloaded), load a GLB with three.js
// and print the sampled joint world positions as JSON.
//
//   node tests/js/sample_three.mjs PAGE_URL GLB_URL TIMES_JSON [CHROMIUM]
import { createRequire } from 'node:module';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const modules = process.env.DANCEKIT_NODE_MODULES || path.join(here, 'node_modules');
const require = createRequire(path.join(modules, '_resolve_from_here.js'));
const { chromium } = require('playwright-core');

const [pageUrl, glbUrl, timesJson, executablePath = '/usr/bin/chromium'] = process.argv.slice(2);
const browser = await chromium.launch({
  executablePath,
  headless: true,
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
         '--disable-component-update', '--disable-sync', '--no-first-run'],
});
try {
  const page = await browser.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  await page.goto(pageUrl);
  await page.waitForFunction(() => window.pageReady === true, null, { timeout: 20000 });
  const result = await page.evaluate(([u, t]) => window.sampleClip(u, t), [glbUrl, JSON.parse(timesJson)]);
  result.pageErrors = errors;
  result.browserVersion = browser.version();
  process.stdout.write(JSON.stringify(result));
} finally {
  await browser.close();
}

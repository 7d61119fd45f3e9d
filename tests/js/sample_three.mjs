// Open tests/js/three_page.html in the system chromium (headless, driven by
// playwright-core; no browser is ever downloaded), load a GLB with three.js
// and print the sampled joint world positions as JSON.
//
//   node tests/js/sample_three.mjs PAGE_URL GLB_URL TIMES_JSON [CHROMIUM]
import { launchChromium } from './chromium.mjs';

const [pageUrl, glbUrl, timesJson, executablePath = '/usr/bin/chromium'] = process.argv.slice(2);
const browser = await launchChromium(executablePath);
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

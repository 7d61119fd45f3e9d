// Open a dancekit viewer page (dancekit.preview.write_viewer_html) from file://
// in the system chromium (headless, driven by playwright-core; no browser is
// ever downloaded), wait for window.dancekitViewer.ready and print, as JSON,
// the bone world positions at the given times, the beat flash at other
// times, every request the page made and its errors.
//
//   node tests/js/viewer_check.mjs PAGE_FILE TIMES_JSON FLASH_TIMES_JSON [CHROMIUM]
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import { launchChromium } from './chromium.mjs';

const [pageFile, timesJson, flashJson, executablePath = '/usr/bin/chromium'] = process.argv.slice(2);
const browser = await launchChromium(executablePath);
try {
  const page = await browser.newPage();
  const errors = [];
  const requests = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('request', (r) => requests.push(r.url().slice(0, 60)));
  page.on('requestfailed', (r) => errors.push('request failed: ' + r.url().slice(0, 60)));
  await page.goto(pathToFileURL(path.resolve(pageFile)).href);
  await page.waitForFunction(() => window.dancekitViewer !== undefined, null, { timeout: 30000 });
  await page.evaluate(() => window.dancekitViewer.ready);
  const result = await page.evaluate(async ([times, flashTimes]) => {
    const v = window.dancekitViewer;
    let audio = null;
    if (v.audio) {
      if (v.audio.readyState < 1) {
        await new Promise((res) => {
          v.audio.addEventListener('loadedmetadata', res, { once: true });
          v.audio.addEventListener('error', res, { once: true });
          setTimeout(res, 10000);
        });
      }
      audio = { duration: v.audio.duration, readyState: v.audio.readyState,
                error: v.audio.error ? v.audio.error.code : null };
    }
    return {
      names: v.names,
      duration: v.clip.duration,
      hasMixer: typeof v.mixer.setTime === 'function',
      positions: times.map((t) => v.boneWorldPositions(t)),
      flash: flashTimes.map((t) => v.beatFlash(t)),
      userData: v.clip.userData,
      webgl: v.renderer !== null,
      helper: v.scene.children.some((o) => o.type === 'SkeletonHelper'),
      audio,
    };
  }, [JSON.parse(timesJson), JSON.parse(flashJson)]);
  result.pageErrors = errors;
  result.requests = requests;
  result.browserVersion = browser.version();
  process.stdout.write(JSON.stringify(result));
} finally {
  await browser.close();
}

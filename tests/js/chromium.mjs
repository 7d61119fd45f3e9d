// The one way the project's node scripts start a browser: Debian's chromium,
// headless, driven by playwright-core (which never downloads a browser).
import { createRequire } from 'node:module';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const modules = process.env.DANCEKIT_NODE_MODULES || path.join(here, 'node_modules');
const require = createRequire(path.join(modules, '_resolve_from_here.js'));
const { chromium } = require('playwright-core');

export const CHROMIUM_ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
                              '--disable-component-update', '--disable-sync', '--no-first-run'];

export function launchChromium(executablePath = '/usr/bin/chromium') {
  return chromium.launch({ executablePath, headless: true, args: CHROMIUM_ARGS });
}

#!/bin/sh
# Tools the engine-export tests need in CI (tests/test_gltf.py validator tests,
# tests/test_browser.py, tests/test_blender.py):
#   - Debian chromium (driven headless by playwright-core; no browser download)
#   - Debian blender + python3-numpy (Blender 3.4's glTF importer needs numpy)
#   - node packages pinned in tests/js/package.json: gltf-validator, three, playwright-core
#   - Debian pocl-opencl-icd (PoCL 3.1, LLVM 15): the pip PoCL (3.0, LLVM 14) fails every
#     kernel build on CPUs newer than its LLVM ("unknown target CPU 'generic'", AMD Zen 5);
#     dancekit uses the first OpenCL device that builds its kernels (dancekit/opencl.py)
# Run as root from the repository root: .ci/install-js.sh
# Set DANCEKIT_SKIP_BLENDER=1 to leave the (large) blender package out.
set -eu
cd "$(dirname "$0")/.."
export DEBIAN_FRONTEND=noninteractive
missing=""
# node and npm may come from Debian or from another source (NodeSource bundles npm)
command -v node >/dev/null 2>&1 || missing="$missing nodejs"
command -v npm >/dev/null 2>&1 || missing="$missing npm"
pkgs="chromium pocl-opencl-icd"
if [ "${DANCEKIT_SKIP_BLENDER:-0}" != "1" ]; then
    pkgs="$pkgs blender python3-numpy"
fi
for p in $pkgs; do
    dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"
done
if [ -n "$missing" ]; then
    apt-get update -qq
    # shellcheck disable=SC2086
    apt-get install -y -qq --no-install-recommends $missing
fi
# playwright-core never downloads browsers; the variable guards against any
# dependency that might try.
PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --prefix tests/js --no-audit --no-fund \
    || PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm install --prefix tests/js --no-audit --no-fund
node --version
chromium --version 2>/dev/null || true
command -v blender >/dev/null && blender --version 2>/dev/null | head -1 || true

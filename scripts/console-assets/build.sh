#!/usr/bin/env bash
# Rebuilds the console's vendored three.js bundle (src/console/assets/three.bundle.min.js) and
# copies three.js's licence beside it. Needs Node.js and npm; the versions are pinned in
# package.json and package-lock.json. The bundle is committed, so building dyret needs neither.
set -euo pipefail
cd "$(dirname "$0")"
npm ci --no-audit --no-fund
npm run build
cp node_modules/three/LICENSE ../../src/console/assets/three.LICENSE.txt
echo "three $(node -p 'JSON.parse(require("fs").readFileSync("node_modules/three/package.json")).version'), $(wc -c < ../../src/console/assets/three.bundle.min.js) bytes"

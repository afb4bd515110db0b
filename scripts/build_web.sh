#!/usr/bin/env bash
# Prepares the web viewer (web/): installs its npm packages exactly as locked
# (`npm ci`: three.js, and playwright-core for the browser test) and copies
# the parts of three.js the viewer imports into web/vendor/, which
# web/index.html maps with an import map. Nothing is fetched at run time.
# Idempotent: skips `npm ci` while web/node_modules matches package-lock.json.
#   scripts/build_web.sh [--force]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../web"

if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
  echo "[web] error: node and npm are needed (scripts/install_deps.sh installs them)" >&2
  exit 1
fi

lock_hash=$(sha256sum package-lock.json | cut -d' ' -f1)
stamp=node_modules/.mcoo-lock-sha256
if [ "${1:-}" = "--force" ] || [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$lock_hash" ]; then
  echo "[web] npm ci in web/ (node $(node --version), npm $(npm --version))"
  npm ci --no-audit --no-fund --loglevel=error
  echo "$lock_hash" > "$stamp"
else
  echo "[web] node_modules up to date"
fi

# Only the files the viewer imports (three's ES module build and the orbit
# controls), not the whole package.
THREE=node_modules/three
FILES=(
  build/three.module.js
  build/three.core.js
  examples/jsm/controls/OrbitControls.js
  LICENSE
)
rm -rf vendor.tmp
for file in "${FILES[@]}"; do
  mkdir -p "vendor.tmp/three/$(dirname "$file")"
  cp "$THREE/$file" "vendor.tmp/three/$file"
done
node -e 'console.log(require("./node_modules/three/package.json").version)' \
  > vendor.tmp/three/VERSION
rm -rf vendor
mv vendor.tmp vendor
echo "[web] three.js $(cat vendor/three/VERSION) copied to web/vendor/three"

#!/usr/bin/env bash
# mcoo set-up and entry points for a fresh Debian 12 machine.
#   ./mcoo.sh demo    install missing packages, build, run the demo on the embedded default
#   ./mcoo.sh test    install missing packages, build, run the whole test suite (CTest)
#   ./mcoo.sh build   install missing packages and build only
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"

BUILD_DIR=${MCOO_BUILD_DIR:-build}
JOBS=${MCOO_JOBS:-$(nproc)}

build() {
  ./scripts/install_deps.sh
  # The web viewer's npm packages (needs the npm registry once); without
  # them `mcoo serve` still serves the API and the browser test skips.
  if ! ./scripts/build_web.sh; then
    if [ "${CI:-}" = true ]; then exit 1; fi
    echo "[web] warning: web viewer not prepared (scripts/build_web.sh failed)" >&2
  fi
  cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release -DMCOO_BUILD_TESTS="${1:-ON}"
  cmake --build "$BUILD_DIR" -j"$JOBS"
}

case "${1:-}" in
  demo)
    build OFF
    ./scripts/demo.sh "$BUILD_DIR/src/cli/mcoo"
    ;;
  test)
    build ON
    ctest --test-dir "$BUILD_DIR" -j"$JOBS" --output-on-failure
    ;;
  build)
    build ON
    ;;
  *)
    echo "usage: $0 demo|test|build" >&2
    exit 2
    ;;
esac

#!/usr/bin/env bash
# The demo: runs what mcoo can do end to end on the embedded default.
set -euo pipefail
MCOO=${1:-build/src/cli/mcoo}
cd "$(dirname "${BASH_SOURCE[0]}")/.."
mkdir -p maps/demo
"$MCOO" --version

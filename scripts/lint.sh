#!/usr/bin/env bash
# Runs clang-format (check) and clang-tidy over the sources.
#   scripts/lint.sh [--fix]   needs a configured build/ (compile_commands.json)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
mapfile -t files < <(git ls-files 'src/*.cc' 'src/*.h' 'tests/*.cc' 'tests/*.h' 'bench/*.cc')
if [ "${1:-}" = "--fix" ]; then
  clang-format -i "${files[@]}"
else
  clang-format --dry-run --Werror "${files[@]}"
fi
if [ -f build/compile_commands.json ]; then
  mapfile -t sources < <(printf '%s\n' "${files[@]}" | grep '^src/.*\.cc$')
  clang-tidy -p build --quiet "${sources[@]}"
fi

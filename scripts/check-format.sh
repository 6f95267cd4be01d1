#!/usr/bin/env bash
# Fails when a C++ file differs from the project's .clang-format (clang-format 14, Debian
# 12's; scripts/install-deps.sh installs it). --fix rewrites the files instead. CI runs the
# check first (scripts/test.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
mapfile -t files < <(find server client tests bench \( -name '*.cpp' -o -name '*.h' \) | sort)
if [ "${1:-}" = --fix ]; then
  clang-format -i "${files[@]}"
  exit 0
fi
report=$(mktemp)
trap 'rm -f "$report"' EXIT
if ! clang-format --dry-run --Werror "${files[@]}" 2>"$report"; then
  grep -o '^[^:]*\.\(cpp\|h\)' "$report" | sort -u | sed 's/^/  /' >&2
  echo "check-format: the files above differ from .clang-format (scripts/check-format.sh --fix)" >&2
  exit 1
fi
echo "check-format: ${#files[@]} files match .clang-format"

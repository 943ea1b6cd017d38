#!/usr/bin/env bash
# Fails if any C++ source differs from .clang-format (run `tools/check_format.sh --fix` to apply).
set -euo pipefail
cd "$(dirname "$0")/.."
mapfile -t files < <(git ls-files --cached --others --exclude-standard '*.h' '*.cpp' '*.hpp' 2>/dev/null | grep -E '\.(h|cpp|hpp)$' || true)
if [ ${#files[@]} -eq 0 ]; then mapfile -t files < <(find ingest paging render tools tests -name '*.h' -o -name '*.cpp'); fi
if [ "${1:-}" = "--fix" ]; then clang-format -i "${files[@]}"; exit 0; fi
clang-format --dry-run -Werror "${files[@]}"
echo "format: ${#files[@]} files OK" >&2

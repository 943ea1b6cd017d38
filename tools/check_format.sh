#!/usr/bin/env bash
# Fails if any C++ source or GLSL shader differs from .clang-format (shaders: shaders/.clang-format;
# run `tools/check_format.sh --fix` to apply).
set -euo pipefail
cd "$(dirname "$0")/.."
mapfile -t files < <(git ls-files --cached --others --exclude-standard '*.h' '*.cpp' '*.hpp' 2>/dev/null | grep -E '\.(h|cpp|hpp)$' || true)
if [ ${#files[@]} -eq 0 ]; then mapfile -t files < <(find core ingest vk paging render tools tests -name '*.h' -o -name '*.cpp'); fi
# GLSL shaders, formatted as C++ under shaders/.clang-format (includes keep their order).
mapfile -t shaders < <(git ls-files --cached --others --exclude-standard 'shaders/*.comp' 'shaders/*.glsl' 2>/dev/null || true)
if [ ${#shaders[@]} -eq 0 ]; then mapfile -t shaders < <(find shaders -name '*.comp' -o -name '*.glsl'); fi
if [ "${1:-}" = "--fix" ]; then
    clang-format -i "${files[@]}"
    for f in "${shaders[@]}"; do clang-format --assume-filename="$f.cpp" -i "$f"; done
    exit 0
fi
clang-format --dry-run -Werror "${files[@]}"
for f in "${shaders[@]}"; do clang-format --assume-filename="$f.cpp" --dry-run -Werror "$f"; done
echo "format: ${#files[@]} C++ files and ${#shaders[@]} shaders OK" >&2

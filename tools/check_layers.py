#!/usr/bin/env python3
"""Fails on any #include that points up a layer (DESIGN.md):

    python -> tools -> render -> paging -> (ingest, vk) -> core

shaders/ holds the layouts shared by C++ and GLSL: paging and above may include them, they
include nothing of ours. tests/ may include anything. An include written relative to its own
folder ("types.h") is that folder's. Usage: check_layers.py [ROOT] | --self-test
"""
import os
import re
import sys
import tempfile

ALLOWED = {
    "core": {"core"},
    "ingest": {"core", "ingest"},
    "vk": {"core", "vk"},
    "shaders": {"shaders"},
    "paging": {"core", "ingest", "vk", "shaders", "paging"},
    "render": {"core", "ingest", "vk", "shaders", "paging", "render"},
}
ALLOWED["tools"] = ALLOWED["render"] | {"tools"}
ALLOWED["python"] = ALLOWED["tools"] | {"python"}
LAYERS = set(ALLOWED) | {"tests"}
SOURCES = (".h", ".hpp", ".cpp", ".glsl", ".comp")
INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"')


def violations(root):
    """Yields 'file:line: message' for each include that points up or sideways."""
    for top in sorted(LAYERS):
        base = os.path.join(root, top)
        for dirpath, _, files in os.walk(base):
            for name in sorted(files):
                if not name.endswith(SOURCES):
                    continue
                path = os.path.join(dirpath, name)
                rel = os.path.relpath(path, root)
                with open(path, encoding="utf-8", errors="replace") as f:
                    for lineno, line in enumerate(f, 1):
                        m = INCLUDE.match(line)
                        if not m:
                            continue
                        target = m.group(1)
                        first = target.split("/")[0]
                        if "/" not in target or first not in LAYERS | {"tests"}:
                            continue  # own folder, or a library header spelt with quotes
                        if top == "tests" or first == top:
                            continue
                        if first not in ALLOWED[top]:
                            yield (f"{rel}:{lineno}: {top}/ includes \"{target}\": {first}/ is not "
                                   f"below {top}/ (allowed: {', '.join(sorted(ALLOWED[top]))})")


def self_test():
    """The check must find an up-include and pass a clean tree."""
    with tempfile.TemporaryDirectory() as d:
        def write(rel, text):
            os.makedirs(os.path.dirname(os.path.join(d, rel)), exist_ok=True)
            with open(os.path.join(d, rel), "w") as f:
                f.write(text)
        write("core/a.h", '#include "b.h"\n#include <vector>\n')
        write("paging/p.h", '#include "core/a.h"\n#include "vk/v.h"\n')
        write("render/r.cpp", '#include "paging/p.h"\n')
        if list(violations(d)):
            return "a clean tree was reported"
        write("paging/bad.cpp", '#include "render/r.h"\n')
        write("ingest/bad.h", '  #  include "vk/v.h"\n')
        write("core/bad.glsl", '#include "ingest/x.h"\n')
        found = list(violations(d))
        if len(found) != 3 or not all("bad" in v for v in found):
            return f"expected 3 violations, got {found}"
    return None


def main():
    if sys.argv[1:] == ["--self-test"]:
        err = self_test()
        print("check_layers self-test:", err or "ok")
        return 1 if err else 0
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..")
    found = list(violations(root))
    for v in found:
        print(v)
    print(f"check_layers: {len(found)} include(s) pointing up a layer")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())

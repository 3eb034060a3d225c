#!/usr/bin/python3
"""The house's arrows, checked: every #include "room/..." in a stage library's
files names its own room or a room its CMakeLists.txt DEPS list
(egocap_stage_library(<room> DEPS egocap_<room> ...)), so the include graph
and the link graph are the same graph, and it has no cycle.

    scripts/check_includes.py [CHECKOUT]     exit 0: clean; 1: each violation printed

cli/, tests/, bench/ and fuzz/ may include every room (DESIGN.md), so they are
not checked. A generated header (build tree) is not a room.
"""
import pathlib
import re
import sys

ROOT = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).resolve().parent.parent)
INCLUDE = re.compile(r'^\s*#\s*include\s+"([a-z_]+)/[^"]+"', re.M)
LIBRARY = re.compile(r"egocap_stage_library\(\s*([a-z_]+)\s+DEPS\s+([^)]*)\)", re.S)


def rooms_and_deps():
    deps = {}
    for cmake in sorted(ROOT.glob("*/CMakeLists.txt")):
        text = re.sub(r"#.*", "", cmake.read_text())
        for room, dep_list in LIBRARY.findall(text):
            deps[room] = {d[len("egocap_"):] for d in dep_list.split() if d.startswith("egocap_")}
    return deps


def cycle(deps):
    """A dependency cycle among the rooms, or None."""
    state = {}

    def visit(room, path):
        state[room] = "open"
        for d in sorted(deps.get(room, ())):
            if state.get(d) == "open":
                return path + [room, d]
            if d not in state:
                found = visit(d, path + [room])
                if found:
                    return found
        state[room] = "done"
        return None

    for room in sorted(deps):
        if room not in state:
            found = visit(room, [])
            if found:
                return found
    return None


def main():
    deps = rooms_and_deps()
    if "core" not in deps:
        sys.exit(f"check_includes: no egocap_stage_library(core ...) under {ROOT}")
    problems = []
    for room, allowed in sorted(deps.items()):
        for source in sorted((ROOT / room).rglob("*")):
            if source.suffix not in (".h", ".cpp", ".inc", ".in"):
                continue
            for line_no, line in enumerate(source.read_text(errors="replace").splitlines(), 1):
                m = INCLUDE.match(line)
                if not m:
                    continue
                target = m.group(1)
                if target == room or target not in deps:
                    continue
                if target not in allowed:
                    problems.append(f"{source.relative_to(ROOT)}:{line_no}: {room} includes {target}/ but "
                                    f"{room}/CMakeLists.txt's DEPS do not list egocap_{target}")
    loop = cycle(deps)
    if loop:
        problems.append("the rooms' DEPS form a cycle: " + " -> ".join(loop))
    for p in problems:
        print(p)
    print(f"check_includes: {len(deps)} rooms, {len(problems)} violations")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())

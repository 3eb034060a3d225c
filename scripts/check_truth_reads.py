#!/usr/bin/python3
"""Truth only compares (the house rule; issue 20: "no stage reads truth/"):
no stage, the CLI or the demo's pipeline names synth's truth/ folder, except
where listed in KNOWN below with the reason it is still there.

    scripts/check_truth_reads.py [CHECKOUT]     exit 0: clean; 1: each read printed

What counts as a read: a string literal in C++ code (comments left out) that
is "truth" or starts with "truth/"; in scripts/demo.sh, a line outside a
comment or an `echo`/`step` line that names truth/ but is not a
scripts/compare_*.py call (the comparisons after the pipeline may read it).
synth/ (which writes truth), testing/, tests/, bench/ and fuzz/ are not
checked.
"""
import pathlib
import re
import sys

ROOT = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).resolve().parent.parent)
UNCHECKED = {"synth", "testing", "tests", "bench", "fuzz", "build", "schemas", "docs", "scripts", "cmake"}
LITERAL = re.compile(r'"(truth(?:/[^"]*)?)"')
# The reads still in a stage, each with the issue that removes it.
KNOWN = {
    "augment/batch.cpp": "augment --truth-masks, off by default: recolouring by synth's garment masks, to compare the "
    "keyer with the truth",
    "viewer/qc_report.cpp": "qc report --truth SESSION_DIR, only when asked: the report's comparison of the stored labels "
    "with a synth session's truth (PCK, AUC; issue 19); it feeds no stage",
}


def code_lines(text):
    """Lines of C++ with // and /* */ comments blanked (string contents kept)."""
    out, in_block = [], False
    for line in text.split("\n"):
        kept, i, in_string = [], 0, False
        while i < len(line):
            if in_block:
                end = line.find("*/", i)
                if end < 0:
                    i = len(line)
                    continue
                in_block, i = False, end + 2
                continue
            c = line[i]
            if in_string:
                kept.append(c)
                if c == "\\" and i + 1 < len(line):
                    kept.append(line[i + 1])
                    i += 1
                elif c == '"':
                    in_string = False
            elif line.startswith("//", i):
                break
            elif line.startswith("/*", i):
                in_block, i = True, i + 2
                continue
            else:
                kept.append(c)
                in_string = c == '"'
            i += 1
        out.append("".join(kept))
    return out


def main():
    found = []
    for path in sorted(ROOT.glob("*/*.*")) + sorted(ROOT.glob("*/*/*.*")):
        rel = path.relative_to(ROOT)
        if rel.parts[0] in UNCHECKED or path.suffix not in (".cpp", ".h"):
            continue
        for n, line in enumerate(code_lines(path.read_text(errors="replace")), 1):
            if LITERAL.search(line) and str(rel.as_posix()) not in KNOWN:
                found.append(f"{rel}:{n}: {line.strip()}")
    demo = ROOT / "scripts/demo.sh"
    for n, line in enumerate(demo.read_text().split("\n"), 1):
        s = line.strip()
        if "truth/" not in s or s.startswith("#") or s.startswith(("echo", "step")) or "scripts/compare_" in s:
            continue
        found.append(f"scripts/demo.sh:{n}: {s}")
    for p in KNOWN:
        if not (ROOT / p).exists() or not any(LITERAL.search(l) for l in code_lines((ROOT / p).read_text())):
            found.append(f"{p}: listed in KNOWN but reads no truth any more: take it off the list")
    if found:
        print("truth read outside a comparison:")
        print("\n".join(found))
        return 1
    print(f"no stage reads truth/ but the {len(KNOWN)} known place(s): " + "; ".join(f"{p} ({w})" for p, w in KNOWN.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Do two test runs print the same figures? compare_figures.py OLD.xml NEW.xml

Reads two ctest JUnit reports (scripts/test.sh writes <build>/ctest-junit.xml,
each test's whole output) and compares, per test, the lines it printed,
leaving out what changes from run to run: timings, log timestamps, paths,
process ids and GoogleTest's own lines. Fixture setups are skipped. A unit
suite (`Suite.*`) is compared with the lines of the same suite's tests in the
old report when that one ran them one by one. Exit status 1 when a test
prints other figures."""
import collections
import re
import sys
import xml.etree.ElementTree as ET

VOLATILE = re.compile(
    r"\[ +(RUN|OK|PASSED|SKIPPED) +\]|\(\d+ ms\)|Running main|\[==========\]|\[----------\]|"
    r"Note: Google Test filter|Global test|test-tmp|_\d{3,}\b|\d+(\.\d+)? ?(ms|s)\b|frames/s|"
    r"\beta\b|done in|per frame|samples/s|/work/|/tmp/")
TIMESTAMP = re.compile(r"^\[\d{4}-[^]]*\] ")


def figures(case):
    out = case.findtext("system-out") or ""
    return [TIMESTAMP.sub("", l) for l in out.splitlines() if l.strip() and not VOLATILE.search(l)]


def load(path):
    tests = {}
    for case in ET.parse(path).getroot().iter("testcase"):
        name = case.get("name").split()[0]
        if not name.startswith("fixture."):
            tests[name] = figures(case)
    return tests


def main():
    old, new = load(sys.argv[1]), load(sys.argv[2])
    by_suite = collections.defaultdict(collections.Counter)
    for name, lines in old.items():
        by_suite[name.rsplit(".", 1)[0]].update(lines)
    compared = differ = 0
    for name, lines in sorted(new.items()):
        if name.endswith(".*"):
            suite = name[:-2]
            if name in old:
                same = old[name] == lines
            elif suite in by_suite:
                # Lines the suite prints now must be lines its tests printed (its
                # e2e namesakes may have printed more).
                same = not (collections.Counter(lines) - by_suite[suite])
            else:
                continue
        elif name in old:
            same = old[name] == lines
        else:
            continue
        compared += 1
        if not same:
            differ += 1
            print(f"DIFFERENT: {name}")
    print(f"{compared} tests compared, {differ} print other figures")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Time per test tier from a ctest run: ctest_tiers.py BUILD_DIR/ctest-junit.xml

Tiers are ctest labels (tests/CMakeLists.txt); the JUnit report (ctest
--output-junit) has each test's time, `ctest -N -L <tier>` its tier. The tests
of one run overlap (ctest -j), so a tier's figure is the sum of its tests'
times, not wall time; the slowest tests are listed too. A ctest test of the
unit and fuzz-smoke tiers is a whole GoogleTest suite (tests/gtest_suites.cmake):
the "gtest" column counts the GoogleTest tests that ran, read from each test's
output ("[==========] N tests from M test suites ran.")."""
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

TIERS = ["fixture", "unit", "fuzz-smoke", "e2e", "browser", "cluster"]


def tests_with_label(build, label):
    out = subprocess.run(["ctest", "--test-dir", build, "-N", "-L", f"^{label}$"],
                         capture_output=True, text=True, check=True).stdout
    return set(re.findall(r"^\s*Test\s+#\d+:\s+(\S+)", out, re.M))


def main():
    junit = sys.argv[1]
    build = os.path.dirname(os.path.abspath(junit))
    times, gtests = {}, {}
    for case in ET.parse(junit).getroot().iter("testcase"):
        # Parametrised tests are named "Suite/Test.Case/param  # GetParam() = ..."
        name = case.get("name").split()[0]
        times[name] = float(case.get("time") or 0)
        out = case.findtext("system-out") or ""
        ran = re.search(r"^\[==========\] (\d+) tests? from \d+ test suites? ran", out, re.M)
        gtests[name] = int(ran.group(1)) if ran else 1
    print(f"{'tier':<12} {'tests':>5} {'gtest':>5} {'sum of test times':>18}   slowest")
    for tier in TIERS:
        names = tests_with_label(build, tier) & set(times)
        if tier == "e2e":
            names -= tests_with_label(build, "fixture")
        if not names:
            continue
        total = sum(times[n] for n in names)
        slow = sorted(names, key=lambda n: -times[n])[:3]
        ran = sum(gtests[n] for n in names)
        print(f"{tier:<12} {len(names):>5} {ran:>5} {total:>16.0f} s   " +
              ", ".join(f"{n} {times[n]:.0f} s" for n in slow))


if __name__ == "__main__":
    main()

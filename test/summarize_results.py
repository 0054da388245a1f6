#!/usr/bin/env python3
"""Print every JUnit result file's counts and one closing line 'tests: N passed, N failed'.

Usage: summarize_results.py PYTEST_XML CATKIN_TEST_RESULTS_DIR
Exit status 1 if any test failed or errored, or if catkin produced no result at all.
"""
import glob
import os
import sys
import xml.etree.ElementTree as ET


def count(path):
    passed = failed = skipped = 0
    root = ET.parse(path).getroot()
    for case in root.iter("testcase"):
        if case.find("failure") is not None or case.find("error") is not None:
            failed += 1
        elif case.find("skipped") is not None:
            skipped += 1
        else:
            passed += 1
    return passed, failed, skipped


def main(pytest_xml, results_dir):
    files = ([pytest_xml] if os.path.exists(pytest_xml) else []) + sorted(
        glob.glob(os.path.join(results_dir, "**", "*.xml"), recursive=True))
    total = [0, 0, 0]
    catkin_files = 0
    for path in files:
        try:
            p, f, s = count(path)
        except ET.ParseError as e:
            p, f, s = 0, 1, 0
            print("  unreadable result file %s: %s" % (path, e))
        if path != pytest_xml:
            catkin_files += 1
        total = [total[0] + p, total[1] + f, total[2] + s]
        print("  %-60s %3d passed %3d failed %3d skipped" % (os.path.relpath(path), p, f, s))
    if not os.path.exists(pytest_xml):
        print("  pytest wrote no result file")
        total[1] += 1
    if catkin_files == 0:
        print("  catkin run_tests produced no result (see .build/run_tests.log)")
        total[1] += 1
    line = "%d passed, %d failed" % (total[0], total[1])
    if total[2]:
        line += ", %d skipped" % total[2]
    print("tests: " + line)
    return 1 if total[1] else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))

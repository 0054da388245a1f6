"""Odd scenario files (vs_grasping.bench.scenario.read_scenario_yaml and the benchmark entry
point): a directory, an unreadable, non-UTF-8, too large or too deeply nested file and YAML alias
bombs each give one short line on stderr naming the file, rc 2, no traceback."""
import os
import subprocess
import sys

import pytest

from vs_grasping.bench.scenario import (MAX_SCENARIO_BYTES, SCENARIO_DIR, load_scenario,
                                        short_message)

BILLION_LAUGHS = "".join(
    ["a: &a [%s]\n" % ", ".join(['"lol"'] * 9)]
    + ["%s: &%s [%s]\n" % (c, c, ", ".join(["*" + p] * 9)) for p, c in zip("abcdefgh", "bcdefghi")]
    + ["trials: *i\n"])


def run_benchmark(scenario, tmp_path):
    """The entry point as a user runs it: (rc, stdout, stderr)."""
    out = subprocess.run([sys.executable, "-m", "vs_grasping.bench.benchmark_runner",
                          "--scenario", str(scenario), "--out", str(tmp_path / "out"),
                          "--dry-run"], capture_output=True, text=True, timeout=120)
    return out.returncode, out.stdout, out.stderr


def assert_refused(scenario, tmp_path, problem):
    rc, stdout, stderr = run_benchmark(scenario, tmp_path)
    assert rc == 2, (rc, stdout, stderr[:2000])
    assert "Traceback" not in stderr and stdout == ""
    assert stderr.count("\n") == 1 and len(stderr) < 300, stderr[:2000]
    assert str(scenario) in stderr and problem in stderr, stderr


def test_a_directory(tmp_path):
    d = tmp_path / "scenarios"
    d.mkdir()
    assert_refused(d, tmp_path, "is a directory")


def test_an_unreadable_file(tmp_path):
    # root reads through any mode bits; /proc/self/mem opens but its first page cannot be read
    assert_refused("/proc/self/mem", tmp_path, "cannot read it: Input/output error")
    if os.geteuid() != 0:
        p = tmp_path / "locked.yaml"
        p.write_text("trials: []\n")
        p.chmod(0)
        assert_refused(p, tmp_path, "cannot read it: Permission denied")


def test_a_file_that_is_not_utf8(tmp_path):
    p = tmp_path / "latin1.yaml"
    p.write_bytes("name: caf\u00e9\ntrials: []\n".encode("latin-1"))
    assert_refused(p, tmp_path, "not UTF-8 text (byte 0xe9 at offset 9)")


def test_a_billion_laughs_alias_bomb(tmp_path):
    p = tmp_path / "bomb.yaml"
    p.write_text(BILLION_LAUGHS)
    assert_refused(p, tmp_path, "YAML aliases expand to more than")


def test_a_self_referring_alias_and_deep_nesting(tmp_path):
    p = tmp_path / "loop.yaml"
    p.write_text("trials: &t [*t]\n")
    assert_refused(p, tmp_path, "alias refers to its own anchor")
    p = tmp_path / "deep.yaml"
    p.write_text("trials: " + "[" * 50000 + "]" * 50000 + "\n")
    assert_refused(p, tmp_path, "nested too deeply")


def test_a_huge_file_and_a_huge_value(tmp_path):
    p = tmp_path / "huge.yaml"
    p.write_text("description: '%s'\n" % ("x" * MAX_SCENARIO_BYTES))
    assert_refused(p, tmp_path, "larger than")
    p = tmp_path / "long_value.yaml"
    p.write_text("trials:\n  - {object: %s, position: [0, 0.1]}\n" % ("m" * 200000))
    assert_refused(p, tmp_path, "trials[0].object: unknown object")


def test_bad_yaml_is_one_line_with_its_position(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("trials:\n  - {object: orange\n")
    with pytest.raises(ValueError) as e:
        load_scenario(str(p))
    msg = str(e.value)
    assert "\n" not in msg and str(p) in msg and "not valid YAML" in msg and "line 3" in msg


def test_built_in_scenarios_with_aliases_still_load():
    # household and camera_error share blocks through anchors: aliases as such stay allowed
    for name in ("household", "camera_error"):
        assert load_scenario(os.path.join(SCENARIO_DIR, name + ".yaml")).trials


def test_short_message():
    assert short_message("a\n  b\tc") == "a b c"
    long = short_message("x" * 10000 + "END")
    assert len(long) <= 270 and long.endswith("END") and " ... " in long

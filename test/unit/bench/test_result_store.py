"""The benchmark's output folder (bench/result_store.py) when a run was killed mid-write: a
trials.jsonl whose last line is cut short resumes with a warning, that trial is run again, and
results.json is never half written."""
import json
import os

import yaml

from vs_grasping.bench.result_store import RESULTS_FILE, TRIALS_JSONL, ResultStore
from vs_grasping.bench.scenario import load_scenario
from vs_grasping.bench.scoring import make_result

ORIGIN = (0.50, -0.10)


def scenario(tmp_path):
    p = tmp_path / "scen.yaml"
    p.write_text(yaml.safe_dump({"seed": 1, "trials": [
        {"object": o, "position": [0.0, 0.1]} for o in ("water_bottle", "orange", "tall_mug")]}))
    return load_scenario(str(p), ORIGIN)


def finished(trial):
    return {"index": trial.index, "key": trial.key(), "success": True}


def test_a_cut_last_line_is_skipped_with_a_warning_and_rerun(tmp_path):
    scen, out = scenario(tmp_path), tmp_path / "run"
    store = ResultStore(str(out), scen)
    for t in scen.trials[:2]:
        store.record(finished(t), write_outputs=False)
    jsonl = out / TRIALS_JSONL
    text = jsonl.read_bytes()
    jsonl.write_bytes(text[:-15])                   # killed while appending the second line
    said = []
    store = ResultStore(str(out), scen, logger=said.append)
    assert [t.index for t in store.pending()] == [1, 2]
    assert len(said) == 1 and "line(s) 2 cut short" in said[0] and "warning" in said[0], said
    # the folder was rewritten without the half line: appending goes on cleanly
    store.record(finished(scen.trials[1]), write_outputs=False)
    lines = jsonl.read_text().splitlines()
    assert [json.loads(line)["index"] for line in lines] == [0, 1]
    assert ResultStore(str(out), scen).pending() == [scen.trials[2]]


def test_a_cut_multibyte_character_and_a_non_object_line(tmp_path):
    scen, out = scenario(tmp_path), tmp_path / "run"
    ResultStore(str(out), scen).record(finished(scen.trials[0]), write_outputs=False)
    with open(out / TRIALS_JSONL, "ab") as f:
        f.write(b'[1, 2]\n{"index": 1, "message": "caf\xc3')    # a list, then bad UTF-8
    said = []
    store = ResultStore(str(out), scen, logger=said.append)
    assert [t.index for t in store.pending()] == [1, 2]
    assert "line(s) 2, 3 cut short" in said[0]


def test_outputs_are_whole_files(tmp_path):
    scen, out = scenario(tmp_path), tmp_path / "run"
    store = ResultStore(str(out), scen)
    store.record(make_result(scen.trials[0], {"abort": "the grasp stack died", "worker": "w0"}))
    doc = json.loads((out / RESULTS_FILE).read_text())
    assert [r["index"] for r in doc["trials"]] == [0]
    assert (out / "summary.md").exists() and (out / "scenario.yaml").exists()
    # no temporaries left beside them
    assert not [n for n in os.listdir(out) if n.endswith(".tmp")]

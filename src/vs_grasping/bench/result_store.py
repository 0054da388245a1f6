"""The output folder of a benchmark run: results.json, trials.jsonl, summary.md, the heat map,
envelope.png (scenarios with sweeps) and scenario.yaml; reopening a folder resumes the run (`ResultStore`). Every file but the appended
trials.jsonl is written whole or not at all (vs_grasping.atomic_file); a trials.jsonl line cut
short by a kill is skipped with a warning and its trial run again."""
import json
import math
import os
from typing import Dict, List, Optional

import yaml

from vs_grasping.atomic_file import atomic_write, write_json, write_text
from vs_grasping.bench.report import (ENVELOPE_PNG, envelope_lines, mean_time_to_lift,
                                      summary_markdown, write_envelope_figure, write_heatmap)
from vs_grasping.bench.scenario import Scenario
from vs_grasping.bench.scoring import summarize
from vs_grasping.bench.trial import Trial

RESULTS_FILE = "results.json"
TRIALS_JSONL = "trials.jsonl"          # one finished trial per line, appended as they finish
SUMMARY_MD = "summary.md"
HEATMAP_PNG = "grid_heatmap.png"
SCENARIO_COPY = "scenario.yaml"


def json_safe(o):
    """NaN/inf -> None recursively (results.json is strict JSON)."""
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v) for v in o]
    return o


class ResultStore:
    """The output folder of one run: finished trials in trials.jsonl (appended as they finish,
    so an interrupted run keeps them), results.json, summary.md and the heat map rewritten after
    each. Reopening the same folder with the same scenario resumes: `pending()` leaves out the
    trials already finished (matched by index and definition key)."""

    def __init__(self, out_dir: str, scenario: Scenario, retry_aborted: bool = False,
                 logger=None):
        self.out_dir, self.scenario = out_dir, scenario
        self.log = logger or (lambda msg: None)
        os.makedirs(os.path.join(out_dir, "trials"), exist_ok=True)
        self.results: Dict[int, dict] = {}
        self.run_info: dict = {}
        by_index = {t.index: t for t in scenario.trials}
        path = os.path.join(out_dir, TRIALS_JSONL)
        stale, cut = 0, []
        if os.path.exists(path):
            with open(path, "rb") as f:
                lines = f.read().split(b"\n")
            for number, raw in enumerate(lines, 1):
                line = raw.strip()
                if not line:
                    continue
                try:
                    r = json.loads(line.decode("utf-8"))
                    if not isinstance(r, dict):
                        raise ValueError("not an object")
                except ValueError:        # a line cut short by a kill (or bad UTF-8): redo it
                    cut.append(number)
                    continue
                t = by_index.get(r.get("index"))
                if t is None or r.get("key") != t.key():
                    stale += 1
                elif retry_aborted and r.get("aborted_by_benchmark"):
                    continue
                else:
                    self.results[t.index] = r
            if cut:
                self.log("warning: %s: line(s) %s cut short (a run killed while writing?): "
                         "ignored, their trials are run again"
                         % (path, ", ".join(str(n) for n in cut[:5]) + (" ..." if len(cut) > 5
                                                                        else "")))
            if stale:
                self.log("%s: %d finished trial(s) do not match this scenario; they are "
                         "run again" % (path, stale))
            self._rewrite_jsonl()
        with atomic_write(os.path.join(out_dir, SCENARIO_COPY)) as f:
            yaml.safe_dump(scenario.source, f, sort_keys=False)

    def previous_runs(self) -> List[dict]:
        """The `runs` list (started, wall_time_s, workers, ...) of the results.json in the folder,
        so the wall time of a resumed run adds up; [] when there is none."""
        try:
            with open(os.path.join(self.out_dir, RESULTS_FILE)) as f:
                runs = json.load(f)["summary"].get("runs", [])
            return [r for r in runs if isinstance(r, dict) and "wall_time_s" in r]
        except (OSError, ValueError, KeyError, TypeError):
            return []

    def pending(self) -> List[Trial]:
        return [t for t in self.scenario.trials if t.index not in self.results]

    def _rewrite_jsonl(self):
        with atomic_write(os.path.join(self.out_dir, TRIALS_JSONL)) as f:
            for i in sorted(self.results):
                f.write(json.dumps(json_safe(self.results[i])) + "\n")

    def record(self, result: dict, write_outputs: bool = True):
        """Keep one finished trial (appended to trials.jsonl at once and synced; a line cut by a
        kill is skipped when the folder is reopened), then rewrite outputs."""
        self.results[result["index"]] = result
        with open(os.path.join(self.out_dir, TRIALS_JSONL), "a") as f:
            f.write(json.dumps(json_safe(result)) + "\n")
            f.flush()
            os.fsync(f.fileno())
        if write_outputs:
            self.write_outputs()

    def ordered(self) -> List[dict]:
        return [self.results[i] for i in sorted(self.results)]

    def write_outputs(self, run_info: Optional[dict] = None) -> dict:
        """Rewrite results.json, summary.md and the heat map from the trials finished so far."""
        if run_info is not None:
            self.run_info = dict(run_info)
        results = self.ordered()
        summary = summarize(results)
        summary["mean_time_to_lift"] = mean_time_to_lift(results)
        for g, gs in summary.get("by_group", {}).items():
            gs["mean_time_to_lift"] = mean_time_to_lift(r for r in results if r["group"] == g)
        if self.scenario.sweep_points:
            summary["envelope"] = envelope_lines(self.scenario.sweep_points, results)
        summary.update(self.run_info)
        doc = {"scenario": self.scenario.name, "description": self.scenario.description,
               "seed": self.scenario.seed, "n_planned": len(self.scenario.trials),
               "complete": len(results) == len(self.scenario.trials),
               "trials": results, "summary": summary}
        write_json(os.path.join(self.out_dir, RESULTS_FILE), json_safe(doc), indent=1)
        if results:
            write_text(os.path.join(self.out_dir, SUMMARY_MD),
                       summary_markdown(self.scenario.name, summary, self.run_info))
            write_heatmap(summary, os.path.join(self.out_dir, HEATMAP_PNG),
                          "%s: success by position (%d trials)" % (self.scenario.name,
                                                                    len(results)))
            if summary.get("envelope"):
                write_envelope_figure(summary["envelope"], os.path.join(self.out_dir, ENVELOPE_PNG),
                                      "%s: success against the calibration error (%d trials)"
                                      % (self.scenario.name, len(results)))
        return doc

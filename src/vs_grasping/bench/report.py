"""Benchmark reporting: the Markdown summary (the reference's Tables 6.1 / 6.2 with 95% Wilson
intervals, success by table height, clutter (disturbed distractors, which object was grasped),
failure codes and the failure list (code, object, yaw, table, message: the README's failure
table), errors and times) and the heat map of success on the table grid, both from a
`scoring.summarize` summary; for a scenario with sweeps, the envelope (`envelope_lines`: success
with 95% Wilson intervals against each sweep's magnitude, per mode) as a table and a figure."""
import math
import statistics
from typing import Dict, List

from vs_grasping.atomic_file import atomic_write
from vs_grasping.bench.scoring import position_key, wilson_interval
from vs_grasping.sim.objects import OBJECTS


def _pct(rate):
    return "n/a" if rate is None else "%.1f%%" % (100 * rate)


def _cell(entry):
    if not entry or not entry["n"]:
        return "-"
    return "%s (%d/%d) [%.0f-%.0f%%]" % (_pct(entry["success_rate"]), entry["successes"],
                                         entry["n"], 100 * entry["ci95_low"],
                                         100 * entry["ci95_high"])


def position_table_md(summary: dict) -> str:
    """Markdown table like the reference's Table 6.1: rows y (far first), columns x (m)."""
    bp = summary["by_position"]
    xs = sorted({v["x"] for v in bp.values()})
    ys = sorted({v["y"] for v in bp.values()}, reverse=True)
    lines = ["| y (m) \\ x (m) | " + " | ".join("%.3f" % x for x in xs) + " |",
             "|---|" + "---|" * len(xs)]
    for y in ys:
        lines.append("| %.3f | " % y + " | ".join(_cell(bp.get(position_key((x, y))))
                                                  for x in xs) + " |")
    return "\n".join(lines)


def object_table_md(summary: dict) -> str:
    """Markdown table like the reference's Table 6.2: one column per object."""
    bo = summary["by_object"]
    order = [o for o in OBJECTS if o in bo] + [o for o in bo if o not in OBJECTS]
    return "\n".join(["| " + " | ".join(order) + " |", "|" + "---|" * len(order),
                      "| " + " | ".join(_cell(bo[o]) for o in order) + " |"])


def table_height_md(summary: dict) -> str:
    """Markdown table: success by table height (m)."""
    bt = summary.get("by_table_height", {})
    return "\n".join(["| table height (m) | success | disturbed distractors |", "|---|---|---|"]
                     + ["| %.3f | %s | %d |" % (v["table_height"], _cell(v),
                                                v.get("n_distractor_disturbed", 0))
                        for _, v in sorted(bt.items())])


def _md_text(text):
    return str(text).replace("|", "\\|").replace("\n", " ")


def failure_table_md(summary: dict, limit: int = 200) -> str:
    """Markdown table of the failed trials: #, code, object, yaw (deg), table (height, width x
    depth, m), grasped, disturbed distractors, message (the first `limit` rows)."""
    rows = summary.get("failures", [])
    lines = ["| # | code | object | yaw (deg) | table (m) | grasped | disturbed | message |",
             "|---|---|---|---|---|---|---|---|"]
    for f in rows[:limit]:
        size = f.get("table_size") or [float("nan")] * 2
        lines.append("| %d | %s | %s | %.0f | %.2f, %.2f x %.2f | %s | %s | %s |" % (
            f["index"], f["code_name"], f["object"], math.degrees(f["yaw"]),
            f.get("table_height") or float("nan"), size[0], size[1], f.get("grasped", ""),
            ", ".join(f.get("disturbed_distractors", [])) or "-", _md_text(f["message"])))
    if len(rows) > limit:
        lines.append("| ... | %d more in results.json | | | | | | |" % (len(rows) - limit))
    return "\n".join(lines)


def _fmt(v, scale=1.0, unit=""):
    return "n/a" if v is None else "%.1f%s" % (v * scale, unit)


def _summary_md_block(s: dict, heading: str, with_failures: bool = True) -> List[str]:
    lines = [heading, "",
             "Success (object raised > success_lift): **%s** (%d/%d), 95%% Wilson interval "
             "[%.1f%%, %.1f%%]; ERL 3 cm criterion: %s." % (
                 _pct(s["success_rate"]), s["n_success"], s["n_trials"],
                 100 * s["success_rate_ci95"][0], 100 * s["success_rate_ci95"][1],
                 _pct(s["success_rate_3cm"])), "",
             "Benchmark success counts a trial with a disturbed distractor (moved > 3 cm, tipped "
             "> 30 deg or lifted) as a failure; target lifted whatever the distractors (raw): "
             "%s (%d/%d) [%.1f%%, %.1f%%]. Trials with distractors: %d; a distractor disturbed "
             "in %d. Grasped (lifted): the target %d, a distractor %d, nothing %d." % (
                 _pct(s.get("success_rate_raw")), s.get("n_success_raw", 0), s["n_trials"],
                 100 * s.get("success_rate_raw_ci95", [0, 1])[0],
                 100 * s.get("success_rate_raw_ci95", [0, 1])[1],
                 s.get("n_with_distractors", 0), s.get("n_distractor_disturbed", 0),
                 s.get("grasped", {}).get("target", 0), s.get("grasped", {}).get("distractor", 0),
                 s.get("grasped", {}).get("none", 0)), "",
             "By table height:", "", table_height_md(s), "",
             "By table position (cf. reference Table 6.1; success, count, 95% interval):", "",
             position_table_md(s), "",
             "By object (cf. reference Table 6.2):", "", object_table_md(s), "",
             "| metric | value |", "|---|---|",
             "| median final error (camera, mm) | %s |" % _fmt(s["median_final_error_m"], 1e3),
             "| mean final error (camera, mm) | %s |" % _fmt(s["mean_final_error_m"], 1e3),
             "| mean servo time (sim, s) | %s |" % _fmt(s["mean_servo_time_s"]),
             "| mean episode time (sim, s) | %s |" % _fmt(s["mean_episode_time_s"]),
             "| mean time to lift (sim, s; trials that lifted) | %s |"
             % _fmt(s.get("mean_time_to_lift")),
             "| mean lift height (mm) | %s |" % _fmt(s["mean_lift_height_m"], 1e3),
             "| median closest hand point - object centre (ground truth, mm) | %s |"
             % _fmt(s["median_min_hand_object_distance_m"], 1e3),
             "| reported success but not lifted, or the reverse | %d |"
             % s["reported_vs_scored_disagreements"],
             "| aborted by the benchmark (stack died, timeout) | %d |"
             % s["aborted_by_benchmark"], ""]
    if s["failure_codes"]:
        lines += ["Failures by code:", "", "| code | count |", "|---|---|"]
        lines += ["| %s | %d |" % kv for kv in sorted(s["failure_codes"].items(),
                                                       key=lambda kv: -kv[1])]
        lines.append("")
    if s.get("failures") and with_failures:
        lines += ["Failed trials:", "", failure_table_md(s), ""]
    return lines


def summary_markdown(scenario_name: str, summary: dict, run: dict) -> str:
    """The Markdown summary: overall tables, then one block per group when there are several."""
    lines = ["# Benchmark `%s`" % scenario_name, "",
             "%d trials; wall time %.0f s with %s worker(s); sim time in trials %.0f s; "
             "real-time factor %.2f (sim s per wall s, all workers together)." % (
                 summary["n_trials"], run.get("wall_time_s", 0.0), run.get("workers", "?"),
                 summary["trial_sim_time_s"], run.get("real_time_factor") or 0.0), ""]
    lines += _summary_md_block(summary, "## All trials")
    if summary.get("envelope"):
        lines += ["## Envelope", "",
                  "Success (95%% Wilson interval) against each sweep's error magnitude, per mode "
                  "(servo = visual servoing, open_loop = the baseline); figure: %s. A point "
                  "marked * is another sweep's group with the same stack (the shared 0)."
                  % ENVELOPE_PNG, "", envelope_md(summary["envelope"]), ""]
    groups = summary.get("by_group", {})
    if len(groups) > MAX_GROUP_BLOCKS or summary.get("envelope"):   # a campaign: a row each
        lines += ["## Groups", "", group_table_md(groups), ""]
    else:
        for g, gs in groups.items():
            lines += _summary_md_block(gs, "## Group `%s`" % g, with_failures=False)
    return "\n".join(lines) + "\n"


MAX_GROUP_BLOCKS = 8          # more groups than this: a table row each instead of a block
ENVELOPE_PNG = "envelope.png"


def group_table_md(by_group: Dict[str, dict]) -> str:
    """One row per group: trials, success with its interval, failure codes, median final error
    and mean time to lift."""
    lines = ["| group | success | failures | median final error (mm) | mean time to lift (s) |",
             "|---|---|---|---|---|"]
    for g, s in by_group.items():
        entry = {"n": s["n_trials"], "successes": s["n_success"],
                 "success_rate": s["success_rate"], "ci95_low": s["success_rate_ci95"][0],
                 "ci95_high": s["success_rate_ci95"][1]}
        codes = ", ".join("%s %d" % kv for kv in sorted(s["failure_codes"].items(),
                                                        key=lambda kv: -kv[1])) or "-"
        lines.append("| %s | %s | %s | %s | %s |" % (
            _md_text(g), _cell(entry), codes, _fmt(s["median_final_error_m"], 1e3),
            _fmt(s.get("mean_time_to_lift"))))
    return "\n".join(lines)


def mean_time_to_lift(results) -> float:
    """Mean time_to_lift (s sim) over the records that have one; None when none has."""
    v = [r["time_to_lift"] for r in results if r.get("time_to_lift") is not None]
    return statistics.fmean(v) if v else None


def envelope_lines(sweep_points, results) -> List[dict]:
    """The envelope from `Scenario.sweep_points` (group -> scenario.SweepPoint) and the trial
    records: one line per (sweep, mode), in scenario order: {sweep, parameter, direction, unit,
    mode, visual_feedback, points: [{magnitude (m or rad), value (in unit), group, shared, n,
    successes, success_rate, ci95_low, ci95_high}] by magnitude}. A sweep without magnitude 0
    takes, as its 0, a sweep group whose stack is the one it would have at 0 (`shared`: true).
    Trials the harness aborted (stack died, timeout: no grasp was measured) are not counted,
    only reported (`aborted`); points with nothing else are left out, and lines with no point
    of their own."""
    by_group = {}
    for r in results:
        by_group.setdefault(r["group"], []).append(r)
    lines = {}
    for group, p in sweep_points.items():
        line = lines.setdefault((p.sweep, p.visual_feedback), {
            "sweep": p.sweep, "parameter": p.parameter, "direction": p.direction,
            "unit": p.unit, "mode": p.mode, "visual_feedback": p.visual_feedback,
            "points": [], "_zero": p.zero_stack, "_scale": p.scale})
        line["points"].append(_envelope_point(group, p.magnitude, p.scale,
                                              by_group.get(group, []), False))
    for line in lines.values():
        if not any(pt["magnitude"] == 0.0 for pt in line["points"]):
            for group, q in sweep_points.items():
                if q.stack == line["_zero"] and by_group.get(group):
                    line["points"].append(_envelope_point(group, 0.0, line["_scale"],
                                                          by_group[group], True))
                    break
        line["points"] = sorted((pt for pt in line["points"] if pt["n"]),
                                key=lambda pt: pt["magnitude"])
        del line["_zero"], line["_scale"]
    return [line for line in lines.values()
            if any(not pt["shared"] for pt in line["points"])]


def _envelope_point(group, magnitude, scale, results, shared):
    measured = [r for r in results if not r["aborted_by_benchmark"]]
    n, k = len(measured), sum(1 for r in measured if r["success"])
    lo, hi = wilson_interval(k, n)
    return {"magnitude": magnitude, "value": round(magnitude * scale, 3), "group": group,
            "shared": shared, "n": n, "successes": k, "success_rate": k / n if n else None,
            "ci95_low": lo, "ci95_high": hi, "aborted": len(results) - n,
            "mean_time_to_lift": mean_time_to_lift(measured)}


def envelope_md(lines: List[dict]) -> str:
    """Markdown: one row per envelope line, one cell per magnitude."""
    out = []
    for unit in dict.fromkeys(line["unit"] for line in lines):
        these = [line for line in lines if line["unit"] == unit]
        values = sorted({pt["value"] for line in these for pt in line["points"]})
        out += ["| sweep (%s) | mode | " % unit + " | ".join("%g %s" % (v, unit) for v in values)
                + " |", "|---|---|" + "---|" * len(values)]
        for line in these:
            cells = {pt["value"]: _cell(pt) + ("*" if pt["shared"] else "")
                     for pt in line["points"]}
            out.append("| %s (%s %s) | %s | " % (line["sweep"], line["parameter"],
                                                line["direction"], line["mode"])
                       + " | ".join(cells.get(v, "-") for v in values) + " |")
        out.append("")
    return "\n".join(out).rstrip("\n")


def write_envelope_figure(lines: List[dict], path: str, title: str = "") -> str:
    """PNG: success rate with 95% Wilson intervals against the error, one line per sweep and
    mode (solid: visual servoing, dashed: open loop; one colour per sweep), one panel per unit
    (cm of translation, deg of rotation); returns `path`."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    units = list(dict.fromkeys(line["unit"] for line in lines))
    sweeps = list(dict.fromkeys(line["sweep"] for line in lines))
    colours = plt.get_cmap("tab10")
    fig, axes = plt.subplots(1, len(units), figsize=(6.4 * len(units), 4.8), squeeze=False)
    for ax, unit in zip(axes[0], units):
        for line in (ln for ln in lines if ln["unit"] == unit):
            pts = line["points"]
            x = [pt["value"] for pt in pts]
            y = [pt["success_rate"] for pt in pts]
            err = [[pt["success_rate"] - pt["ci95_low"] for pt in pts],
                   [pt["ci95_high"] - pt["success_rate"] for pt in pts]]
            servo = line["visual_feedback"]
            offset = 0.006 * (max(x) - min(x) or 1.0) * (1 if servo else -1)   # bars apart
            ax.errorbar([v + offset for v in x], y, yerr=err, capsize=3,
                        color=colours(sweeps.index(line["sweep"]) % 10),
                        linestyle="-" if servo else "--", marker="o" if servo else "s",
                        label="%s, %s" % (line["sweep"], "visual servoing" if servo
                                          else "open loop"))
        ax.set_xlabel("error magnitude (%s)" % unit)
        ax.set_ylabel("success rate (95% Wilson interval)")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="lower left")
    fig.suptitle(title or "calibration-tolerance envelope")
    fig.tight_layout()
    with atomic_write(path, "wb") as f:
        fig.savefig(f, dpi=100, format="png")
    plt.close(fig)
    return path


def write_heatmap(summary: dict, path: str, title: str = "") -> str:
    """PNG heat map of the success rate on the table grid (x to the robot's left, far row on
    top), each cell annotated with successes/n; returns `path`."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    bp = summary["by_position"]
    xs = sorted({v["x"] for v in bp.values()})
    ys = sorted({v["y"] for v in bp.values()}, reverse=True)
    grid = np.full((max(1, len(ys)), max(1, len(xs))), np.nan)
    fig, ax = plt.subplots(figsize=(1.6 * len(xs) + 2.0, 1.4 * len(ys) + 1.4))
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            e = bp.get(position_key((x, y)))
            if e and e["n"]:
                grid[i, j] = e["success_rate"]
                ax.text(j, i, "%d/%d\n%.0f%%" % (e["successes"], e["n"], 100 * e["success_rate"]),
                        ha="center", va="center", fontsize=11)
    im = ax.imshow(grid, cmap="RdYlGn", vmin=0.0, vmax=1.0)
    ax.set_xticks(range(len(xs)), ["%.3f" % x for x in xs])
    ax.set_yticks(range(len(ys)), ["%.3f" % y for y in ys])
    ax.set_xlabel("x (m, table grid frame, robot's left)")
    ax.set_ylabel("y (m, away from the robot)")
    ax.set_title(title or "grasp success by position")
    fig.colorbar(im, ax=ax, label="success rate")
    fig.tight_layout()
    with atomic_write(path, "wb") as f:          # whole or not at all
        fig.savefig(f, dpi=100, format="png")
    plt.close(fig)
    return path

"""The demo's result tables as Markdown, and the lines the commands print, from the plain data the
evaluation writes (``metrics.json``, ``eval/table.json``, ``generalisation/final_s_metric.json``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np


def interpretability_line(i: Mapping[str, Any]) -> str:
    """One line of the interpretability measures of an evaluation (its ``metrics.json`` ``interpretability``)."""
    cov = i["coverage"]
    d = i["distinguishability"]
    return (
        f"interpretability: coverage {cov['0.1']:.3f} (eps 0.1) / {cov['0.5']:.3f} (eps 0.5) of "
        f"{i['steps']} visited inputs; {i['rules_used']} rules used (>= 1% of decisions); steering swings "
        f"across +-0.1 rad/s on {i['swing_rate_mean']:.1%} of steps (worst run {i['swing_rate_max']:.1%}), "
        f"mean |change| {i['mean_abs_change_mean']:.3f} rad/s per step (worst {i['mean_abs_change_max']:.3f}); "
        f"distinguishability (max Jaccard) {d['max']:.2f}"
    )


def evaluation_markdown(evaluations: Sequence[Mapping[str, Any]]) -> str:
    """The evaluation table as Markdown (survival of the held-out starts in brackets; notes say which
    controllers were seeded from another one and which share identical rule bases)."""
    lines = [
        "| controller | world | survived (held out) | followed | collisions | lost wall | mean steps "
        "| wall distance (m) | along wall (m) | contour coverage | laps | coverage 0.1 / 0.5 | rules owning "
        "| swings (max) | mean abs change (max, rad/s) | notes |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for m in evaluations:
        mean = m["mean"]
        i = m.get("interpretability") or {}
        cov = i.get("coverage", {})
        held = m.get("held_out_starts", 0)
        held_text = f" ({m.get('survived_held_out', 0)}/{held})" if held else ""
        notes = []
        if m["world"] in (m.get("trained_in") or []):
            notes.append("a training world (held-out starts in brackets)")
        if m.get("initialised_from"):
            notes.append(f"seeded from {m['initialised_from']}")
        if m.get("identical_rules_to"):
            notes.append("identical rule base to " + ", ".join(m["identical_rules_to"]))
        lines.append(
            f"| {m.get('label', m['inputs'])} | {m['world']} | {m['survived']}/{m['starts']}{held_text} | "
            f"{m.get('followed', '-')}/{m['starts']} | "
            f"{m['collisions']} | {m['lost_wall']} | {mean['steps']:.0f} | {mean['wall_distance_mean']:.2f} +- "
            f"{mean['wall_distance_std']:.2f} | {mean['distance_along_wall']:.1f} | "
            f"{mean.get('contour_coverage', float('nan')):.2f} | {mean['laps']:+.2f} | "
            f"{cov.get('0.1', float('nan')):.2f} / {cov.get('0.5', float('nan')):.2f} | {i.get('rules_owning', '-')} | "
            f"{i.get('swing_rate_max', float('nan')):.1%} | {i.get('mean_abs_change_max', float('nan')):.3f} | "
            f"{'; '.join(notes) or '-'} |"
        )
    return "\n".join(lines) + "\n"


def on_policy_markdown(evaluations: Sequence[Mapping[str, Any]]) -> str:
    """The CNN on the frames its own controller produced, per world and sector, beside its test split and,
    after data aggregation, beside the CNN before it measured on the same frames (every 4th step)."""
    lines = [
        "| controller | world | steps | in/out agreement S1..S4 | disagreements at a far wall (2-3 m) S1..S4 | "
        "steps at a sector edge (2 degrees); disagreements there S1..S4 | agreement off the edges S1..S4 | "
        "in-range MAE S1..S4 (m) | what the rules read: MAE S1..S4 (m) | test split: agreement; MAE (m) | "
        "before aggregation, same frames: agreement; MAE (m) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]

    def nums(values: list[float | None], fmt: str) -> str:
        return " / ".join("-" if v is None else format(v, fmt) for v in values)

    def edge(p: Mapping[str, Any]) -> str:
        if "edge_share" not in p:  # evaluations made before the sector-edge figures existed
            return "-"
        return f"{nums(p['edge_share'], '.2f')}; {nums(p['edge_disagreements'], '.2f')}"

    def pair(acc: dict[str, Any] | None) -> str:
        return f"{nums(acc['agreement'], '.3f')}; {nums(acc['in_range_mae'], '.3f')}" if acc else "-"

    for m in evaluations:
        p = m.get("on_policy")
        if not p:
            continue
        replay = m.get("on_policy_replay") or {}
        before = replay.get("before_aggregation")
        versus = f"{pair(before)} (after: {pair(replay.get('recorded'))})" if before else "-"
        lines.append(
            f"| {m.get('label', m['inputs'])} | {m['world']} | {p['steps']} | {nums(p['agreement'], '.3f')} | "
            f"{nums(p.get('far_disagreements', [None] * 4), '.2f')} | {edge(p)} | "
            f"{nums(p.get('agreement_off_edge', [None] * 4), '.3f')} | {nums(p['in_range_mae'], '.3f')} | "
            f"{nums(p.get('saturated_mae', [None] * 4), '.3f')} | {pair(m.get('offline'))} | {versus} |"
        )
    return "\n".join(lines) + "\n"


def generalisation_markdown(finals: dict[str, list[float]], world: str) -> str:
    """Final s-metric of the Fig. 5 runs per controller: mean, standard deviation, min and max over seeds."""
    lines = [
        f"| controller (trained on in '{world}') | seeds | final s-metric mean | sd | min | max |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for label, v in finals.items():
        a = np.asarray(v, dtype=float)
        lines.append(
            f"| {label} | {len(a)} | {a.mean():.4f} | {a.std(ddof=1) if len(a) > 1 else 0.0:.4f} | "
            f"{a.min():.4f} | {a.max():.4f} |"
        )
    return "\n".join(lines) + "\n"


def _pct(s: Mapping[str, float]) -> str:
    return f"{s['mean']:.0%} +- {s['std']:.0%}"


def _generated_lines(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The seeds table's rows of the generated evaluation worlds, one per controller."""
    if not rows:
        return []
    lines = [
        "",
        f"In {rows[0]['worlds']} generated worlds no training saw (two starts each; block coverage: the share of "
        "the perimeter of the block a run started beside that it passed within 1.2 m of):",
        "",
        "| controller | survived | worst seed | survived and followed the wall | following share of survivors "
        "| block coverage | worst world |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        w = r["worst_world"]
        lines.append(
            f"| {r['controller']} | {_pct(r['survived'])} | {r['survived']['min']:.0%} (seed {r['worst_seed']}) | "
            f"{_pct(r['followed'])} | {r['following_share']['mean']:.0%} | {r['block_coverage']['mean']:.2f} | "
            f"{w['world']} (seed {w['seed']}): {w['survived']}/{w['starts']} |"
        )
    return lines


def seeds_markdown(summary: Mapping[str, Any]) -> str:
    """The seeds table (:func:`xfuzzy.pipeline.seeds_summary`) as Markdown: one row per controller and world,
    then the rule figures per controller and the time per seed."""
    seeds = ", ".join(map(str, summary["seeds"]))
    lines = [
        f"Seeds {seeds} of the {' + '.join(summary['presets'])} preset (mean +- standard deviation over the seeds; "
        "all starts: the world file's and the held-out ones):",
        "",
        "| controller | world | survived | worst seed | survived and followed the wall | contour coverage "
        "| wall distance (m) | swings, worst run | mean abs change, worst run (rad/s) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in summary["rows"]:
        lines.append(
            f"| {r['controller']} | {r['world']} | {_pct(r['survived'])} | {r['survived']['min']:.0%} "
            f"(seed {r['worst_seed']}) | {_pct(r['followed'])} | {r['contour_coverage']['mean']:.2f} | "
            f"{r['wall_distance']['mean']:.2f} | {r['swing_rate_worst_run']:.1%} | "
            f"{r['mean_abs_change_worst_run']:.3f} |"
        )
    lines += [
        "",
        f"Rules, pooled over each seed's evaluation steps in the training worlds (rules owning: the strongest on at "
        f"least {summary['owning_share']:.0%} of the steps):",
        "",
        "| controller | rules owning (fewest) | strongest rule fires >= 0.5 (lowest) "
        "| strongest rule fires >= 0.1 (lowest) | distinguishability (max) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for label, r in summary["rules"].items():
        c01 = r.get("strongest_fires_0.1")
        lines.append(
            f"| {label} | {r['rules_owning']['mean']:.1f} ({r['rules_owning']['min']:.0f}) | "
            f"{r['strongest_fires_0.5']['mean']:.0%} ({r['strongest_fires_0.5']['min']:.0%}) | "
            + (f"{c01['mean']:.0%} ({c01['min']:.0%})" if c01 else "n/a")
            + f" | {r['distinguishability']['mean']:.2f} ({r['distinguishability']['max']:.2f}) |"
        )
    lines += _generated_lines(summary.get("generated") or [])
    times = [t for t in summary["total_s"] if t is not None]
    if times:
        lines += ["", f"`xfuzzy demo` time per seed: {np.mean(times):.0f} s on average, at most {max(times):.0f} s."]
    return "\n".join(lines) + "\n"

"""The report's evaluation section: every controller in every world, from the evaluation summaries.

An evaluation summary is the ``metrics.json`` dict ``xfuzzy evaluate`` writes (``eval/table.json``
holds a list of them): label, inputs, world, starts, survived, collisions, lost_wall, mean (steps,
wall distance, distance along the wall, laps), f_normalised_mean, interpretability, on_policy,
offline, held_out_starts, initialised_from, identical_rules_to.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from reports.sections import extrapolation_warning

HEADER = [
    "controller",
    "world",
    "survived",
    "collisions",
    "lost wall",
    "mean steps",
    "wall dist. (m)",
    "along wall (m)",
    "laps",
    "f1n / f2n / f3n",
    "coverage 0.1 / 0.5",
    "rules used",
    "swings (worst run)",
    "mean abs change (worst, rad/s)",
    "notes",
]
CNN_HEADER = [
    "controller",
    "world",
    "steps",
    "agreement S1..S4",
    "disagreements at a far wall S1..S4",
    "steps at a sector edge; disagreements there S1..S4",
    "agreement off the edges S1..S4",
    "in-range MAE S1..S4 (m)",
    "what the rules read: MAE S1..S4 (m)",
    "test split: agreement; MAE",
]
NOTE = (
    "Each controller is driven from every start pose of each world for up to {max_steps} steps; the held-out "
    "starts are random poses beside the walls drawn from a seed that neither training nor the selection of the "
    "controller used. Wall distance: clearance of the robot centre to the nearest wall. Coverage: share of visited "
    "inputs where the strongest rule's raw firing reaches 0.1 / 0.5."
)
CNN_NOTE = (
    "The CNN measured on the frames its own controller produced (the distribution that decides), "
    "beside its offline test split: in/out-of-range agreement with the lidar and in-range MAE per sector "
    "(the CNN's call is eq. 9's: in range unless it gave the sentinel, as on the test split). "
    "A far wall is one the lidar reads within 1 m of its range; what the rules read is min(reading, range), "
    "the input of the default saturate mode, so a wall at 2.6 m called out of range costs 0.4 m there. "
    "A step is at a sector edge when the lidar's own call changes as the sector's edges move 2 degrees in or out "
    "(about one camera pixel): the in/out question there turns on one pixel of the image."
)


def _notes(m: Mapping[str, Any]) -> str:
    notes = []
    if m.get("initialised_from"):
        notes.append(f"trained from the rules of {m['initialised_from']}, not from scratch")
    if m.get("identical_rules_to"):
        notes.append("identical rule base to " + ", ".join(m["identical_rules_to"]))
    return "; ".join(notes) or "-"


def evaluation_row(m: Mapping[str, Any]) -> list[str]:
    """One controller in one world, formatted for the table."""
    mean = m["mean"]
    i = m.get("interpretability") or {}
    cov = i.get("coverage", {})
    held = m.get("held_out_starts", 0)
    return [
        m.get("label", m["inputs"]),
        m["world"],
        f"{m['survived']}/{m['starts']}" + (f" ({m.get('survived_held_out', 0)}/{held} held out)" if held else ""),
        str(m["collisions"]),
        str(m["lost_wall"]),
        f"{mean['steps']:.0f}",
        f"{mean['wall_distance_mean']:.2f} +- {mean['wall_distance_std']:.2f}",
        f"{mean['distance_along_wall']:.1f}",
        f"{mean['laps']:+.2f}",
        " / ".join(f"{v:.3f}" for v in m["f_normalised_mean"]),
        f"{cov['0.1']:.2f} / {cov['0.5']:.2f}" if cov else "-",
        str(i.get("rules_used", "-")),
        f"{i['swing_rate_max']:.1%}" if i else "-",
        f"{i['mean_abs_change_max']:.3f}" if i else "-",
        _notes(m),
    ]


def _nums(values: Sequence[Any], d: int = 3) -> str:
    return " / ".join("-" if v is None else f"{v:.{d}f}" for v in values)


def _edge(p: Mapping[str, Any]) -> str:
    """Share of steps at a sector edge and share of the disagreements there, per sector ("-" before they existed)."""
    if "edge_share" not in p:
        return "-"
    return _nums(p["edge_share"], 2) + "; " + _nums(p["edge_disagreements"], 2)


def cnn_row(m: Mapping[str, Any]) -> list[str] | None:
    """The CNN's on-policy accuracy beside its test split, for a hybrid's evaluation (None otherwise)."""
    p = m.get("on_policy")
    if not p:
        return None
    off = m.get("offline") or {}
    return [
        m.get("label", m["inputs"]),
        m["world"],
        str(p["steps"]),
        _nums(p["agreement"]),
        _nums(p.get("far_disagreements", [None] * 4), 2),
        _edge(p),
        _nums(p.get("agreement_off_edge", [None] * 4)),
        _nums(p["in_range_mae"]),
        _nums(p.get("saturated_mae", [None] * 4)),
        (_nums(off["agreement"]) + "; " + _nums(off["in_range_mae"])) if off else "-",
    ]


GENERATED_HEADER = [
    "controller",
    "worlds",
    "survived",
    "followed the wall",
    "following share of survivors",
    "block coverage",
    "worst world",
]
GENERATED_NOTE = (
    "Generated worlds no stage of the run saw (xfuzzy.control.generated: seeds from 900000, the first two "
    "start poses of each). Block coverage: the share of the perimeter of the block a run started beside "
    "that it passed within 1.2 m of."
)


def generated_rows(generated: Mapping[str, Mapping[str, Any]]) -> list[list[str]]:
    """One row per controller of its evaluation in the generated worlds (``eval/generated.json``)."""
    rows = []
    for label, g in generated.items():
        w = g["worst_world"]
        share = g.get("following_share")
        rows.append(
            [
                label,
                str(g["worlds"]),
                f"{g['survived']}/{g['starts']}",
                f"{g['followed']}/{g['starts']}",
                "n/a" if share is None else f"{share:.0%}",
                f"{g['block_coverage']:.2f}",
                f"{w['world']}: {w['survived']}/{w['starts']} survived",
            ]
        )
    return rows


def generated_lines(label: str | None, generated: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """The summary's line on the explained controller in the generated worlds (none without its row)."""
    name = label or ""
    full = name.removesuffix(", simplified")
    g = generated.get(name) or generated.get(full)
    if not g:
        return []
    who = "it" if name in generated else "its full rule base"  # the demo drives the trained controllers there
    return [
        f"In {g['worlds']} generated worlds {who} never saw: survived {g['survived']} of {g['starts']} starts, "
        f"followed the wall on {g['followed']}; worst world {g['worst_world']['world']} "
        f"({g['worst_world']['survived']}/{g['worst_world']['starts']})."
    ]


def evaluation_section(
    evaluations: Sequence[Mapping[str, Any]],
    figures: Sequence[tuple[str | Path, str]],
    assets: dict[str, Any],
    generated: Mapping[str, Mapping[str, Any]] | None = None,
) -> dict[str, Any] | None:
    """The table of every evaluation summary, their warnings, the comparison figures (png, caption) and
    the rows of the generated worlds."""
    if not evaluations:
        return None
    low: dict[str, list[tuple[str, float]]] = {}  # controller -> (world, coverage 0.1) where it extrapolates
    for m in evaluations:
        cov = (m.get("interpretability") or {}).get("coverage", {})
        if cov and extrapolation_warning(cov["0.1"], "") is not None:
            low.setdefault(str(m.get("label", m["inputs"])), []).append((str(m["world"]), float(cov["0.1"])))
    warnings = []
    for label, worlds in low.items():  # one warning per controller, its worlds together
        worst = min(c for _, c in worlds)
        where = f"{label}: " + ", ".join(f"{1 - c:.0%} in {w}" for w, c in worlds)
        warnings.append(str(extrapolation_warning(worst, where)).replace(f"on {1 - worst:.0%} of steps", "on up to "
                        f"{1 - worst:.0%} of steps", 1))  # fmt: skip
    figs = []
    for k, (png, caption) in enumerate(figures):
        assets[f"eval{k}.png"] = png
        figs.append({"file": f"eval{k}.png", "caption": caption})
    return {
        "note": NOTE.format(max_steps=evaluations[0]["max_steps"]),
        "warnings": warnings,
        "cnn_note": CNN_NOTE,
        "cnn_header": CNN_HEADER,
        "cnn_rows": [row for row in (cnn_row(m) for m in evaluations) if row is not None],
        "header": HEADER,
        "rows": [evaluation_row(m) for m in evaluations],
        "generated_note": GENERATED_NOTE,
        "generated_header": GENERATED_HEADER,
        "generated_rows": generated_rows(generated or {}),
        "figures": figs,
    }

"""The controller's sections of the report, from explanation data: numbers, prose, captions, figures.

Each function takes plain data (dicts of numbers, strings, lists and numpy arrays, as
``xfuzzy.explain.report_data`` produces them; the world and its settings as the ``sim2d`` objects) and returns the
dict the template reads for one section; figures are written to ``tmp`` and registered in
``assets`` (file name in the report -> path or bytes). Nothing here computes an explanation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from reports.figures import (
    firing_figure,
    frame_png,
    membership_figure,
    s_metric_figure,
)
from sim2d.plots import frame_grid, trajectory_figure

#: Below this coverage (eps 0.1) the report warns that the controller is extrapolating.
COVERAGE_WARNING = 0.9


def sig(x: float, digits: int = 3) -> str:
    """A number with ``digits`` significant digits: small memberships and firings stay visible.

    >>> sig(0.66), sig(3.2e-7), sig(0.0), sig(1e-300)
    ('0.660', '3.20e-07', '0', '1.00e-300')
    """
    if x == 0:
        return "0"
    if abs(x) >= 0.01:
        return f"{x:.{digits}f}"
    return f"{x:.{digits - 1}e}"


def extrapolation_warning(coverage_01: float, where: str) -> str | None:
    """The report's warning when no rule fires above 0.1 on too many steps (None when coverage is fine)."""
    if coverage_01 >= COVERAGE_WARNING:
        return None
    return (
        f"The controller is extrapolating: no rule fires above 0.1 on {1 - coverage_01:.0%} of steps ({where}). "
        "There the normalised strengths still sum to 1, so the nearest rule decides although its labels do not "
        "describe the input."
    )


# ----------------------------------------------------------------------------------------------
# Rules
# ----------------------------------------------------------------------------------------------


def _rules_note(rules: Mapping[str, Any]) -> str:
    lo, hi = rules["universe"]
    cuts = " <= ".join(
        [
            f"{rules['short_name']} < {rules['short_from']:g}",
            "S < " + f"{rules['medium_from']:g}",
            "M < " + f"{rules['high_from']:g}",
        ]
    )
    universe = (
        f"Every input is clamped to its universe [{lo:g}, {hi:g}] m before the rules read it (an out-of-range "
        f"sector reads {hi:g} m); the labels cut that universe in thirds. "
        if rules["clamped"]
        else "Inputs are not clamped (out of range reads the sentinel); the labels are the paper's (Table II). "
    )
    return (
        universe + f"Each antecedent is LABEL(centre, width) with {cuts} <= H (metres), named by the "
        "interval that holds most of its membership function's mass; the consequent is the steering command "
        "(rad/s, positive turns left). Membership mu = exp(-((d - m) / s)^2)"
        + (", with the lab's shoulders." if rules["shoulders"] else " (no shoulders).")
    )


def ownership_block(own: Mapping[str, Any], where: str) -> dict[str, Any]:
    """The "who decides" table: rules ordered by their share of the decisions, where each decides in words.

    ``own``: :func:`xfuzzy.explain.ownership.rule_ownership`'s data; ``where``: what the decisions were.
    """
    rows = []
    for r in own["rules"]:
        if not r["decides"]:
            rows.append(
                [f"rule {r['rule']}", "0%", "never the strongest rule", "owns nothing", "-", f"{r['consequent']:+.2f}"]
            )
            continue
        mark = r["situation"] if r["owns"] else f"{r['situation']} (below {own['owning_share']:.0%}: owns no situation)"
        rows.append(
            [
                f"rule {r['rule']}",
                f"{r['share']:.1%}",
                r["where"],
                mark,
                sig(float(r["firing_median"])),
                f"{r['consequent']:+.2f}",
            ]
        )
    note = (
        f"Over {own['steps']} decisions ({where}): the rule with the largest firing strength is the one that "
        f"decided. {own['rules_owning']} rules each decide at least {own['owning_share']:.0%} of them; the "
        f"strongest rule fires at 0.5 or more on {own['strongest_fires_0.5']:.0%} of them. Where a rule decides "
        "is the median of the inputs on the decisions it owns; the situation is read off S1..S4."
    )
    header = ["rule", "share of decisions", "where it decides (median inputs)", "situation", "median firing there",
              "consequent (rad/s)"]  # fmt: skip
    return {"note": note, "header": header, "rows": rows}


def simplified_block(simplified: Mapping[str, Any]) -> dict[str, Any]:
    """The other rule base of a simplified pair (the full one where the page explains the simplified one,
    else the simplified one): its table and the closed-loop result of both.

    ``simplified``: ``rules`` (the other rule base's :func:`xfuzzy.explain.report_data.rules_data`), ``record``
    (:meth:`xfuzzy.control.simplify.ClosedLoopCheck.to_dict`), ``explained`` and ``other`` ("full" or
    "simplified").
    """
    record = simplified["record"]
    rows = [
        [w, f"{c['before']['survived']}/{c['before']['starts']}", f"{c['after']['survived']}/{c['after']['starts']}",
         f"{c['before']['followed']}", f"{c['after']['followed']}"]
        for w, c in record["closed_loop"].items()
    ]  # fmt: skip
    merged = "; ".join(
        f"{k}: rules " + " / ".join("+".join(map(str, g)) for g in v) for k, v in (record["merged_terms"] or {}).items()
    )
    note = (
        f"{record['rules_after']} of {record['rules_before']} rules kept (removed: "
        f"{', '.join(map(str, record['removed_rules'])) or 'none'}, never the strongest rule); merged terms: "
        f"{merged or 'none'}; consequents {'refitted' if record['refitted'] else 'kept'}. "
        + (
            "It drives as well as the full rule base (as many starts survived in every world)"
            if record["drives_as_well"]
            else "It does not drive as well as the full rule base (it loses starts)"
        )
        + f"; this page explains the {simplified['explained']} rule base, and shows the {simplified['other']} "
        "one here."
    )
    rules = simplified["rules"]
    return {
        "note": note,
        "title": f"The {simplified['other']} rule base",
        "explained": simplified["explained"],
        "header": list(rules["header"]),
        "rows": rules["rows"],
        "loop_header": ["world", "survived, full", "survived, simplified", "followed, full", "followed, simplified"],
        "loop_rows": rows,
    }


def rules_section(
    rules: Mapping[str, Any],
    assets: dict[str, Any],
    tmp: Path,
    ownership: dict[str, Any] | None = None,
    simplified: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Rule table (Table II form), rules as text, membership plots; the "who decides" table
    (:func:`ownership_block`) and the simplified rule base (:func:`simplified_block`) where given.

    ``rules``: header, rows, text (the table); x (G,), mu (n, R, G), input_names, rule_names, terms
    (R x n antecedent texts); bands (label, low, high); short_name, short_from, medium_from, high_from;
    universe (lo, hi), clamped, shoulders.
    """
    lo, hi = rules["universe"]
    names, terms = rules["rule_names"], rules["terms"]
    labels = [[f"{names[i]} {terms[i][j]}" for i in range(len(names))] for j in range(len(rules["input_names"]))]
    bands = [(name, max(a, lo - 1.0), min(b, hi)) for name, a, b in rules["bands"] if min(b, hi) > max(a, lo)]
    membership_figure(rules["x"], rules["mu"], list(rules["input_names"]), labels, tmp / "membership.png", bands)
    assets["membership.png"] = tmp / "membership.png"
    return {
        "note": _rules_note(rules),
        "header": list(rules["header"]),
        "rows": rules["rows"],
        "text": rules["text"],
        "figures": [{"file": "membership.png", "caption": "membership functions of every rule, per input"}],
        "ownership": ownership,
        "simplified": simplified,
    }


# ----------------------------------------------------------------------------------------------
# Firing strengths along one run
# ----------------------------------------------------------------------------------------------

NO_DECISION: dict[str, Any] = {
    "note": "Every run failed on its first step: no decision was recorded.",
    "warning": None,
    "measures": [],
    "usage": [],
    "figures": [],
}


def _firing_measures(firing: Mapping[str, Any]) -> list[tuple[str, str]]:
    run, cov = firing["run"], firing["run"]["coverage"]
    measures = [
        ("coverage (strongest raw firing >= 0.1 / >= 0.5), this run", f"{cov['0.1']:.1%} / {cov['0.5']:.1%}"),
        ("median raw firing of the strongest rule, this run", sig(float(firing["strongest_median"]))),
        ("rules used (strongest on >= 1% of decisions), this run", str(run["rules_used"])),
        ("steering swings across +-0.1 rad/s, this run", f"{run['swing_rate_mean']:.1%} of steps"),
        ("mean |change| of the steering, this run", f"{run['mean_abs_change_mean']:.3f} rad/s per step"),
        (
            "distinguishability (largest Jaccard similarity of two terms of one input)",
            f"{run['distinguishability_max']:.2f}",
        ),
    ]
    whole = firing["interpretability"]
    if whole is not None:
        c = whole["coverage"]
        measures.insert(
            1,
            (
                f"coverage over every start of the evaluation ({whole['steps']} steps)",
                f"{c['0.1']:.1%} / {c['0.5']:.1%}",
            ),
        )
    return measures


def firing_section(firing: Mapping[str, Any], assets: dict[str, Any], tmp: Path) -> dict[str, Any]:
    """Firing-strength traces (raw and normalised), rule usage, coverage and the eq. 3 check along one run.

    ``firing``: steps, rule_names, normalised (T, R), outputs (T,), log10_raw (T, R), levels; per rule
    dominant_share, mean_normalised, raw_median, raw_max (R,); strongest_median; check (max_abs_error,
    ok, tol); replay; run (this run's coverage, rules_used, swing_rate_mean, mean_abs_change_mean,
    distinguishability_max); interpretability (the whole evaluation's measures, or None).
    """
    log10_raw = firing["log10_raw"]
    firing_figure(
        firing["normalised"],
        firing["outputs"],
        tmp / "firing.png",
        list(firing["rule_names"]),
        log10_strongest=log10_raw.max(axis=1),
        levels=firing["levels"],
    )
    assets["firing.png"] = tmp / "firing.png"
    rows = [
        {
            "rule": firing["rule_names"][i],
            "dominant": f"{firing['dominant_share'][i]:.1%}",
            "mean": f"{firing['mean_normalised'][i]:.3f}",
            "raw_median": sig(float(firing["raw_median"][i])) if len(log10_raw) else "-",
            "raw_max": sig(float(firing["raw_max"][i])) if len(log10_raw) else "-",
        }
        for i in np.argsort(-np.asarray(firing["mean_normalised"]))
    ]
    check, cov, whole = firing["check"], firing["run"]["coverage"], firing["interpretability"]
    worst = min(cov["0.1"], whole["coverage"]["0.1"] if whole else 1.0)
    return {
        "note": f"{firing['steps']} control steps of the longest evaluation run. Raw firing strength Phi_i = "
        "prod_j mu_ij (eq. 4) says how well rule i describes the input; the normalised one Phi_i / sum_k Phi_k how "
        "much it weighs in the command (it sums to 1 even when no rule fits). The output equals the sum of "
        f"normalised firing strength x consequent at every step: largest difference {check['max_abs_error']:.2e} "
        f"({'passes' if check['ok'] else 'FAILS'} at {check['tol']:g}); the steering recorded in the run differs "
        f"from the recomputed one by at most {firing['replay']:.2e}.",
        "warning": extrapolation_warning(worst, "this run" if worst == cov["0.1"] else "the evaluation"),
        "measures": _firing_measures(firing),
        "usage": rows,
        "figures": [
            {
                "file": "firing.png",
                "caption": "normalised firing strength of each rule over time, the strongest rule's raw firing "
                "(log scale, with the 0.1 and 0.5 coverage levels), and the steering it produced",
            }
        ],
        "check_max_error": check["max_abs_error"],
        "coverage": cov,
    }


# ----------------------------------------------------------------------------------------------
# The decision timeline
# ----------------------------------------------------------------------------------------------


def _timeline_note(source: str, clamped: bool, universe: Sequence[float], overlays: bool) -> str:
    lo, hi = universe
    return (
        "Scrub through the longest evaluation run. For each step: what the camera saw"
        + (
            ", the pixels that changed the steering most when occluded (through CNN, eq. 9 and the rules)"
            if overlays
            else ""
        )
        + f", the distances as the rules read them ({source}"
        + (f", clamped to [{lo:g}, {hi:g}] m" if clamped else "")
        + ") beside the lidar's, how much the steering changes per metre of each input (d steer / d S), the "
        f"smallest change of one input that would flip the turn (none: no such change within "
        f"{lo:g}..{hi:g} m), every rule's memberships, raw firing strength (prod of the "
        "memberships, eq. 4) and normalised firing strength, and the steering."
    )


def _timeline_step(
    tl: Mapping[str, Any], k: int, frame: str, why: Mapping[str, Any] | None, band: Mapping[str, Any] | None
) -> dict[str, Any]:
    """One step of the slider's data, rounded for the page (``why``: the step's sentence and contributions;
    ``band``: the uncertainty's low, high and unsure arrays)."""
    return {
        "band": None if band is None else [round(float(band["low"][k]), 4), round(float(band["high"][k]), 4)],
        "unsure": None if band is None else bool(band["unsure"][k]),
        "why": None if why is None else str(why["sentence"]),
        "contribution": None if why is None else np.round(np.asarray(why["contributions"]), 4).tolist(),
        "t": int(tl["steps"][k]),
        "frame": frame,
        "overlay": None,
        "inputs": np.round(tl["inputs"][k], 4).tolist(),
        "lidar": np.round(tl["lidar"][k], 4).tolist(),
        "membership": [[float(f"{v:.3g}") for v in row] for row in tl["membership_degrees"][k]],
        "firing": np.round(tl["normalised_firing_strengths"][k], 5).tolist(),
        "raw": [float(f"{v:.3g}") for v in tl["firing_strengths"][k]],
        "steer": round(float(tl["steer"][k]), 5),
        "gradient": np.round(tl["sensitivity"][k], 4).tolist(),
        "flip": [None if not np.isfinite(v) else round(float(v), 3) for v in tl["flip_delta"][k]],
    }


def timeline_section(
    timeline: Mapping[str, Any],
    frames: np.ndarray,
    overlays: np.ndarray | None,
    source: str,
    clamped: bool,
    assets: dict[str, Any],
    why: Sequence[Mapping[str, Any]] | None = None,
    band: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The decision timeline: per step frame, saliency of the steering, distances, memberships, firing,
    each rule's part of the command and the decision in words.

    ``timeline``: the fields of ``xfuzzy.explain.timeline.RuleTimeline`` (arrays); ``frames`` (T, H, W, 3)
    uint8 and ``overlays`` (T, H, W) (or None) at the same steps; ``why``: per step ``sentence`` and
    ``contributions`` (R,) (``xfuzzy.explain.why``), or None; ``band``: a hybrid's ``low``, ``high``, ``unsure``
    (T,) and ``sentence`` (``xfuzzy.explain.uncertainty``), or None.
    """
    steps = []
    for k in range(len(frames)):
        name = f"timeline/frame{k:04d}.png"
        assets[name] = frame_png(frames[k])
        entry = _timeline_step(timeline, k, name, why[k] if why else None, band)
        if overlays is not None:
            oname = f"timeline/overlay{k:04d}.png"
            assets[oname] = frame_png(frames[k], overlays[k])
            entry["overlay"] = oname
        steps.append(entry)
    return {
        "note": _timeline_note(source, clamped, timeline["search_range"], overlays is not None),
        "source": source,
        "inputs": list(timeline["input_names"]),
        "rules": [{"name": f"R{i + 1}", "consequent": f"{a:+.2f}"} for i, a in enumerate(timeline["consequents"])],
        "steps": steps,
        "uncertainty": None if band is None else str(band["sentence"]),
    }


# ----------------------------------------------------------------------------------------------
# The world and its figures
# ----------------------------------------------------------------------------------------------


def world_figures(
    world: Any,
    label: str,
    trajectories: Mapping[str, np.ndarray],
    frames: np.ndarray,
    frame_steps: Sequence[int],
    run: int,
    assets: dict[str, Any],
    tmp: Path,
) -> list[dict[str, str]]:
    """The trajectory from every start (``trajectories``: start name -> poses (T+1, 3)) and a strip of the
    first 16 camera frames of run ``run`` taken at ``frame_steps``."""
    trajectory_figure(world, dict(trajectories), tmp / "trajectory.png", title=f"{label} in '{world.name}'")
    assets["world.png"] = tmp / "trajectory.png"
    strip = tmp / "frames.png"
    frame_grid(frames[:16], strip, [f"t={t}" for t in frame_steps[:16]], title=f"camera frames of run {run}")
    assets["frames.png"] = strip
    return [
        {"file": "world.png", "caption": f"{label} from every start pose"},
        {"file": "frames.png", "caption": f"what the camera saw along run {run} (the longest)"},
    ]


def history_figures(
    history: Mapping[str, Sequence[float]], budgets: Mapping[str, str], assets: dict[str, Any], tmp: Path
) -> list[dict[str, str]]:
    """s-metric curves; curves share a figure only when they share episode length, starts, normalisation
    and pressure (the same ``budgets`` text)."""
    groups: dict[str, dict[str, Sequence[float]]] = {}
    for name, curve in history.items():
        groups.setdefault(budgets.get(name, "budget not recorded"), {})[name] = curve
    figs = []
    for g, (budget, curves) in enumerate(groups.items()):
        fname = f"s_metric_{g}.png"
        s_metric_figure(curves, tmp / fname, "s-metric of the training archive per generation")
        assets[fname] = tmp / fname
        figs.append(
            {
                "file": fname,
                "caption": f"hypervolume of the normalised objectives per generation; {budget}"
                + (" (one budget: comparable)" if len(curves) > 1 else ""),
            }
        )
    return figs


def world_section(world: Any, sim: Any, figures: list[dict[str, str]], episode_steps: int) -> dict[str, Any]:
    """The world and the simulator's settings (``sim2d.World``, ``sim2d.SimConfig``; ``episode_steps``:
    the length of the episodes shown)."""
    c, lidar, failure = sim.camera, sim.lidar, sim.failure
    return {
        "name": world.name,
        "description": f"{len(world.obstacles)} obstacle(s), {len(world.start_poses)} start poses.",
        "settings": [
            (
                "camera",
                f"{c.width}x{c.height}, FOV {c.fov_deg:g} x {c.vfov_deg:.0f} deg, aimed {c.yaw_deg:g} deg left, "
                f"{c.mount_height:g} m up, supersample {c.supersample}",
            ),
            (
                "lidar",
                f"{lidar.n_beams} beams, sectors {lidar.sector_edges}, range "
                f"{lidar.max_range:g} m, out of range reads {lidar.sentinel:g}",
            ),
            (
                "failure",
                f"collision < {failure.collision_distance:g} m, lost wall: S1 > "
                f"{failure.lost_distance:g} m, episode {episode_steps} steps",
            ),
        ],
        "figures": figures,
    }

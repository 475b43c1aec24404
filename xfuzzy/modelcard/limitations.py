"""Measured limitations (where the failures happen: corner types) and the bundle's deviations from the paper."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Final

import numpy as np

from xfuzzy.modelcard.text import SECTORS, _meta, _num, md

#: A failure within this distance (m) of a wall corner is put down to that corner.
CORNER_RADIUS: Final = 1.5


def _corners(world: Any) -> list[tuple[np.ndarray, str, float, str]]:
    """Every wall corner: (position, "inner" or "outer", angle in degrees, the wall's name).

    An inner (concave) corner is one the robot drives into (the arena's own corners, the concave
    vertices of an obstacle); an outer (convex) corner is one it drives round.
    """
    out: list[tuple[np.ndarray, str, float, str]] = []
    for ob in world.obstacles:
        poly = np.asarray(ob.polygon, dtype=float)
        area = 0.5 * np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
        for i in range(len(poly)):
            a, b, c = poly[i - 1], poly[i], poly[(i + 1) % len(poly)]
            u, v = b - a, c - b
            cross = u[0] * v[1] - u[1] * v[0]
            convex = (cross > 0) == (area > 0)
            cos = float(np.dot(-u, v) / (np.linalg.norm(u) * np.linalg.norm(v) + 1e-12))
            interior = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
            out.append((b, "outer" if convex else "inner", interior if convex else 360.0 - interior, ob.name))
    if world.outer_walls:
        x0, y0, x1, y1 = world.bounds
        for p in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)):
            out.append((np.array(p, dtype=float), "inner", 90.0, "arena"))
    return out


def failure_place(world: Any, pose: Sequence[float]) -> str:
    """Where a run ended, in words: the nearest corner within :data:`CORNER_RADIUS`, else a straight wall."""
    xy = np.asarray(pose[:2], dtype=float)
    best = None
    for p, kind, angle, name in _corners(world):
        d = float(np.linalg.norm(p - xy))
        if d <= CORNER_RADIUS and (best is None or d < best[0]):
            best = (d, kind, angle, name)
    if best is None:
        return "straight wall"
    d, kind, angle, name = best
    return f"{kind} corner ({angle:.0f} deg, {md(name)}) {d:.2f} m away"


def _corner_kind(place: str) -> str:
    return place.split(" ", 1)[0] if place.endswith("away") else "straight wall"


def _world(name: Any) -> Any:
    try:
        from sim2d import load_world

        return load_world(str(name))
    except Exception:  # a world that is not shipped and not a readable file: no corner analysis
        return None


def _limitations(evals: list[dict[str, Any]], cnn: Any, test_only: Any) -> list[str]:
    lines = ["## Known limitations (measured)", "", *_failure_lines(evals)]
    lines += _rule_and_cnn_lines(evals, cnn, test_only)
    if not evals:
        lines.append("- No evaluation recorded yet, so no measured limitation; see Evaluation.")
    lines.append(
        "- Only simulated worlds (those under Training data), one robot model and one camera; a world with "
        "corner types the training worlds lack, or an appearance outside the training ranges, should be "
        "evaluated before use."
    )
    return [*lines, ""]


def _failure_lines(evals: list[dict[str, Any]]) -> list[str]:
    """One line per evaluation (survived every start, or where and why each failed), then where the
    failures cluster (the nearest wall corner's kind)."""
    lines: list[str] = []
    counts: dict[str, int] = {}
    worlds: dict[str, Any] = {}
    for e in evals:
        runs = e.get("runs", [])
        failed = [(k, r) for k, r in enumerate(runs) if not r.get("survived")]
        if not failed:
            lines.append(
                f"- {md(e.get('label', ''))} in {md(e.get('world', ''))}: survived all {_num(e.get('starts'), 'd')} "
                f"starts of {_num(e.get('max_steps'), 'd')} steps."
            )
            continue
        name = str(e.get("world", ""))
        if name not in worlds:
            worlds[name] = _world(name)
        places = []
        for k, r in failed:
            why = "collision" if r.get("collision") else ("lost the wall" if r.get("lost_wall") else "ended")
            where = failure_place(worlds[name], r["final_pose"]) if worlds[name] and r.get("final_pose") else None
            if where:
                counts[_corner_kind(where)] = counts.get(_corner_kind(where), 0) + 1
            places.append(
                f"start {k} ({md(r.get('start_kind', ''))}): {why} at step {_num(r.get('steps'), 'd')}"
                + (f" near {where}" if where else "")
            )
        lines.append(
            f"- {md(e.get('label', ''))} in {md(e.get('world', ''))}: failed {len(failed)}/{len(runs)} starts; "
            + "; ".join(places[:6])
            + ("; ..." if len(places) > 6 else "")
            + "."
        )
    if counts:
        lines.append(
            "- **Where the failures happen** (nearest wall corner within "
            f"{CORNER_RADIUS:g} m of the final pose): "
            + ", ".join(f"{k}: {v}" for k, v in sorted(counts.items()))
            + ". An inner corner is one the robot drives into (a wall ahead), an outer one it drives round."
        )
    return lines


def _rule_and_cnn_lines(evals: list[dict[str, Any]], cnn: Any, test_only: Any) -> list[str]:
    """Overlapping memberships, the CNN's on-policy disagreement with the lidar and its weakest sector."""
    lines: list[str] = []
    for e in evals:
        i = e.get("interpretability") or {}
        d = (i.get("distinguishability") or {}).get("max")
        if isinstance(d, float) and d > 0.8:
            lines.append(
                f"- Two memberships of one input overlap with Jaccard {d:.2f} (distinguishability): their labels "
                "read alike, so the rule table is less distinct than its labels suggest."
            )
            break
    for e in evals:
        p = e.get("on_policy") or {}
        low = [f"{s} {v:.3f}" for s, v in zip(SECTORS, p.get("agreement", []), strict=False) if v < 0.95]
        if low:
            lines.append(
                f"- The CNN's in/out-of-range call agrees with the lidar on under 95% of the steps in "
                f"{md(e.get('world', ''))}: {', '.join(low)}."
            )
    t = (cnn or {}).get("test") or test_only or {}
    acc = t.get("label_accuracy", {})
    if acc:
        worst = min(SECTORS, key=lambda s: acc.get(s, 1.0))
        lines.append(f"- The CNN's weakest sector on the test split is {worst} (accuracy {acc.get(worst, 1.0):.4f}).")
    return lines


def _deviations(model: Mapping[str, Any], training: Any, cnn: Any, camera: Any = None) -> list[str]:
    meta = _meta(model)
    lines = [
        "## Deviations from the paper",
        "",
        'The full list, with reasons, is `docs/method.md` ("Deviations from the paper, and why") in the xfuzzy '
        "source. For this bundle:",
        "",
    ]
    mode = meta.get("input_mode") or (training or {}).get("input_mode")
    if mode == "saturate":
        lines.append(
            "- Inputs saturate at the lidar range (3 m) instead of the paper's sentinel 10 reaching the rules."
        )
    elif mode == "sentinel":
        lines.append("- Inputs in the paper's form (the sentinel 10 reaches the rules).")
    pressure = meta.get("interpretability_pressure") or {}
    if pressure.get("enabled"):
        lines.append(
            "- Objectives scaled by an interpretability pressure (coverage target "
            f"{_num(pressure.get('coverage_target'), 'g')}, swing target {_num(pressure.get('swing_target'), 'g')}); "
            "not in the paper."
        )
    if training:
        pso = training.get("config", {}).get("pso", {})
        ro = training.get("config", {}).get("rollout", {})
        if (pso.get("n_particles"), pso.get("n_generations"), ro.get("max_steps")) != (50, 200, 2000):
            lines.append(
                f"- Budget {md(pso.get('n_particles'))} particles x {md(pso.get('n_generations'))} generations x "
                f"{md(ro.get('max_steps'))} steps (the paper: 50 x 200 x 2000)."
            )
        if (ro.get("objectives") or {}).get("guard"):
            lines.append("- f2 and f3 divide by max(|x|, 0.05) (guarded) instead of the exact eq. 11-12.")
    if meta.get("initialised_from"):
        lines.append(f"- Swarm seeded from {md(meta['initialised_from'])} (the paper trains the hybrid from scratch).")
    if cnn:
        s = cnn.get("settings", {})
        if s.get("lr") is not None and s.get("lr") != 1e-4:
            lines.append(f"- CNN learning rate {md(s.get('lr'))} (the paper: 1e-4) for a short demo budget.")
        if s.get("target") == "masked":
            lines.append("- Out-of-range sectors are masked out of the regression loss (the classifier decides them).")
    if model.get("kind") in ("cnn", "hybrid"):
        cam = camera if isinstance(camera, Mapping) else {}
        yaw, fov = cam.get("yaw_deg", 45.0), cam.get("fov_deg", 90.0)  # the defaults, where no camera is recorded
        lines.append(
            f"- The camera is yawed {md(yaw)} degrees left with a {md(fov)}-degree field of view "
            "(a forward camera cannot see S1)."
        )
    return [*lines, ""]

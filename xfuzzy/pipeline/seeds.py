"""The default run over several seeds, summarised: what one seed's result is worth.

``xfuzzy demo --seeds 0-4 --out DIR`` runs the whole pipeline once per seed into ``DIR/seed<S>/`` and
writes ``DIR/seeds.json`` and ``DIR/seeds.md`` with :func:`seeds_summary` and
:func:`reports.tables.seeds_markdown`; the README's results table is that file. Every figure is read
from the run folders' ``eval/table.json`` and ``summary.json``: nothing is typed.

Per controller and world, over the seeds: the share of all starts (the world file's and the held-out
ones) survived (mean, standard deviation, the worst seed), the share of starts on which the robot
survived *and* followed the wall (S1 in the following band on at least 90% of the steps,
``xfuzzy.control.following``), contour coverage, wall distance and the worst run's swing rate and
mean |change| of the command. Per controller, pooled over its evaluation steps in the training
worlds: how many rules each decide at least 5% of the steps, how often the strongest rule fires at
0.5 or more, distinguishability. And the demo's time per seed.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sim2d.world import GENERATED_NAME
from xfuzzy.fuzzy.interpretability import OWNING_SHARE
from xfuzzy.pipeline.layout import RunLayout


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"0-4"``, ``"0,2,5"`` or ``"3"`` (a one-line error otherwise).

    >>> parse_seeds("0-4"), parse_seeds("1,3"), parse_seeds("7")
    ([0, 1, 2, 3, 4], [1, 3], [7])
    """
    seeds: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part.strip()[1:]:
                lo, hi = part.strip().split("-", 1)
                seeds += list(range(int(lo), int(hi) + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise ValueError(f"--seeds: expected seeds like 0-4 or 0,2,5, got {text!r}") from None
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise ValueError(f"--seeds: expected distinct seeds of 0 or more, got {text!r}")
    return seeds


def _stats(values: Sequence[float]) -> dict[str, float]:
    v = np.asarray(values, dtype=np.float64)
    return {"mean": float(v.mean()), "std": float(v.std()), "min": float(v.min()), "max": float(v.max())}


def _pooled_rules(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    """Rule figures of one controller pooled over its evaluations ``rows`` (weighted by their steps)."""
    steps = np.array([r["interpretability"]["steps"] for r in rows], dtype=np.float64)
    shares = np.array([r["interpretability"]["strongest_rule_shares"] for r in rows], dtype=np.float64)
    cov05 = np.array([r["interpretability"]["coverage"]["0.5"] for r in rows], dtype=np.float64)
    cov01 = np.array([r["interpretability"]["coverage"]["0.1"] for r in rows], dtype=np.float64)
    pooled = (shares * steps[:, None]).sum(0) / max(steps.sum(), 1.0)
    return {
        "rules_owning": int(np.sum(pooled >= OWNING_SHARE)),
        "strongest_fires_0.5": float((cov05 * steps).sum() / max(steps.sum(), 1.0)),
        "strongest_fires_0.1": float((cov01 * steps).sum() / max(steps.sum(), 1.0)),
        "distinguishability": float(rows[0]["interpretability"]["distinguishability"]["max"]),
    }


def _read_run(folder: str | Path) -> dict[str, Any]:
    """One run folder's seed, preset, evaluation table, total time and generated-worlds rows."""
    layout = RunLayout(Path(folder))
    config = json.loads(layout.config.read_text())
    return {
        "seed": config["seed"],
        "preset": config["preset"]["name"],
        "table": json.loads(layout.eval_table.read_text()),
        "total_s": json.loads(layout.summary.read_text())["total_s"] if layout.summary.exists() else None,
        "generated": json.loads(layout.eval_generated.read_text()) if layout.eval_generated.exists() else {},
    }


def _world_row(label: str, world: str, ms: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """A controller in a world over the seeds (``ms``: its evaluation summaries, each with its seed)."""
    survived = [m["survived"] / m["starts"] for m in ms]
    followed = [m.get("followed", 0) / m["starts"] for m in ms]
    return {
        "controller": label,
        "world": world,
        "seeds": [m["seed"] for m in ms],
        "starts": [m["starts"] for m in ms],
        "survived": _stats(survived),
        "worst_seed": ms[int(np.argmin(survived))]["seed"],
        "followed": _stats(followed),
        "contour_coverage": _stats([m["mean"].get("contour_coverage", float("nan")) for m in ms]),
        "wall_distance": _stats([m["mean"]["wall_distance_mean"] for m in ms]),
        "swing_rate_worst_run": max(m["interpretability"]["swing_rate_max"] for m in ms),
        "mean_abs_change_worst_run": max(m["interpretability"]["mean_abs_change_max"] for m in ms),
    }


def seeds_summary(folders: Sequence[str | Path]) -> dict[str, Any]:
    """The summary of several run folders of one preset (module docstring), as plain data.

    Args:
        folders: the run folders, one per seed (``xfuzzy demo --seeds`` writes ``OUT/seed<S>/``).

    Returns:
        Presets, seeds, times, a row per controller and world, the rules pooled per controller, and
        the rows of the generated worlds (what :func:`reports.tables.seeds_markdown` prints).
    """
    runs = [_read_run(f) for f in folders]
    rows: dict[tuple[str, str], list[dict[str, Any]]] = {}
    rules: dict[str, list[dict[str, float]]] = {}
    for r in runs:
        trained: dict[str, list[dict[str, Any]]] = {}
        for m in r["table"]:
            if not GENERATED_NAME.fullmatch(m["world"]):  # a seed's own generated training worlds: no row
                rows.setdefault((m["label"], m["world"]), []).append({**m, "seed": r["seed"]})
            if m["world"] in m.get("trained_in", []):
                trained.setdefault(m["label"], []).append(m)
        for label, ms in trained.items():
            rules.setdefault(label, []).append({**_pooled_rules(ms), "seed": r["seed"]})
    pooled = ("rules_owning", "strongest_fires_0.5", "strongest_fires_0.1", "distinguishability")
    return {
        "presets": sorted({r["preset"] for r in runs}),
        "seeds": [r["seed"] for r in runs],
        "total_s": [r["total_s"] for r in runs],
        "rows": [_world_row(label, world, ms) for (label, world), ms in rows.items()],
        "rules": {label: {k: _stats([v[k] for v in vs]) for k in pooled} for label, vs in rules.items()},
        "owning_share": OWNING_SHARE,
        "generated": _generated_rows(runs),
    }


def _generated_rows(runs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per controller, over the seeds whose run has ``eval/generated.json``: starts survived and
    followed, the surviving runs' following share, block coverage, and the worst world of any seed."""
    by_label: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    for r in runs:
        for label, row in r["generated"].items():
            by_label.setdefault(label, []).append((r["seed"], row))
    out = []
    for label, rows in by_label.items():
        survived = [g["survived"] / g["starts"] for _, g in rows]
        worst = min(
            ((seed, w) for seed, g in rows for w in g["per_world"]), key=lambda sw: sw[1]["survived"] / sw[1]["starts"]
        )
        out.append(
            {
                "controller": label,
                "seeds": [seed for seed, _ in rows],
                "worlds": rows[0][1]["worlds"],
                "survived": _stats(survived),
                "worst_seed": rows[int(np.argmin(survived))][0],
                "followed": _stats([g["followed"] / g["starts"] for _, g in rows]),
                "following_share": _stats([g["following_share"] or 0.0 for _, g in rows]),
                "block_coverage": _stats([g["block_coverage"] for _, g in rows]),
                "worst_world": {"seed": worst[0], **{k: worst[1][k] for k in ("world", "starts", "survived")}},
            }
        )
    return out

"""Simplifying a trained controller and checking, in the closed loop, that it still drives as well.

:func:`xfuzzy.fuzzy.simplify.simplify` works on a rule base and the inputs it visited; this module
supplies those inputs (the controller's own evaluation steps in its training worlds), builds the
simplified controller of the same kind (a TSK, or a hybrid with the same CNN), and drives both in
every world from the same starts. What Xfuzzy 3's xfsp and pyFUME's GRABS never check, here is the
verdict: the simplified controller **drives as well** when it survives as many starts as the full
one in every world.

The inputs come from the same evaluation starts the check then drives from, in the training worlds:
the check says whether the simplification kept the behaviour on those starts and in the unseen
worlds, not that the simplified rules generalise better than the full ones.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim2d import World
from xfuzzy.control.evaluate import EvalConfig, EvaluationSummary, evaluate
from xfuzzy.control.rollout import InputSource, RolloutResult
from xfuzzy.fuzzy.simplify import MERGE_JACCARD, Simplification, simplify
from xfuzzy.fuzzy.tsk import TSK


def visited_inputs(rolls: Sequence[RolloutResult]) -> np.ndarray:
    """Every step's inputs (as the rules read them) of recorded evaluations, pooled: (B, n)."""
    parts = []
    for res in rolls:
        assert res.inputs is not None, "visited_inputs: the rollouts must be recorded"
        for k in range(res.steps.shape[1]):
            parts.append(res.inputs[: int(res.steps[0, k]), k])
    if not parts:
        raise ValueError("visited_inputs: no recorded steps")
    return np.concatenate(parts)


def survival_row(summary: Mapping[str, Any]) -> dict[str, Any]:
    """What the comparison keeps of one evaluation: starts, survived, followed, rules owning."""
    return {
        "starts": int(summary["starts"]),
        "survived": int(summary["survived"]),
        "followed": int(summary.get("followed", 0)),
        "rules_owning": summary["interpretability"].get("rules_owning"),
        "coverage_0.5": summary["interpretability"]["coverage"]["0.5"],
        "swing_rate_max": summary["interpretability"]["swing_rate_max"],
    }


@dataclass(frozen=True)
class ClosedLoopCheck:
    """The simplified controller beside the full one, world by world."""

    simplification: Simplification
    before: dict[str, dict[str, Any]]  # world -> survival_row of the full controller
    after: dict[str, dict[str, Any]]  # world -> survival_row of the simplified one
    evaluations: dict[str, tuple[EvaluationSummary, RolloutResult]]  # world -> the simplified one's evaluation

    @property
    def drives_as_well(self) -> bool:
        """True when the simplified controller survives as many starts as the full one in every world."""
        return all(self.after[w]["survived"] >= self.before[w]["survived"] for w in self.before)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record: what was simplified and the closed-loop result before and after."""
        return {
            **self.simplification.to_dict(),
            "closed_loop": {w: {"before": self.before[w], "after": self.after[w]} for w in self.before},
            "drives_as_well": self.drives_as_well,
            "verdict_rule": "the simplified controller survives at least as many starts as the full one in every world",
        }


def check_simplified(
    tsk: TSK,
    source: InputSource,
    full: Mapping[str, tuple[World, EvaluationSummary, RolloutResult]],
    trained_in: Sequence[str],
    config: EvalConfig,
    *,
    min_share: float = 0.0,
    jaccard: float = MERGE_JACCARD,
    refit: bool = True,
) -> ClosedLoopCheck:
    """Simplify ``tsk`` on its evaluation steps in the worlds ``trained_in`` and drive the result in
    every world of ``full`` (world name -> (world, the full controller's summary and recorded
    rollout under ``config``)) from the same starts."""
    missing = [w for w in trained_in if w not in full]
    if missing:
        raise ValueError(f"check_simplified: no evaluation of the full controller in the training worlds {missing}")
    simple = simplify(
        tsk, visited_inputs([full[w][2] for w in trained_in]), min_share=min_share, jaccard=jaccard, refit=refit
    )
    before, after, evaluations = {}, {}, {}
    for name, (world, summary, _) in full.items():
        new_summary, roll = evaluate(simple.tsk, world, source, config)
        before[name], after[name] = survival_row(summary), survival_row(new_summary)
        evaluations[name] = (new_summary, roll)
    return ClosedLoopCheck(simple, before, after, evaluations)


def trained_worlds(metadata: Mapping[str, Any]) -> list[str]:
    """The worlds a controller bundle's metadata says it was trained in (["train"] when it says none)."""
    worlds = metadata.get("trained_in_worlds")
    if isinstance(worlds, list) and worlds and all(isinstance(w, str) for w in worlds):
        return list(worlds)
    named = metadata.get("trained_in")
    return str(named).split("+") if isinstance(named, str) and named else ["train"]


def save_simplified(
    check: ClosedLoopCheck, original: Any, folder: Any, metadata: Mapping[str, Any], simplified_from: str
) -> Any:
    """Write the simplified controller as a bundle of the original's kind (a TSK, or a hybrid with the
    same CNN) whose metadata records what was simplified and the closed-loop result."""
    from xfuzzy.bundle import save_bundle
    from xfuzzy.control.hybrid import HybridController
    from xfuzzy.fuzzy.tsk import SENTINEL_UNIVERSE

    meta = {**dict(metadata), "simplified_from": simplified_from, "simplification": check.to_dict()}
    tsk = check.simplification.tsk
    if isinstance(original, HybridController):
        model = HybridController(cnn=original.cnn, fnn=tsk, camera=original.camera, selection=original.selection)
        return save_bundle(model, folder, metadata=meta)
    return save_bundle(tsk, folder, metadata=meta, input_range=SENTINEL_UNIVERSE)

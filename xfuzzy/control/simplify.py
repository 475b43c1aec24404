"""Simplifying a trained controller and checking, in the closed loop, that it still drives as well.

:func:`xfuzzy.fuzzy.simplify.simplify` works on a rule base and the inputs it visited; this module
supplies those inputs (the controller's own evaluation steps in its training worlds), builds the
simplified controller of the same kind (a TSK, or a hybrid with the same CNN), and drives both in
every world from the same starts. Where the boldest simplification (dead rules removed, terms merged,
consequents refitted) loses starts in a training world, gentler ones are tried (:data:`LADDER`).
What Xfuzzy 3's xfsp and pyFUME's GRABS never check, here is the
verdict: the simplified controller **drives as well** when it survives as many starts as the full
one in every world.

The inputs come from the same evaluation starts the check then drives from, in the training worlds:
the check says whether the simplification kept the behaviour on those starts and in the unseen
worlds, not that the simplified rules generalise better than the full ones.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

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
    tried: list[dict[str, Any]] = field(default_factory=list)  # the ladder's steps, in order (check_simplified)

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
            "tried": self.tried,
            "verdict_rule": "the simplified controller survives at least as many starts as the full one in every world",
        }


#: The simplifications tried in turn, boldest first: (what is done, remove dead rules, merge terms).
LADDER: Final = (
    ("dead rules removed, terms merged", True, True),
    ("dead rules removed", True, False),
    ("terms merged", False, True),
)
_NO_MERGE = 2.0  # a Jaccard threshold no pair of terms reaches


# long: the signature and the docstring give each of its 9 parameters a line (34 lines); the body is 29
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
    ladder: bool = True,
) -> ClosedLoopCheck:
    """Simplify ``tsk`` on its evaluation steps in the worlds ``trained_in`` and drive the result in
    every world of ``full`` from the same starts.

    The simplifications of :data:`LADDER` are tried in turn, boldest first, and the first that
    survives as many starts as the full controller in every training world is kept (the training
    worlds' evaluation starts choose it; the other worlds then test it). Where none does, the boldest
    is kept and the check says it does not drive as well. ``ladder=False`` tries the boldest alone.

    Args:
        tsk: the trained controller's rule base.
        source: its input source (lidar, or the hybrid's CNN).
        full: world name -> (world, the full controller's summary, its recorded rollout under ``config``).
        trained_in: the training worlds (their evaluation steps are the visited inputs).
        config: the evaluation settings both controllers are driven with.
        min_share: rules the strongest on at most this share of the visited inputs are dead.
        jaccard: terms of one input at least this similar are merged.
        refit: refit the consequents (kept where they fit the full controller's commands better).
        ladder: try the gentler simplifications where the boldest loses starts.

    Returns:
        The kept simplification, both controllers' rows per world, and every step tried.
    """
    missing = [w for w in trained_in if w not in full]
    if missing:
        raise ValueError(f"check_simplified: no evaluation of the full controller in the training worlds {missing}")
    inputs = visited_inputs([full[w][2] for w in trained_in])
    tried: list[dict[str, Any]] = []
    first: tuple[Simplification, dict[str, tuple[EvaluationSummary, RolloutResult]]] | None = None
    chosen = None
    for step, remove, merge in LADDER if ladder else LADDER[:1]:
        simple = simplify(
            tsk, inputs, min_share=min_share, jaccard=jaccard if merge else _NO_MERGE, refit=refit, remove=remove
        )
        if first is not None and not simple.removed_rules and not any(simple.merged_terms.values()):
            continue  # nothing simplified at this step
        runs = {w: evaluate(simple.tsk, full[w][0], source, config) for w in trained_in}
        kept = all(runs[w][0]["survived"] >= full[w][1]["survived"] for w in trained_in)
        tried.append({"step": step, "rules_after": len(simple.kept_rules), "keeps_survival_in_training_worlds": kept})
        first = first or (simple, runs)
        if kept:
            chosen = (simple, runs)
            break
    picked = chosen or first
    assert picked is not None  # the ladder's first step is always driven
    simple, evaluations = picked
    before, after = {}, {}
    for name, (world, summary, _) in full.items():
        if name not in evaluations:
            evaluations[name] = evaluate(simple.tsk, world, source, config)
        before[name], after[name] = survival_row(summary), survival_row(evaluations[name][0])
    return ClosedLoopCheck(simple, before, after, dict(evaluations), tried)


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
    from xfuzzy.fuzzy.names import SENTINEL_UNIVERSE

    meta = {**dict(metadata), "simplified_from": simplified_from, "simplification": check.to_dict()}
    tsk = check.simplification.tsk
    if isinstance(original, HybridController):
        model = HybridController(cnn=original.cnn, fnn=tsk, camera=original.camera, selection=original.selection)
        return save_bundle(model, folder, metadata=meta)
    return save_bundle(tsk, folder, metadata=meta, input_range=SENTINEL_UNIVERSE)

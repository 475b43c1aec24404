"""The closed-loop simplification's ladder: the boldest simplification that keeps survival in the
training worlds is kept, gentler ones are tried where it loses starts (with a stand-in for the
simulator that survives by a rule count, so the choice is known in advance)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from xfuzzy.control import simplify as closed_loop
from xfuzzy.fuzzy.simplify import simplify
from xfuzzy.fuzzy.tsk import TSK

from ..fuzzy.test_simplify import HAND_MADE, visited


def _roll(x: np.ndarray) -> Any:
    """A recorded rollout holding ``x`` as one start's steps."""
    return SimpleNamespace(inputs=x[:, None, :], steps=np.array([[len(x)]]))


def _summary(survived: int) -> dict[str, Any]:
    interp = {"rules_owning": 1, "coverage": {"0.5": 0.5}, "swing_rate_max": 0.0}
    return {"starts": 4, "survived": survived, "followed": survived, "interpretability": interp}


def _driver(survives: Any, calls: list[tuple[str, int]]) -> Any:
    def evaluate(tsk: TSK, world: Any, source: Any, config: Any) -> tuple[dict[str, Any], Any]:
        calls.append((world, tsk.n_rules))
        return _summary(4 if survives(tsk) else 0), _roll(visited())

    return evaluate


def _full() -> dict[str, Any]:
    return {w: (w, _summary(4), _roll(visited(seed=i))) for i, w in enumerate(("train", "train_cross", "unseen"))}


def test_gentler_steps_are_tried_where_the_boldest_loses_starts(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[str, int]] = []
    # only a controller that keeps all four rules survives: removing the dead rule 4 loses starts
    monkeypatch.setattr(closed_loop, "evaluate", _driver(lambda t: t.n_rules == 4, calls))
    check = closed_loop.check_simplified(HAND_MADE, None, _full(), ["train", "train_cross"], None, refit=False)  # type: ignore[arg-type]
    assert [t["step"] for t in check.tried] == [s for s, _, _ in closed_loop.LADDER]
    assert [t["keeps_survival_in_training_worlds"] for t in check.tried] == [False, False, True]
    s = check.simplification
    assert s.removed_rules == [] and s.merged_terms == {"S1": [[1, 2]], "S2": [[1, 3]]}
    assert check.drives_as_well and check.to_dict()["tried"] == check.tried
    # each step is driven in the training worlds; only the kept one in the unseen world too
    assert [w for w, _ in calls].count("unseen") == 1 and len(calls) == 3 * 2 + 1


def test_the_boldest_step_is_kept_where_it_drives_as_well(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[str, int]] = []
    monkeypatch.setattr(closed_loop, "evaluate", _driver(lambda t: True, calls))
    check = closed_loop.check_simplified(HAND_MADE, None, _full(), ["train", "train_cross"], None, refit=False)  # type: ignore[arg-type]
    assert len(check.tried) == 1 and check.simplification.removed_rules == [4]
    assert len(calls) == 3


def test_without_the_ladder_a_failing_boldest_step_is_reported(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[str, int]] = []
    monkeypatch.setattr(closed_loop, "evaluate", _driver(lambda t: t.n_rules == 4, calls))
    check = closed_loop.check_simplified(
        HAND_MADE,
        None,  # type: ignore[arg-type]
        _full(),
        ["train", "train_cross"],
        None,  # type: ignore[arg-type]
        refit=False,
        ladder=False,
    )
    assert check.simplification.removed_rules == [4] and not check.drives_as_well
    assert check.after["unseen"]["survived"] == 0 and check.before["unseen"]["survived"] == 4


def test_merging_alone_keeps_every_rule() -> None:
    s = simplify(HAND_MADE, visited(), refit=False, remove=False)
    assert s.removed_rules == [] and s.kept_rules == [1, 2, 3, 4] and s.tsk.n_rules == 4

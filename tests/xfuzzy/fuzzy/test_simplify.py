"""Simplification of a rule base: dead rules, merged terms, refitted consequents; pyfuzzylite (an
independent engine) evaluates the exported simplified rules."""

from __future__ import annotations

import numpy as np
import pytest

from xfuzzy.fuzzy.export import to_fll
from xfuzzy.fuzzy.interpretability import distinguishability, strongest_rule_shares
from xfuzzy.fuzzy.simplify import merge_terms, refit_consequents, simplify
from xfuzzy.fuzzy.tsk import TSK

from .test_export import fuzzylite_engine, fuzzylite_evaluate

#: Rules 1 and 2 share S1's term, rules 1 and 3 S2's; rule 4 sits at (2.9, 2.9), where no visited input goes.
HAND_MADE = TSK(
    centres=[[0.5, 1.0], [0.5, 2.5], [1.2, 1.0], [2.9, 2.9]],
    widths=[[0.4, 0.5], [0.4, 0.5], [0.4, 0.5], [0.3, 0.2]],
    consequents=[1.0, -1.0, 0.5, 2.0],
    input_range=(0.0, 3.0),
)


def visited(seed: int = 0, n: int = 400) -> np.ndarray:
    """Inputs far from rule 4 (S1 up to 1.2 m): its firing is below 1e-14 on every one."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0.0, 1.2, n), rng.uniform(0.5, 2.5, n)])


def test_a_dead_rule_goes_and_the_output_stays_where_it_never_fired() -> None:
    x = visited()
    assert strongest_rule_shares(HAND_MADE, x)[3] == 0.0  # rule 4 never decides
    assert np.max(np.asarray(HAND_MADE.firing_strengths(x))[:, 3]) < 1e-14
    s = simplify(HAND_MADE, x, refit=False)
    assert s.removed_rules == [4] and s.kept_rules == [1, 2, 3]
    assert s.merged_terms == {"S1": [[1, 2]], "S2": [[1, 3]]}  # the shared terms, named once
    expected = TSK(HAND_MADE.centres[:3], HAND_MADE.widths[:3], HAND_MADE.consequents[:3], input_range=(0.0, 3.0))
    assert s.tsk == expected
    # the independent engine, reading only the exported rules, gives the full controller's output
    engine = fuzzylite_engine(to_fll(s.tsk))
    y_fl, phi_fl = fuzzylite_evaluate(engine, x)
    np.testing.assert_allclose(y_fl, np.asarray(HAND_MADE.output(x)), atol=1e-9)
    np.testing.assert_allclose(phi_fl, np.asarray(HAND_MADE.firing_strengths(x))[:, :3], atol=1e-12)


def test_near_identical_terms_merge_into_their_mean() -> None:
    tsk = TSK(
        centres=[[0.5, 1.0], [0.56, 2.5], [2.0, 1.0]],
        widths=[[0.4, 0.5], [0.44, 0.5], [0.4, 0.5]],
        consequents=[1.0, -1.0, 0.5],
        input_range=(0.0, 3.0),
    )
    assert distinguishability(tsk)["per_input"]["S1"] > 0.8
    merged, groups = merge_terms(tsk, jaccard=0.8)
    assert groups == {"S1": [[1, 2]], "S2": [[1, 3]]}
    np.testing.assert_allclose(merged.centres[:, 0], [0.53, 0.53, 2.0])
    np.testing.assert_allclose(merged.widths[:, 0], [0.42, 0.42, 0.4])
    np.testing.assert_array_equal(merged.centres[:, 1], tsk.centres[:, 1])
    assert distinguishability(merged)["max"] <= 0.8  # what is left can be told apart
    # a threshold above 1 merges nothing that is not already shared
    same, kept = merge_terms(tsk, jaccard=1.5)
    assert same == tsk and kept == {"S2": [[1, 3]]}


def test_refit_recovers_consequents_and_respects_their_bounds() -> None:
    x = visited(1)
    target = TSK(HAND_MADE.centres, HAND_MADE.widths, [0.3, -0.7, 1.1, 0.0], input_range=(0.0, 3.0))
    fitted = refit_consequents(HAND_MADE.with_input_range((0.0, 3.0)), x[:, :], np.asarray(target.output(x)))
    np.testing.assert_allclose(fitted.consequents[:3], [0.3, -0.7, 1.1], atol=1e-6)  # rule 4 never fires there
    clipped = refit_consequents(HAND_MADE, x, np.full(len(x), 10.0))
    assert np.all(clipped.consequents <= 3.0) and np.all(clipped.consequents >= -3.0)


def test_simplify_refuses_what_it_cannot_do() -> None:
    with pytest.raises(ValueError, match="swarm"):
        simplify(TSK.stack([HAND_MADE, HAND_MADE]), visited())
    with pytest.raises(ValueError, match="visited inputs"):
        simplify(HAND_MADE, np.zeros((0, 2)))
    with pytest.raises(ValueError, match="min_share"):
        simplify(HAND_MADE, visited(), min_share=1.0)

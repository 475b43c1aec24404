"""The on-policy CNN measures against a step-by-step count by hand."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from xfuzzy.control.evaluate import FAR_WALL_BAND, on_policy_accuracy

SENTINEL = 10.0
READINGS = st.one_of(st.just(SENTINEL), st.floats(0.0, 2.999, allow_nan=False))


def by_hand(est: list[list[float]], lid: list[list[float]], max_range: float) -> dict[str, list]:
    out: dict[str, list] = {"agreement": [], "far_disagreements": [], "saturated_mae": [], "in_range_mae": []}
    for j in range(len(est[0])):
        agree = differ = far = 0
        sat, both = 0.0, []
        for e_row, t_row in zip(est, lid, strict=True):
            e, t = e_row[j], t_row[j]
            e_in, t_in = e < max_range, t < max_range
            if e_in == t_in:
                agree += 1
            else:
                differ += 1
                if t_in and t >= max_range - FAR_WALL_BAND:
                    far += 1
            if e_in and t_in:
                both.append(abs(e - t))
            sat += abs(min(e, max_range) - min(t, max_range))
        out["agreement"].append(agree / len(est))
        out["far_disagreements"].append(far / differ if differ else None)
        out["saturated_mae"].append(sat / len(est))
        out["in_range_mae"].append(sum(both) / len(both) if both else None)
    return out


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 12).flatmap(lambda n: st.tuples(*(st.lists(READINGS, min_size=8, max_size=8) for _ in range(n)))))
def test_on_policy_accuracy_equals_a_count_by_hand(rows):
    est = [list(r[:4]) for r in rows]
    lid = [list(r[4:]) for r in rows]
    got = on_policy_accuracy(np.array(est), np.array(lid), 3.0)
    want = by_hand(est, lid, 3.0)
    assert got["steps"] == len(rows)
    for key, values in want.items():
        for g, w in zip(got[key], values, strict=True):
            assert (g is None) == (w is None), key
            if w is not None:
                assert abs(g - w) < 1e-9, key


def test_a_far_miss_costs_what_the_saturated_rules_read():
    # the CNN calls a wall at 2.6 m out of range (the sentinel): one disagreement, at a far wall;
    # the rules read 3 m for 2.6 m, an error of 0.4 m on that step
    got = on_policy_accuracy(np.array([[SENTINEL], [1.0]]), np.array([[2.6], [1.2]]), 3.0)
    assert got["agreement"] == [0.5] and got["far_disagreements"] == [1.0]
    assert abs(got["saturated_mae"][0] - (0.4 + 0.2) / 2) < 1e-12
    near = on_policy_accuracy(np.array([[SENTINEL]]), np.array([[1.5]]), 3.0)
    assert near["far_disagreements"] == [0.0] and abs(near["saturated_mae"][0] - 1.5) < 1e-12

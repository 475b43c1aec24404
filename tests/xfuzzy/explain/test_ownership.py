"""Who decides: each rule's share of the decisions and where it decides, against counts made by hand."""

from __future__ import annotations

import numpy as np
import pytest

from xfuzzy.explain.ownership import rule_ownership, situation
from xfuzzy.fuzzy.tsk import TSK

#: Three rules for three situations of S1..S4, and one far from everything the robot sees.
RULES = TSK(
    centres=[[0.8, 1.0, 1.6, 3.0], [0.8, 0.9, 0.9, 1.0], [2.2, 3.0, 3.0, 3.0], [0.1, 0.1, 0.1, 0.1]],
    widths=[[0.4] * 4, [0.4] * 4, [0.4] * 4, [0.1] * 4],
    consequents=[0.0, -1.5, 1.2, 3.0],
    input_range=(0.0, 3.0),
)


def test_shares_order_medians_and_situations() -> None:
    along = np.tile([0.8, 1.0, 1.6, 10.0], (60, 1))  # the sentinel 10 reads as 3 m
    ahead = np.tile([0.8, 0.9, 0.9, 1.0], (30, 1))
    away = np.tile([2.2, 3.0, 3.0, 3.0], (10, 1))
    own = rule_ownership(RULES, np.concatenate([ahead, along, away]))
    assert own["steps"] == 100 and own["rules_owning"] == 3
    assert [r["rule"] for r in own["rules"]] == [1, 2, 3, 4]
    assert [r["share"] for r in own["rules"]] == pytest.approx([0.6, 0.3, 0.1, 0.0])
    first = own["rules"][0]
    assert first["medians"] == pytest.approx([0.8, 1.0, 1.6, 3.0]) and first["situation"] == "along the wall"
    assert "S4 out of range" in first["where"] and first["firing_median"] == pytest.approx(1.0)
    assert own["rules"][1]["situation"] == "a wall ahead (concave corner)"
    assert own["rules"][2]["situation"].startswith("the wall falls away")
    last = own["rules"][3]
    assert not last["decides"] and not last["owns"] and last["medians"] is None
    assert own["strongest_fires_0.5"] == 1.0  # every input sits on a rule's centres


def test_a_rule_below_the_owning_share_decides_but_owns_nothing() -> None:
    x = np.concatenate([np.tile([0.8, 1.0, 1.6, 3.0], (97, 1)), np.tile([0.8, 0.9, 0.9, 1.0], (3, 1))])
    own = rule_ownership(RULES, x)
    second = own["rules"][1]
    assert second["decides"] and not second["owns"] and own["rules_owning"] == 1


def test_situations_from_the_sectors() -> None:
    assert situation([0.4, 0.6, 1.0, 3.0]) == "too close to the wall"
    assert situation([0.8, 1.0, 0.8, 3.0]) == "a wall ahead (concave corner)"
    assert situation([1.0, 1.2, 2.0, 3.0]) == "along the wall"

"""Tests of linguistic labels, rule text and the Table II rule table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from xfuzzy.fuzzy.labels import LABEL_NAMES, LabelScale, RuleTable, centre_labels, rule_table, rules_text
from xfuzzy.fuzzy.tsk import TSK


def paper_like() -> TSK:
    # rows 1 and 5 of the paper's Table II (negative/zero widths there are rounding; ours are positive)
    return TSK(
        centres=[[-1.0, 7.4, 5.9, -0.7], [5.5, 4.2, 2.6, -0.1]],
        widths=[[2.9, 0.3, 2.0, 0.04], [1.0, 1.0, 1.4, 0.9]],
        consequents=[-0.001, 1.9],
    )


@pytest.mark.parametrize(
    ("centre", "label"),
    [
        (-1e-9, "VS"),
        (-3.0, "VS"),
        (0.0, "S"),
        (1.999, "S"),
        (2.0, "M"),
        (3.999, "M"),
        (4.0, "H"),
        (50.0, "H"),
    ],
)
def test_label_boundaries(centre: float, label: str) -> None:
    assert LabelScale().label(centre) == label
    assert centre_labels([centre]).tolist() == [label]


def test_custom_scale_and_vectorised_labels_agree() -> None:
    scale = LabelScale(short_from=0.5, medium_from=1.0, high_from=1.5)
    c = np.random.default_rng(0).uniform(-1, 3, (10, 4))
    c[0, :4] = [0.5, 1.0, 1.5, 0.49]
    expected = [[scale.label(float(v)) for v in row] for row in c]
    assert centre_labels(c, scale).tolist() == expected
    assert expected[0] == ["S", "M", "H", "VS"]
    with pytest.raises(ValueError, match="short_from < medium_from < high_from"):
        LabelScale(short_from=2.0, medium_from=1.0)


def test_rule_text_short_and_full_names() -> None:
    tsk = paper_like()
    assert rules_text(tsk) == [
        "IF S1 is VS(-1.00, 2.90) AND S2 is H(7.40, 0.30) AND S3 is H(5.90, 2.00) AND S4 is VS(-0.70, 0.04)"
        " THEN steer = 0.00",  # -0.001 rounds to 0.00, printed without a minus sign
        "IF S1 is H(5.50, 1.00) AND S2 is H(4.20, 1.00) AND S3 is M(2.60, 1.40) AND S4 is VS(-0.10, 0.90)"
        " THEN steer = 1.90",
    ]
    full = rules_text(tsk, decimals=1, full_names=True)[1]
    assert full == (
        "IF S1 is High(5.5, 1.0) AND S2 is High(4.2, 1.0) AND S3 is Medium(2.6, 1.4)"
        " AND S4 is VeryShort(-0.1, 0.9) THEN steer = 1.9"
    )
    assert set(LABEL_NAMES) == {"VS", "S", "M", "H"}


def test_table_in_table_ii_form() -> None:
    table = rule_table(paper_like())
    assert table.columns == ("Rule", "S1", "S2", "S3", "S4", "steer")
    assert [r.number for r in table.rows] == [1, 2]
    assert [a.label for a in table.rows[1].antecedents] == ["H", "H", "M", "VS"]
    assert table.cells(decimals=1)[1] == [
        "2",
        "H(5.5, 1.0)",
        "H(4.2, 1.0)",
        "M(2.6, 1.4)",
        "VS(-0.1, 0.9)",
        "1.9",
    ]
    md = table.to_markdown(decimals=1).splitlines()
    assert md[0] == "| Rule | S1 | S2 | S3 | S4 | steer |"
    assert md[3] == "| 2 | H(5.5, 1.0) | H(4.2, 1.0) | M(2.6, 1.4) | VS(-0.1, 0.9) | 1.9 |"
    text = table.to_text(decimals=1).splitlines()
    assert len(text) == 3 and text[0].split() == list(table.columns)
    assert text[2].split() == [
        "2",
        "H(5.5,",
        "1.0)",
        "H(4.2,",
        "1.0)",
        "M(2.6,",
        "1.4)",
        "VS(-0.1,",
        "0.9)",
        "1.9",
    ]


def test_table_is_plain_data_that_round_trips() -> None:
    table = rule_table(paper_like(), LabelScale(0.0, 2.5, 4.5))
    data = json.loads(json.dumps(table.to_dict()))
    assert data["rows"][0]["antecedents"][1] == {
        "input": "S2",
        "label": "H",
        "centre": 7.4,
        "width": 0.3,
        "shoulder": None,
    }
    assert RuleTable.from_dict(data) == table


def test_shoulders_show_in_the_text() -> None:
    tsk = TSK([[0.6, 2.1, 4.5]], [[1.2, 0.5, 0.5]], [-0.3], shoulders=True)
    (text,) = rules_text(tsk)
    assert text == (
        "IF S1 is S(0.60, 1.20) or below AND S2 is M(2.10, 0.50) AND S3 is H(4.50, 0.50) or above THEN steer = -0.30"
    )
    shoulders = [a.shoulder for a in rule_table(tsk).rows[0].antecedents]
    assert shoulders == ["below", None, "above"]


def test_swarm_has_no_single_table() -> None:
    swarm = TSK.uniform(np.random.default_rng(1), swarm_size=3)
    with pytest.raises(ValueError, match="one controller"):
        rule_table(swarm)
    assert len(rule_table(swarm.controller(2)).rows) == 10

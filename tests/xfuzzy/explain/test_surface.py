"""Control surfaces: every grid value is pyfuzzylite's output on the exported rules, the held inputs are
what was asked (or the visited medians), and the pairs drawn are the sensitive ones."""

from __future__ import annotations

import numpy as np
import pytest

from xfuzzy.explain.surface import control_surface, important_pairs, parse_fix
from xfuzzy.fuzzy.export import to_fll
from xfuzzy.fuzzy.tsk import TSK

from ..fuzzy.test_export import fuzzylite_engine, fuzzylite_evaluate


def _controller(seed: int = 4) -> TSK:
    rng = np.random.default_rng(seed)
    return TSK(rng.uniform(0, 3, (10, 4)), rng.uniform(0.3, 1.5, (10, 4)), rng.uniform(-2, 2, 10), input_range=(0, 3))


def test_every_grid_value_is_pyfuzzylites_output() -> None:
    tsk = _controller()
    s = control_surface(tsk, "S1", "S3", {"S2": 1.1, "S4": 2.7}, n=23)
    assert s.fixed == {"S2": 1.1, "S4": 2.7} and s.fixed_from == "given"
    assert (s.x[0], s.x[-1], s.steer.shape) == (0.0, 3.0, (23, 23))
    grid = s.grid_inputs(tsk.input_names).reshape(-1, 4)
    assert np.all(grid[:, 1] == 1.1) and np.all(grid[:, 3] == 2.7)
    y_ref, _ = fuzzylite_evaluate(fuzzylite_engine(to_fll(tsk)), grid)
    np.testing.assert_allclose(s.steer.reshape(-1), y_ref, rtol=0, atol=1e-9)
    data = s.to_dict()
    i, j = 5, 17  # steer[i][j] is the command at x[i], y[j]
    assert data["steer"][i][j] == pytest.approx(float(tsk.output([data["x"][i], 1.1, data["y"][j], 2.7])), abs=1e-12)


def test_held_inputs_default_to_the_visited_medians_and_points_carry_their_rule() -> None:
    tsk = _controller(1)
    visited = np.random.default_rng(0).uniform(0.2, 2.8, (500, 4))
    s = control_surface(tsk, "S4", "S2", "visited", visited=visited, n=5)
    med = np.median(visited, axis=0)
    assert s.fixed == pytest.approx({"S1": med[0], "S3": med[2]}) and s.fixed_from == "visited"
    np.testing.assert_array_equal(s.points, visited[:, [3, 1]])
    np.testing.assert_array_equal(s.point_rules, np.argmax(tsk.firing_strengths(visited), axis=1) + 1)
    part = control_surface(tsk, "S4", "S2", {"S1": 0.5}, visited=visited, n=5)
    assert part.fixed == pytest.approx({"S1": 0.5, "S3": med[2]}) and "visited medians" in part.fixed_from
    few = control_surface(tsk, "S4", "S2", visited=visited, n=5, max_points=100)
    assert len(few.points) == 100


def test_bad_requests_name_what_was_wrong() -> None:
    tsk = _controller()
    with pytest.raises(ValueError, match=r"--y S9: not an input of this controller \(its inputs: S1, S2, S3, S4\)"):
        control_surface(tsk, "S1", "S9")
    with pytest.raises(ValueError, match="two different inputs"):
        control_surface(tsk, "S2", "S2")
    with pytest.raises(ValueError, match="--fix S1: it is on an axis"):
        control_surface(tsk, "S1", "S2", {"S1": 1.0})
    assert parse_fix("visited", tsk) == "visited"
    assert parse_fix("S2=1.0, S4=3", tsk) == {"S2": 1.0, "S4": 3.0}
    for text, said in [("S2:1", "expected NAME=VALUE"), ("S7=1", "--fix S7: not an input"), ("S2=x", "got 'x'"),
                       ("S2=nan", "finite")]:  # fmt: skip
        with pytest.raises(ValueError, match=said):
            parse_fix(text, tsk)


def test_important_pairs_are_the_inputs_the_steering_moves_with() -> None:
    # the command depends on S1 and S3 alone (S2 and S4 have the same membership in every rule)
    rng = np.random.default_rng(0)
    centres = rng.uniform(0, 3, (6, 4))
    centres[:, 1], centres[:, 3] = 1.5, 1.5
    widths = np.full((6, 4), 0.8)
    tsk = TSK(centres, widths, rng.uniform(-2, 2, 6), input_range=(0, 3))
    visited = rng.uniform(0, 3, (200, 4))
    assert important_pairs(tsk, visited, k=1) == [("S1", "S3")]
    second, third = important_pairs(tsk, visited, k=3)[1:]
    assert len({*second} & {"S1", "S3"}) == 1 and len({*third} & {"S1", "S3"}) == 1  # never (S2, S4) before them

"""Fuzzy explanations: traces against the formulas written out, the eq. 3 check, usage, curves."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from sim2d import BatchSim, load_world, start_poses
from sim2d.follower import scripted_steer
from xfuzzy.explain.rules import check_weighted_sum, firing_trace, membership_curves, rule_usage
from xfuzzy.fuzzy.tsk import TSK


@pytest.fixture(scope="module")
def lidar_inputs() -> np.ndarray:
    """S1..S4 along a short scripted drive: (T, 4)."""
    world = load_world("train")
    sim = BatchSim(world, start_poses(world, 1))
    obs, rows = sim.last, []
    for _ in range(80):
        obs = sim.step(scripted_steer(obs.lidar.sectors))
        rows.append(obs.lidar.left[0])
    return np.array(rows)


@pytest.fixture(scope="module")
def tsk() -> TSK:
    return TSK.uniform(np.random.default_rng(3))


def test_trace_matches_the_formulas(tsk, lidar_inputs):
    tr = firing_trace(tsk, lidar_inputs)
    t, r, n = len(lidar_inputs), tsk.n_rules, tsk.n_inputs
    assert tr.membership_degrees.shape == (t, r, n) and tr.firing_strengths.shape == (t, r)
    x = lidar_inputs[:, None, :]
    mu = np.exp(-(((x - tsk.centres) / tsk.widths) ** 2))  # eq. 2 with the square
    np.testing.assert_allclose(tr.membership_degrees, mu, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(tr.firing_strengths, mu.prod(axis=2), rtol=1e-10, atol=1e-300)
    np.testing.assert_allclose(tr.normalised_firing_strengths.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(tr.dominant_rule, tr.normalised_firing_strengths.argmax(axis=1))
    np.testing.assert_allclose(tr.outputs, tsk.output(lidar_inputs))
    json.dumps(tr.to_dict(), allow_nan=False)


def test_weighted_sum_check_passes_and_catches_a_wrong_trace(tsk, lidar_inputs):
    tr = firing_trace(tsk, lidar_inputs)
    ok = check_weighted_sum(tsk, tr)
    assert ok.ok and ok.max_abs_error < 1e-12 and ok.max_weight_sum_error < 1e-12
    assert ok.max_product_error < 1e-12
    bad = dataclasses.replace(tr, outputs=tr.outputs + np.where(np.arange(len(tr.outputs)) == 5, 1e-3, 0.0))
    result = check_weighted_sum(tsk, bad)
    assert not result.ok and result.max_abs_error == pytest.approx(1e-3, rel=1e-6)
    other = TSK.uniform(np.random.default_rng(99))
    assert not check_weighted_sum(other, tr).ok


def test_weighted_sum_check_under_underflow():
    tsk = TSK(centres=np.zeros((3, 4)), widths=np.full((3, 4), 0.1), consequents=[1.0, -2.0, 0.5])
    tr = firing_trace(tsk, np.full((4, 4), 10.0))  # every Phi_i underflows to 0
    res = check_weighted_sum(tsk, tr)
    assert res.underflow_steps == 4 and np.isnan(res.max_abs_error_raw) and res.ok


def test_rule_usage_adds_up(tsk, lidar_inputs):
    tr = firing_trace(tsk, lidar_inputs)
    use = rule_usage(tr)
    assert use.dominant_share.sum() == pytest.approx(1.0)
    assert use.mean_normalised_strength.sum() == pytest.approx(1.0)
    assert use.mean_contribution.sum() == pytest.approx(tr.outputs.mean())
    counts = np.array([(tr.dominant_rule == i).sum() for i in range(tsk.n_rules)])
    np.testing.assert_allclose(use.dominant_share, counts / len(tr.outputs))


@pytest.mark.parametrize("shoulders", [False, True])
def test_membership_curves(shoulders):
    tsk = TSK(
        centres=[[0.6, 2.1, -0.2, 4.5], [3.0, 1.0, 2.0, 0.5]],
        widths=[[1.2, 0.5, 0.3, 1.0], [0.4, 0.8, 0.6, 0.9]],
        consequents=[-0.3, 1.9],
        shoulders=shoulders,
    )
    c = membership_curves(tsk)
    assert c.mu.shape == (4, 2, 201) and c.x[0] == 0.0 and c.x[-1] == 10.0
    expected = np.exp(-(((c.x[None, None, :] - tsk.centres.T[:, :, None]) / tsk.widths.T[:, :, None]) ** 2))
    if shoulders:  # rule 1: S4 has the largest centre (mu = 1 above), S3 the smallest (mu = 1 below)
        expected[3, 0, c.x > 4.5] = 1.0
        expected[2, 0, c.x < -0.2] = 1.0
        expected[0, 1, c.x > 3.0] = 1.0
        expected[3, 1, c.x < 0.5] = 1.0
    np.testing.assert_allclose(c.mu, expected, rtol=1e-12)
    assert c.labels == (("S", "M", "VS", "H"), ("M", "S", "M", "S"))
    assert c.text[0][1] == "M(2.10, 0.50)"
    assert c.text[0][3] == "H(4.50, 1.00)" + (" or above" if shoulders else "")
    assert c.label_names["VS"] == "VeryShort"
    json.dumps(c.to_dict(), allow_nan=False)


def test_swarm_is_refused():
    swarm = TSK.uniform(np.random.default_rng(0), swarm_size=2)
    with pytest.raises(ValueError, match="swarm"):
        firing_trace(swarm, np.ones((2, 4)))

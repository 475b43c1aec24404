"""The sampled distance field against the exact clearance it samples (``World.clearance``)."""

from __future__ import annotations

import numpy as np
import pytest

from sim2d.distance_field import OUTSIDE, DistanceField
from sim2d.generate import random_world
from sim2d.world import load_world


@pytest.mark.parametrize("world", [load_world("train_cross"), random_world(900_004)], ids=lambda w: w.name)
def test_the_field_is_the_exact_clearance_at_its_nodes_and_close_between(world) -> None:
    field = DistanceField(world, resolution=0.05)
    j, i = np.meshgrid(np.arange(0, field.ny, 7), np.arange(0, field.nx, 7), indexing="ij")
    nodes = np.c_[field.x0 + i.ravel() * field.resolution, field.y0 + j.ravel() * field.resolution]
    inner = (i.ravel() < field.nx - 1) & (j.ravel() < field.ny - 1)  # the last node row has no cell to its right
    np.testing.assert_allclose(field(nodes[inner]), world.clearance(nodes[inner]), atol=1e-12)
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = world.bounds
    pts = np.c_[rng.uniform(x0, x1, 4000), rng.uniform(y0, y1, 4000)]
    err = np.abs(field(pts) - world.clearance(pts))
    # the clearance is 1-Lipschitz: bilinear interpolation is off by at most a cell's half diagonal
    assert err.max() <= field.resolution / np.sqrt(2) + 1e-12
    assert np.median(err) < 0.1 * field.resolution  # and much closer away from the medial lines


def test_a_point_off_the_grid_reads_outside_and_bad_settings_are_refused() -> None:
    w = load_world("train")
    field = DistanceField(w, resolution=0.1)
    x0, y0, x1, y1 = w.bounds
    assert field(np.array([[x0 - 5.0, y0], [x1 + 5.0, y1]])).tolist() == [OUTSIDE, OUTSIDE]
    with pytest.raises(ValueError, match="resolution"):
        DistanceField(w, resolution=0.0)
    with pytest.raises(ValueError, match="margin"):
        DistanceField(w, margin=-1.0)

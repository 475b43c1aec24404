"""The on-policy CNN measures against a step-by-step count by hand."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim2d.config import LidarConfig
from sim2d.sensors import read_lidar
from sim2d.starts import wall_poses
from sim2d.world import load_world
from xfuzzy.control.on_policy import EDGE_BAND_DEG, FAR_WALL_BAND, edge_calls, on_policy_accuracy

SENTINEL = 10.0
READINGS = st.one_of(st.just(SENTINEL), st.floats(0.0, 2.999, allow_nan=False))
# eq. 9 clips an in-range regression to the lidar's range: the CNN can read exactly 3.0, the lidar not
EQ9 = st.one_of(READINGS, st.just(3.0))
# one step: the CNN's four readings, the lidar's, and whether each sector is at an edge
STEP = st.tuples(
    st.lists(EQ9, min_size=4, max_size=4),
    st.lists(READINGS, min_size=4, max_size=4),
    st.lists(st.booleans(), min_size=4, max_size=4),
)


def by_hand(est: list[list[float]], lid: list[list[float]], edge: list[list[bool]], max_range: float) -> dict:
    out: dict[str, list] = {
        "agreement": [],
        "far_disagreements": [],
        "saturated_mae": [],
        "at_range_end": [],
        "in_range_mae": [],
        "edge_share": [],
        "edge_disagreements": [],
        "agreement_off_edge": [],
    }
    for j in range(len(est[0])):
        agree = differ = far = at_edge = differ_at_edge = off = agree_off = 0
        sat, both, at_end = 0.0, [], 0
        for e_row, t_row, edge_row in zip(est, lid, edge, strict=True):
            e, t = e_row[j], t_row[j]
            e_in, t_in = e != SENTINEL, t != SENTINEL  # the CNN's call: eq. 9 gave no sentinel
            at_end += e == max_range
            at_edge += edge_row[j]
            if not edge_row[j]:
                off += 1
                agree_off += e_in == t_in
            if e_in == t_in:
                agree += 1
            else:
                differ += 1
                differ_at_edge += edge_row[j]
                if t_in and t >= max_range - FAR_WALL_BAND:
                    far += 1
            if e_in and t_in:
                both.append(abs(e - t))
            sat += abs(min(e, max_range) - min(t, max_range))
        out["agreement"].append(agree / len(est))
        out["far_disagreements"].append(far / differ if differ else None)
        out["saturated_mae"].append(sat / len(est))
        out["at_range_end"].append(at_end / len(est))
        out["in_range_mae"].append(sum(both) / len(both) if both else None)
        out["edge_share"].append(at_edge / len(est))
        out["edge_disagreements"].append(differ_at_edge / differ if differ else None)
        out["agreement_off_edge"].append(agree_off / off if off else None)
    return out


@settings(max_examples=60, deadline=None)
@given(st.lists(STEP, min_size=1, max_size=12))
def test_on_policy_accuracy_equals_a_count_by_hand(rows):
    est = [list(e) for e, _, _ in rows]
    lid = [list(t) for _, t, _ in rows]
    edge = [list(b) for _, _, b in rows]
    got = on_policy_accuracy(np.array(est), np.array(lid), 3.0, np.array(edge))
    want = by_hand(est, lid, edge, 3.0)
    assert got["steps"] == len(rows)
    for key, values in want.items():
        for g, w in zip(got[key], values, strict=True):
            assert (g is None) == (w is None), key
            if w is not None:
                assert abs(g - w) < 1e-9, key


def test_the_in_out_call_is_the_classifiers_as_in_the_offline_test_split():
    # eq. 9 on a multi-task head: a positive logit with a regression of 3.4 m reads 3.0 m (clipped);
    # the on-policy call must be the classifier's own, the one the offline test split scores
    torch = pytest.importorskip("torch")
    from xfuzzy.vision.models import CNNConfig, combine_eq9

    rng = np.random.default_rng(0)
    reg = torch.tensor(rng.uniform(0.0, 4.5, (200, 4)), dtype=torch.float32)
    logits = torch.tensor(rng.normal(0.0, 2.0, (200, 4)), dtype=torch.float32)
    lidar = np.where(rng.random((200, 4)) < 0.5, rng.uniform(0.0, 2.99, (200, 4)), SENTINEL)
    eq9 = combine_eq9(reg, logits, CNNConfig()).numpy()
    assert (eq9 == 3.0).any()  # the case the call must not drop
    got = on_policy_accuracy(eq9, lidar, 3.0)
    classifier = (logits.numpy() > 0) == (lidar < 3.0)
    assert np.allclose(got["agreement"], classifier.mean(axis=0))
    assert np.allclose(got["at_range_end"], ((logits.numpy() > 0) & (reg.numpy() >= 3.0)).mean(axis=0))


def test_a_far_miss_costs_what_the_saturated_rules_read():
    # the CNN calls a wall at 2.6 m out of range (the sentinel): one disagreement, at a far wall;
    # the rules read 3 m for 2.6 m, an error of 0.4 m on that step
    got = on_policy_accuracy(np.array([[SENTINEL], [1.0]]), np.array([[2.6], [1.2]]), 3.0)
    assert got["agreement"] == [0.5] and got["far_disagreements"] == [1.0]
    assert abs(got["saturated_mae"][0] - (0.4 + 0.2) / 2) < 1e-12
    near = on_policy_accuracy(np.array([[SENTINEL]]), np.array([[1.5]]), 3.0)
    assert near["far_disagreements"] == [0.0] and abs(near["saturated_mae"][0] - 1.5) < 1e-12


def test_without_edges_there_are_no_edge_figures_and_a_wrong_shape_is_refused():
    got = on_policy_accuracy(np.array([[1.0]]), np.array([[1.2]]), 3.0)
    assert "edge_share" not in got
    try:
        on_policy_accuracy(np.array([[1.0]]), np.array([[1.2]]), 3.0, np.zeros((2, 1), bool))
    except ValueError as e:
        assert "edge" in str(e)
    else:
        raise AssertionError("a mis-shaped edge mask was accepted")


def test_edge_calls_equal_the_lidar_with_its_sector_edges_moved():
    # the reference: the lidar's own sector reduction (read_lidar) with sector j widened, then
    # narrowed, by the band; a step is at an edge exactly when those two calls differ
    world = load_world("train")
    lidar = LidarConfig()
    poses = wall_poses(world, 400, 5, clearance=(0.6, 2.5), heading_noise_deg=60.0)
    got = edge_calls(read_lidar(poses, world.segments, lidar).ranges, lidar)
    k = round(EDGE_BAND_DEG)  # one beam per degree
    assert got.any(axis=0)[1:].all(), "the poses never put a wall edge at S2..S4's edges: a test that cannot fail"
    for j in range(4):
        edges = list(lidar.sector_edges)
        wide, narrow = edges.copy(), edges.copy()
        if j > 0:  # S1's outer edge is the end of the field of view: it stays
            wide[j], narrow[j] = edges[j] - k, edges[j] + k
        wide[j + 1], narrow[j + 1] = edges[j + 1] + k, edges[j + 1] - k
        calls = [
            read_lidar(poses, world.segments, LidarConfig(sector_edges=tuple(e))).in_range[:, j] for e in (wide, narrow)
        ]
        assert np.array_equal(got[:, j], calls[0] != calls[1]), j


def test_edge_calls_of_one_side_move_only_that_edge():
    # the same reference with only the left (lower beam index) or the right edge of sector j moved
    world = load_world("train_cross")
    lidar = LidarConfig()
    poses = wall_poses(world, 400, 6, clearance=(0.6, 2.5), heading_noise_deg=60.0)
    ranges = read_lidar(poses, world.segments, lidar).ranges
    both = edge_calls(ranges, lidar)
    k = round(EDGE_BAND_DEG)
    sides = {side: edge_calls(ranges, lidar, side=side) for side in ("left", "right")}
    assert (sides["left"] | sides["right"])[:, 1:].any(axis=0).all()
    for side, got in sides.items():
        i = 0 if side == "left" else 1
        for j in range(4):
            edges = list(lidar.sector_edges)
            wide, narrow = edges.copy(), edges.copy()
            e = j + i
            if 0 < edges[e] < lidar.n_beams:
                wide[e], narrow[e] = edges[e] + (k if i else -k), edges[e] - (k if i else -k)
            calls = [
                read_lidar(poses, world.segments, LidarConfig(sector_edges=tuple(x))).in_range[:, j]
                for x in (wide, narrow)
            ]
            assert np.array_equal(got[:, j], calls[0] != calls[1]), (side, j)
    # a step at the edges of a sector (both moved) is at its left edge or at its right one
    assert ((sides["left"] | sides["right"]) >= both).all()
    with pytest.raises(ValueError, match="side: expected 'both', 'left' or 'right'"):
        edge_calls(ranges, lidar, side="middle")


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(STEP, st.lists(st.booleans(), min_size=4, max_size=4)), min_size=1, max_size=12))
def test_side_disagreements_are_each_masks_share_of_the_misses(rows):
    est = np.array([e for (e, _, _), _ in rows])
    lid = np.array([t for (_, t, _), _ in rows])
    sides = {"left": np.array([b for (_, _, b), _ in rows]), "right": np.array([b for _, b in rows])}
    got = on_policy_accuracy(est, lid, 3.0, sides=sides)
    for j in range(4):
        misses = [i for i in range(len(rows)) if (est[i, j] != SENTINEL) != (lid[i, j] != SENTINEL)]
        assert got["disagreements"][j] == len(misses)
        for name, mask in sides.items():
            want = sum(bool(mask[i, j]) for i in misses) / len(misses) if misses else None
            g = got["side_disagreements"][name][j]
            assert (g is None) == (want is None) and (want is None or abs(g - want) < 1e-12), (name, j)
    with pytest.raises(ValueError, match=r"sides\['left'\]: expected the estimate's shape"):
        on_policy_accuracy(est, lid, 3.0, sides={"left": np.zeros((len(rows) + 1, 4), bool)})


def _recorded_run(world, n: int) -> object:
    """A RolloutResult of one robot over ``n`` wall-side poses, its "own CNN" reading the lidar."""
    from xfuzzy.control.rollout import RolloutResult

    poses = wall_poses(world, n + 1, 3, clearance=(0.6, 2.5), heading_noise_deg=40.0)
    lidar = read_lidar(poses[:n], world.segments, LidarConfig())
    truth = np.where(lidar.in_range, lidar.sectors, SENTINEL)[:, :4]
    one = np.zeros((1, 1))
    return RolloutResult(
        raw=np.zeros((1, 1, 3)), normalised=np.zeros((1, 1, 3)), steps=np.full((1, 1), n), collision=one > 0,
        lost_wall=one > 0, coverage=one, swing_rate=one, mean_abs_change=one, following=one,
        rule_counts=np.zeros((1, 1, 10)), pressure=one + 1,
        poses=poses[:, None], sensor=truth[:, None], truth=truth[:, None],
    )  # fmt: skip


def test_replay_renders_each_estimators_own_camera_at_the_recorded_poses():
    from dataclasses import replace

    from sim2d.camera import Camera
    from sim2d.config import CameraConfig
    from xfuzzy.control.on_policy import replay_on_policy

    world = load_world("train")
    res = _recorded_run(world, 24)
    wide = replace(CameraConfig(), fov_deg=100.0, yaw_deg=44.0)
    seen: dict[str, list[np.ndarray]] = {"plain": [], "wide": []}

    def reader(name: str):
        def read(images: np.ndarray) -> np.ndarray:
            seen[name].append(images.copy())
            return np.full((len(images), 4), 1.0)

        return read

    got = replay_on_policy(
        {"plain": reader("plain"), "wide": reader("wide")}, world, CameraConfig(), res, every=4, batch=4,
        cameras={"wide": wide},
    )  # fmt: skip
    poses = res.poses[0:24:4, 0]
    for name, cam in (("plain", CameraConfig()), ("wide", wide)):
        assert np.array_equal(np.concatenate(seen[name]), Camera(world, cam).render(poses)), name
    assert not np.array_equal(np.concatenate(seen["plain"]), np.concatenate(seen["wide"]))
    assert got["wide"]["camera"] == {"fov_deg": 100.0, "yaw_deg": 44.0} and "camera" not in got["plain"]
    # the recorded readings are the lidar's own: they agree everywhere; the constant 1 m does not
    assert got["recorded"]["agreement"] == [1.0] * 4 and got["recorded"]["disagreements"] == [0] * 4
    truth_in = res.truth[0:24:4, 0] < 3.0
    assert got["plain"]["disagreements"] == [int(v) for v in (~truth_in).sum(axis=0)]
    with pytest.raises(ValueError, match="cameras: no estimator named 'other'"):
        replay_on_policy({"plain": reader("plain")}, world, CameraConfig(), res, cameras={"other": wide})

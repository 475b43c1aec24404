"""The lidar with its eight sectors, the auxiliary training sensor SN1..SN4, and the failure check.

All functions take N poses at once; a single robot is N = 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim2d.config import AuxSensorConfig, FailureConfig, LidarConfig
from sim2d.raycast import cast_rays, chunk_rays, rotated_directions


@dataclass(frozen=True)
class LidarReading:
    """One lidar scan of N robots.

    Attributes:
        ranges: (N, n_beams) metres, ``inf`` where a beam saw nothing within range.
        sectors: (N, 8) sector values: the closest beam of the sector, or the sentinel if none.
        in_range: (N, 8) whether each sector saw a wall within the lidar's range.
    """

    ranges: np.ndarray
    sectors: np.ndarray
    in_range: np.ndarray

    @property
    def left(self) -> np.ndarray:
        """S1..S4, the left sectors the controller reads, (N, 4)."""
        return self.sectors[:, :4]


def _cast(poses: np.ndarray, rel_angles: np.ndarray, segments: np.ndarray, max_range: float) -> np.ndarray:
    """Ranges (N, B) of B beams at ``rel_angles`` on N robots (``inf`` beyond ``max_range``).

    Robots go in groups small enough that no temporary outgrows the ray caster's chunk, so no
    (N * B)-sized array is allocated (fresh large allocations are page-faulted on every step).
    """
    b = len(rel_angles)
    out = np.empty((len(poses), b))
    group = max(1, chunk_rays(len(segments)) // b)
    for s in range(0, len(poses), group):
        p = poses[s : s + group]
        origins = np.repeat(p[:, :2], b, axis=0)  # (n*B, 2)
        dirs = rotated_directions(p[:, 2], rel_angles)
        dist, _ = cast_rays(origins, None, segments, max_range, dirs=dirs, with_segment=False)
        out[s : s + group] = dist.reshape(len(p), b)
    return out


def sector_values(ranges: np.ndarray, cfg: LidarConfig) -> tuple[np.ndarray, np.ndarray]:
    """Sector minimum of beam ranges (N, n_beams) -> (values, in_range), each (N, n_sectors)."""
    mins = np.minimum.reduceat(ranges, np.asarray(cfg.sector_edges[:-1]), axis=1)
    in_range = mins <= cfg.max_range
    return np.where(in_range, mins, cfg.sentinel), in_range


def read_lidar(poses: np.ndarray, segments: np.ndarray, cfg: LidarConfig) -> LidarReading:
    """Scan N robots at poses (N, 3) against wall segments (S, 4)."""
    poses = np.atleast_2d(poses)
    ranges = _cast(poses, cfg.beam_angles, segments, cfg.max_range)
    sectors, in_range = sector_values(ranges, cfg)
    return LidarReading(ranges, sectors, in_range)


def read_aux(poses: np.ndarray, segments: np.ndarray, cfg: AuxSensorConfig) -> np.ndarray:
    """SN1..SN4 for N robots, (N, 4) metres; a beam with no return reads ``cfg.max_range``."""
    poses = np.atleast_2d(poses)
    return np.minimum(_cast(poses, cfg.angles, segments, cfg.max_range), cfg.max_range)


@dataclass(frozen=True)
class Failure:
    """Why each of N robots failed at this step (both False: still running)."""

    collision: np.ndarray  # (N,) too close to a wall, or touched one
    lost_wall: np.ndarray  # (N,) S1 farther than the threshold (or out of range)

    @property
    def any(self) -> np.ndarray:
        return np.asarray(self.collision | self.lost_wall)


def check_failure(sectors: np.ndarray, contact: np.ndarray, cfg: FailureConfig) -> Failure:
    """Apply the documented thresholds of :class:`FailureConfig` to sector values (N, 8)."""
    collision = (sectors.min(axis=1) < cfg.collision_distance) | np.asarray(contact, dtype=bool)
    lost = sectors[:, 0] > cfg.lost_distance
    return Failure(collision, lost)

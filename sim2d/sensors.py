"""The lidar with its eight sectors, the auxiliary training sensor SN1..SN4, and the failure check.

All functions take N poses at once; a single robot is N = 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim2d.config import AuxSensorConfig, FailureConfig, LidarConfig
from sim2d.raycast import BeamCaster, Walls, as_walls, cast_beams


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


def sector_values(
    ranges: np.ndarray, cfg: LidarConfig, starts: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Sector minimum of beam ranges (N, n_beams) -> (values, in_range), each (N, n_sectors).

    ``starts``: the first beam of each sector, ``cfg.sector_edges[:-1]`` (pass it to save building it).
    """
    first = np.asarray(cfg.sector_edges[:-1]) if starts is None else starts
    mins = np.minimum.reduceat(ranges, first, axis=1)
    in_range = mins <= cfg.max_range
    return np.where(in_range, mins, cfg.sentinel), in_range


def read_lidar(
    poses: np.ndarray, segments: np.ndarray | Walls, cfg: LidarConfig, *, backend: str | None = None
) -> LidarReading:
    """Scan N robots at poses (N, 3) against wall segments (S, 4) (or :class:`~sim2d.raycast.Walls`).

    ``backend`` picks the ray caster (:func:`sim2d.raycast.cast_beams`); both give the same ranges.
    """
    poses = np.atleast_2d(poses)
    ranges = cast_beams(poses, cfg.beam_angles, segments, cfg.max_range, backend=backend)
    sectors, in_range = sector_values(ranges, cfg)
    return LidarReading(ranges, sectors, in_range)


def read_aux(
    poses: np.ndarray, segments: np.ndarray | Walls, cfg: AuxSensorConfig, *, backend: str | None = None
) -> np.ndarray:
    """SN1..SN4 for N robots, (N, 4) metres; a beam with no return reads ``cfg.max_range``."""
    poses = np.atleast_2d(poses)
    return np.minimum(cast_beams(poses, cfg.angles, segments, cfg.max_range, backend=backend), cfg.max_range)


class Sensors:
    """The lidar and the auxiliary sensor of robots in one world, prepared once (what :class:`BatchSim`
    reads every step); :func:`read_lidar` and :func:`read_aux` give the same values.

    >>> from sim2d.config import SimConfig
    >>> from sim2d.world import load_world
    >>> cfg = SimConfig()
    >>> s = Sensors(load_world("train").segments, cfg.lidar, cfg.aux)
    >>> s.lidar(np.array([[1.0, 1.0, 0.0]])).sectors.shape, s.aux(np.array([[1.0, 1.0, 0.0]])).shape
    ((1, 8), (1, 4))
    """

    def __init__(
        self,
        segments: np.ndarray | Walls,
        lidar: LidarConfig,
        aux: AuxSensorConfig,
        backend: str | None = None,
    ) -> None:
        walls = as_walls(segments)
        self.lidar_cfg, self.aux_cfg = lidar, aux
        self._lidar = BeamCaster(lidar.beam_angles, walls, lidar.max_range, backend)
        self._aux = BeamCaster(aux.angles, walls, aux.max_range, backend)
        self.backend = self._lidar.backend
        self._starts = np.asarray(lidar.sector_edges[:-1])

    def lidar(self, poses: np.ndarray) -> LidarReading:
        ranges = self._lidar(np.atleast_2d(poses))
        sectors, in_range = sector_values(ranges, self.lidar_cfg, self._starts)
        return LidarReading(ranges, sectors, in_range)

    def aux(self, poses: np.ndarray) -> np.ndarray:
        return np.minimum(self._aux(np.atleast_2d(poses)), self.aux_cfg.max_range)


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

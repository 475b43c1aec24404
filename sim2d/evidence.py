"""Ground-truth evidence: which camera pixels show the wall points that each lidar sector measured.

Pure geometry, from the same rays the lidar and the camera cast (never from the image). For a pose
and a left sector S_k (beams ``lidar.sector_edges[k] .. [k+1]``), an image column is *evidence* for
S_k when it shows a wall point hit by one of the sector's in-range beams:

- the column's own ray (the camera's, through the column centre) hits a wall at a point ``q`` whose
  bearing from the lidar lies in the 1-beam-wide angular cell of a beam ``b`` of S_k, beam ``b``
  is in range, ``q`` is within the lidar's ``max_range``, and ``q`` lies on the wall segment ``b``
  hit (or, at a corner, as far from the lidar as ``b``'s hit, within 5 %); or
- an in-range beam of S_k projects into the column (its hit point seen from the lens falls inside
  the column's angular extent) and the column's ray shows that point: the same wall segment, or
  the same depth within 5 % (not hidden behind a nearer wall, not missed past a wall's end).

The first rule tiles the sector's field without gaps (columns are 0.9-1.8 degrees wide, beams 1
degree); the second makes sure every visible in-range beam contributes its column. In an evidence
column the **face** mask holds the rows that show the wall (row centre in ``[top, foot)``, exactly
the camera's own wall rows) and the **foot** band the rows whose centre lies within ``foot_band``
pixels of the foot line (where the wall meets the floor, the depth cue: its row is
``cy + f h / depth``). A sector out of range, or whose hit points all lie outside the camera's view
or are hidden, has empty masks.

Masks are computed at the output image size (the camera's ``supersample`` is ignored: the masks
describe the pixel centres of the delivered frames).

>>> from sim2d.world import load_world
>>> m = evidence_masks(load_world("train"), np.array([[1.0, 1.0, 0.0]]))
>>> m.face.shape, m.foot.shape, m.columns.shape
((1, 4, 64, 64), (1, 4, 64, 64), (1, 4, 64))
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from sim2d.camera import Camera
from sim2d.config import CameraConfig, LidarConfig
from sim2d.raycast import cast_beams, cast_rays, rotated_directions
from sim2d.world import World

#: Half-height of the foot band in pixels (rows within this of the foot line).
FOOT_BAND: float = 2.0
#: A column shows a beam's hit point when it shows the same wall segment, or a point whose distance
#: differs from the beam's range by at most this share (a corner where two segments meet).
_SAME_POINT_TOL = 0.05


@dataclass(frozen=True, eq=False)
class EvidenceMasks:
    """Evidence masks of N frames for the K left sectors.

    Attributes:
        face: (N, K, H, W) bool, the wall pixels of the evidence columns.
        foot: (N, K, H, W) bool, the foot band of the evidence columns.
        top: (N, K, H, W) bool, the band of the same height around the wall's top edge (the skyline):
            not evidence of the distance by itself (wall heights differ), a diagnostic of what a
            network reads.
        columns: (N, K, W) bool, the evidence columns.
        in_range: (N, K) bool, the lidar's in-range flag of each sector.
        in_view: (N, K) bool, at least one in-range beam's hit point lies in the camera's horizontal
            field of view (hidden or not).
        ranges: (N, B) beam ranges of the left sectors' beams (m, ``inf`` out of range).
        hit_columns: (N, B) continuous column coordinate of each beam's hit point in the image
            (``nan`` out of range or behind the lens).
        hit_foot, hit_top: (N, B) continuous row of the hit point's foot and of its wall's top edge.
    """

    face: np.ndarray
    foot: np.ndarray
    top: np.ndarray
    columns: np.ndarray
    in_range: np.ndarray
    in_view: np.ndarray
    ranges: np.ndarray
    hit_columns: np.ndarray
    hit_foot: np.ndarray
    hit_top: np.ndarray

    @property
    def has_mask(self) -> np.ndarray:
        """(N, K) bool: the sector has at least one evidence pixel."""
        return np.asarray(self.face.any(axis=(2, 3)))


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.asarray((a + np.pi) % (2 * np.pi) - np.pi)


def evidence_masks(
    world: World,
    poses: np.ndarray,
    camera: CameraConfig | None = None,
    lidar: LidarConfig | None = None,
    *,
    sectors: int = 4,
    foot_band: float = FOOT_BAND,
) -> EvidenceMasks:
    """Evidence masks of robots at ``poses`` (N, 3) for the first ``sectors`` lidar sectors.

    Arguments:
        world: the world the frames were rendered in.
        poses: (N, 3) x, y (m), heading (rad).
        camera: the camera the frames came from (default :class:`CameraConfig`).
        lidar: the lidar whose sectors are explained (default :class:`LidarConfig`).
        sectors: how many sectors from the left (S1..S4 by default).
        foot_band: half-height of the foot band, pixels.
    """
    cam_cfg = dataclasses.replace(camera or CameraConfig(), supersample=1)
    lid = lidar or LidarConfig()
    if not 1 <= sectors <= lid.n_sectors:
        raise ValueError(f"sectors: expected 1..{lid.n_sectors}, got {sectors}")
    if not foot_band > 0:
        raise ValueError(f"foot_band: expected a positive number of pixels, got {foot_band}")
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    n = len(poses)
    cam = Camera(world, cam_cfg)
    h, w = cam_cfg.height, cam_cfg.width
    edges = np.asarray(lid.sector_edges[: sectors + 1])
    n_beams = int(edges[-1])
    beam_angles = lid.beam_angles[:n_beams]
    step = lid.fov / lid.n_beams
    beam_sector = np.searchsorted(edges, np.arange(n_beams), side="right") - 1  # (B,)

    ranges = cast_beams(poses, beam_angles, world.segments, lid.max_range)  # (N, B), the lidar's own
    dirs = rotated_directions(poses[:, 2], beam_angles)
    _, beam_seg = cast_rays(np.repeat(poses[:, :2], n_beams, axis=0), None, world.segments, lid.max_range, dirs=dirs)
    beam_seg = beam_seg.reshape(n, n_beams)  # (N, B) the wall each beam hits (for its top edge)
    beam_in = np.isfinite(ranges)
    in_range = np.stack([beam_in[:, edges[k] : edges[k + 1]].any(axis=1) for k in range(sectors)], axis=1)

    cols = cam.wall_columns(poses)  # (N, W) each, aim (N,), xy (N, 2)
    lens, aim = cols["xy"], cols["aim"]
    origin, heading = poses[:, :2], poses[:, 2]

    # Rule 1: the wall point each column shows, by bearing from the lidar, falls in an in-range beam's cell.
    ray = aim[:, None] + cam.col_angles[None, :]  # (N, W) world angle of each column ray
    dist = cols["distance"]
    hit_col = np.isfinite(dist)
    safe = np.where(hit_col, dist, 0.0)
    qx = lens[:, 0:1] + safe * np.cos(ray)
    qy = lens[:, 1:2] + safe * np.sin(ray)
    rel = _wrap(np.arctan2(qy - origin[:, 1:2], qx - origin[:, 0:1]) - heading[:, None])  # (N, W)
    q_range = np.hypot(qx - origin[:, 0:1], qy - origin[:, 1:2])
    cell = np.floor((lid.fov / 2 - rel) / step).astype(np.int64)  # beam index whose cell holds q
    ok = hit_col & (cell >= 0) & (cell < n_beams) & (q_range <= lid.max_range)
    cell_c = np.clip(cell, 0, n_beams - 1)
    ok &= np.take_along_axis(beam_in, cell_c, axis=1)
    # ... and shows that beam's wall (same segment) or a point as far as the beam's hit (corners).
    cell_range = np.take_along_axis(np.where(beam_in, ranges, np.inf), cell_c, axis=1)
    same = cols["segment"] == np.take_along_axis(beam_seg, cell_c, axis=1)
    ok &= same | (np.abs(q_range - cell_range) <= _SAME_POINT_TOL * cell_range)
    columns = np.zeros((n, sectors, w), dtype=bool)
    rows_n, cols_w = np.nonzero(ok)
    columns[rows_n, beam_sector[cell_c[rows_n, cols_w]], cols_w] = True

    # Rule 2: each in-range beam's hit point, projected into the image.
    world_beam = heading[:, None] + beam_angles[None, :]  # (N, B)
    r = np.where(beam_in, ranges, 0.0)
    px = origin[:, 0:1] + r * np.cos(world_beam) - lens[:, 0:1]
    py = origin[:, 1:2] + r * np.sin(world_beam) - lens[:, 1:2]
    phi = _wrap(np.arctan2(py, px) - aim[:, None])  # (N, B) angle left of the aim
    seen_dist = np.hypot(px, py)
    half_fov = cam_cfg.fov / 2
    with np.errstate(invalid="ignore", divide="ignore"):
        depth = seen_dist * np.cos(phi)
        u = w / 2 - cam.f * np.tan(phi)
        front = beam_in & (np.abs(phi) < min(half_fov, math.pi / 2 - 1e-9)) & (depth > 0)
        u = np.where(front, u, np.nan)
        foot_row = np.where(front, cam.cy + cam.f * cam_cfg.mount_height / depth, np.nan)
        above = np.where(beam_seg >= 0, cam.wall_top_height[np.maximum(beam_seg, 0)], 0.0)
        top_row = np.where(front, cam.cy - cam.f * above / depth, np.nan)
    col_idx = np.floor(np.nan_to_num(u, nan=-1.0)).astype(np.int64)
    inside = front & (col_idx >= 0) & (col_idx < w)
    col_c = np.clip(col_idx, 0, w - 1)
    reach = np.take_along_axis(dist * cam.col_cos[None, :], col_c, axis=1)  # the column's depth
    col_seg = np.take_along_axis(cols["segment"], col_c, axis=1)
    visible = inside & ((col_seg == beam_seg) | (np.abs(reach - depth) <= _SAME_POINT_TOL * depth))
    bn, bb = np.nonzero(visible)
    columns[bn, beam_sector[bb], col_c[bn, bb]] = True
    in_view = np.zeros((n, sectors), dtype=bool)
    np.logical_or.at(in_view, (np.nonzero(inside)[0], beam_sector[np.nonzero(inside)[1]]), True)

    # Rows of each evidence column: the camera's wall rows and the foot band.
    centres = np.arange(h) + 0.5
    top, foot = cols["top"][:, None, :], cols["foot"][:, None, :]  # (N, 1, W)
    wall_rows = (centres[None, :, None] >= top) & (centres[None, :, None] < foot) & hit_col[:, None, :]
    band = (np.abs(centres[None, :, None] - foot) < foot_band) & hit_col[:, None, :]
    top_band = (np.abs(centres[None, :, None] - top) < foot_band) & hit_col[:, None, :]
    face = columns[:, :, None, :] & wall_rows[:, None, :, :]
    foot_mask = columns[:, :, None, :] & band[:, None, :, :]
    return EvidenceMasks(
        face=face,
        foot=foot_mask,
        top=columns[:, :, None, :] & top_band[:, None, :, :],
        columns=columns,
        in_range=in_range,
        in_view=in_view,
        ranges=ranges,
        hit_columns=u,
        hit_foot=foot_row,
        hit_top=top_row,
    )

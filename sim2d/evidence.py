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
        hit_foot: (N, B) continuous row of the hit point's foot (where its wall meets the floor).
        hit_top: (N, B) continuous row of the top edge of the hit point's wall.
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


def _lidar_hits(world: World, poses: np.ndarray, lid: LidarConfig, n_beams: int) -> tuple[np.ndarray, np.ndarray]:
    """Ranges (N, B) of the first ``n_beams`` beams (the lidar's own caster) and the segment each hits."""
    angles = lid.beam_angles[:n_beams]
    ranges = cast_beams(poses, angles, world.segments, lid.max_range)
    dirs = rotated_directions(poses[:, 2], angles)
    _, seg = cast_rays(np.repeat(poses[:, :2], n_beams, axis=0), None, world.segments, lid.max_range, dirs=dirs)
    return ranges, seg.reshape(len(poses), n_beams)


def _cell_beams(
    cam: Camera, cols: dict[str, np.ndarray], poses: np.ndarray, lid: LidarConfig, ranges: np.ndarray, seg: np.ndarray
) -> np.ndarray:
    """Rule 1: per column (N, W), the in-range beam whose cell holds the wall point the column shows
    (on that beam's wall, or as far as its hit), else -1."""
    n_beams = ranges.shape[1]
    beam_in = np.isfinite(ranges)
    origin, heading = poses[:, :2], poses[:, 2]
    ray = cols["aim"][:, None] + cam.col_angles[None, :]  # (N, W) world angle of each column ray
    hit_col = np.isfinite(cols["distance"])
    safe = np.where(hit_col, cols["distance"], 0.0)
    qx = cols["xy"][:, 0:1] + safe * np.cos(ray) - origin[:, 0:1]
    qy = cols["xy"][:, 1:2] + safe * np.sin(ray) - origin[:, 1:2]
    rel = _wrap(np.arctan2(qy, qx) - heading[:, None])  # bearing from the lidar, left of the heading
    q_range = np.hypot(qx, qy)
    cell = np.floor((lid.fov / 2 - rel) / (lid.fov / lid.n_beams)).astype(np.int64)
    ok = hit_col & (cell >= 0) & (cell < n_beams) & (q_range <= lid.max_range)
    cell = np.clip(cell, 0, n_beams - 1)
    ok &= np.take_along_axis(beam_in, cell, axis=1)
    cell_range = np.take_along_axis(np.where(beam_in, ranges, np.inf), cell, axis=1)
    same = cols["segment"] == np.take_along_axis(seg, cell, axis=1)
    ok &= same | (np.abs(q_range - cell_range) <= _SAME_POINT_TOL * cell_range)
    return np.where(ok, cell, -1)


def _projected_hits(
    cam: Camera, cols: dict[str, np.ndarray], poses: np.ndarray, angles: np.ndarray, ranges: np.ndarray, seg: np.ndarray
) -> dict[str, np.ndarray]:
    """Rule 2: each beam's hit point in the image, (N, B) each: continuous column ``u``, ``foot`` and
    ``top`` rows (NaN out of range or behind), ``inside`` the view, the ``column`` it falls in and
    whether that column shows it (``visible``)."""
    cfg = cam.cfg
    beam_in = np.isfinite(ranges)
    world_beam = poses[:, 2:3] + angles[None, :]
    r = np.where(beam_in, ranges, 0.0)
    px = poses[:, 0:1] + r * np.cos(world_beam) - cols["xy"][:, 0:1]
    py = poses[:, 1:2] + r * np.sin(world_beam) - cols["xy"][:, 1:2]
    phi = _wrap(np.arctan2(py, px) - cols["aim"][:, None])  # (N, B) angle left of the aim
    with np.errstate(invalid="ignore", divide="ignore"):
        depth = np.hypot(px, py) * np.cos(phi)
        front = beam_in & (np.abs(phi) < min(cfg.fov / 2, math.pi / 2 - 1e-9)) & (depth > 0)
        u = np.where(front, cfg.width / 2 - cam.f * np.tan(phi), np.nan)
        foot = np.where(front, cam.cy + cam.fy * cfg.mount_height / depth, np.nan)
        above = np.where(seg >= 0, cam.wall_top_height[np.maximum(seg, 0)], 0.0)
        top = np.where(front, cam.cy - cam.fy * above / depth, np.nan)
    col = np.floor(np.nan_to_num(u, nan=-1.0)).astype(np.int64)
    inside = front & (col >= 0) & (col < cfg.width)
    col = np.clip(col, 0, cfg.width - 1)
    reach = np.take_along_axis(cols["distance"] * cam.col_cos[None, :], col, axis=1)  # the column's depth
    col_seg = np.take_along_axis(cols["segment"], col, axis=1)
    visible = inside & ((col_seg == seg) | (np.abs(reach - depth) <= _SAME_POINT_TOL * depth))
    return {"u": u, "foot": foot, "top": top, "inside": inside, "column": col, "visible": visible}


def _row_bands(cols: dict[str, np.ndarray], height: int, band: float) -> tuple[np.ndarray, ...]:
    """(N, H, W) wall rows, foot band and top band of every column's wall."""
    centres = np.arange(height)[None, :, None] + 0.5
    top, foot = cols["top"][:, None, :], cols["foot"][:, None, :]  # (N, 1, W)
    hit = np.isfinite(cols["distance"])[:, None, :]
    wall = (centres >= top) & (centres < foot) & hit
    return wall, (np.abs(centres - foot) < band) & hit, (np.abs(centres - top) < band) & hit


# long: the signature and the docstring give each of its 6 parameters a line (19 lines); the body is 42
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

    Args:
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
    n, w = len(poses), cam_cfg.width
    cam = Camera(world, cam_cfg)
    edges = np.asarray(lid.sector_edges[: sectors + 1])
    n_beams = int(edges[-1])
    beam_sector = np.searchsorted(edges, np.arange(n_beams), side="right") - 1  # (B,)
    ranges, seg = _lidar_hits(world, poses, lid, n_beams)
    beam_in = np.isfinite(ranges)
    in_range = np.stack([beam_in[:, edges[k] : edges[k + 1]].any(axis=1) for k in range(sectors)], axis=1)
    cols = cam.wall_columns(poses)  # (N, W) each, aim (N,), xy (N, 2)

    columns = np.zeros((n, sectors, w), dtype=bool)
    cell = _cell_beams(cam, cols, poses, lid, ranges, seg)
    fn, fw = np.nonzero(cell >= 0)
    columns[fn, beam_sector[cell[fn, fw]], fw] = True
    hits = _projected_hits(cam, cols, poses, lid.beam_angles[:n_beams], ranges, seg)
    bn, bb = np.nonzero(hits["visible"])
    columns[bn, beam_sector[bb], hits["column"][bn, bb]] = True
    in_view = np.zeros((n, sectors), dtype=bool)
    vn, vb = np.nonzero(hits["inside"])
    in_view[vn, beam_sector[vb]] = True

    wall, foot, top = _row_bands(cols, cam_cfg.height, foot_band)
    sel = columns[:, :, None, :]
    return EvidenceMasks(
        face=sel & wall[:, None],
        foot=sel & foot[:, None],
        top=sel & top[:, None],
        columns=columns,
        in_range=in_range,
        in_view=in_view,
        ranges=ranges,
        hit_columns=hits["u"],
        hit_foot=hits["foot"],
        hit_top=hits["top"],
    )

"""Appearance randomisation: the same geometry drawn in other colours, tile sizes and light.

A CNN trained on one floor learns that floor: in a world whose tiles have other colours its distance
estimates break (measured in ``docs/method.md``, "Appearance randomisation"). Data collection can
therefore draw a :class:`Look` per episode from documented :class:`AppearanceRanges` (colours in
HSV: hue in degrees, saturation and value in [0, 1]):

========================  =====================  ==============================================
what                      range (default)        how
========================  =====================  ==============================================
floor tiles, hue          0-360 degrees          both tiles share hue and saturation
floor tiles, saturation   0-0.5
lighter tile, value       0.4-0.85
darker tile, value        0.45-0.8 x lighter     the contrast of the checker pattern
tile size                 0.35-0.75 m
walls, hue                0-360 degrees
walls, saturation         0-0.12                 near-white to lightly tinted
walls, value              0.8-1.0
sky, hue                  180-250 degrees        blue to violet
sky, saturation           0.15-0.6
sky, value                0.7-1.0
light azimuth             0-360 degrees          shading of the wall faces
ambient                   0.25-0.45              shade of a face turned away from the light
========================  =====================  ==============================================

A world file's own look (:meth:`Look.of`) is what every renderer uses unless told otherwise; the
shipped ``unseen_hex_green`` world lies outside these ranges on purpose (saturated floor, tinted
walls, an orange sky: :meth:`AppearanceRanges.outside` lists which).

>>> from sim2d.world import load_world
>>> w = load_world("train")
>>> look = AppearanceRanges().sample(np.random.default_rng(0))
>>> w2, cam = look.apply(w, CameraConfig())
>>> w2.segments.shape == w.segments.shape, AppearanceRanges().outside(Look.of(w, CameraConfig()))
(True, [])
"""

from __future__ import annotations

import colorsys
import dataclasses
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from sim2d.config import CameraConfig
from sim2d.world import World

RGB = tuple[int, int, int]

#: The fields of :meth:`Look.to_array`, in order.
LOOK_FIELDS: Final = (
    "floor0_r",
    "floor0_g",
    "floor0_b",
    "floor1_r",
    "floor1_g",
    "floor1_b",
    "tile_size",
    "wall_r",
    "wall_g",
    "wall_b",
    "sky_r",
    "sky_g",
    "sky_b",
    "light_azimuth_deg",
    "ambient",
)


def _rgb(h_deg: float, s: float, v: float) -> RGB:
    r, g, b = colorsys.hsv_to_rgb((h_deg % 360.0) / 360.0, s, v)
    return (round(r * 255), round(g * 255), round(b * 255))


def _hsv(rgb: RGB) -> tuple[float, float, float]:
    h, s, v = colorsys.rgb_to_hsv(*(c / 255.0 for c in rgb))
    return h * 360.0, s, v


@dataclass(frozen=True)
class Look:
    """Everything a renderer draws that is not geometry."""

    floor_colors: tuple[RGB, RGB]
    tile_size: float
    wall_color: RGB
    sky_color: RGB
    light_azimuth_deg: float
    ambient: float

    @classmethod
    def of(cls, world: World, camera: CameraConfig) -> Look:
        """The look a world file and a camera configuration give."""
        return cls(
            world.floor_colors,
            world.tile_size,
            world.wall_color,
            world.sky_color,
            camera.light_azimuth_deg,
            camera.ambient,
        )

    def apply(self, world: World, camera: CameraConfig) -> tuple[World, CameraConfig]:
        """The world and camera drawn with this look (the geometry and start poses unchanged)."""
        w = dataclasses.replace(
            world,
            floor_colors=self.floor_colors,
            tile_size=self.tile_size,
            wall_color=self.wall_color,
            sky_color=self.sky_color,
        )
        cam = dataclasses.replace(camera, light_azimuth_deg=self.light_azimuth_deg, ambient=self.ambient)
        return w, cam

    def to_array(self) -> np.ndarray:
        """The look as 15 float32 numbers (:data:`LOOK_FIELDS`), as data sets store it per frame."""
        floor0, floor1 = self.floor_colors
        values = [*floor0, *floor1, self.tile_size, *self.wall_color, *self.sky_color, self.light_azimuth_deg]
        return np.array([*values, self.ambient], dtype=np.float32)


@dataclass(frozen=True)
class AppearanceRanges:
    """The ranges a :class:`Look` is drawn from (see the module docstring's table)."""

    floor_hue_deg: tuple[float, float] = (0.0, 360.0)
    floor_saturation: tuple[float, float] = (0.0, 0.5)
    floor_value: tuple[float, float] = (0.4, 0.85)
    floor_contrast: tuple[float, float] = (0.45, 0.8)
    tile_size: tuple[float, float] = (0.35, 0.75)
    wall_hue_deg: tuple[float, float] = (0.0, 360.0)
    wall_saturation: tuple[float, float] = (0.0, 0.12)
    wall_value: tuple[float, float] = (0.8, 1.0)
    sky_hue_deg: tuple[float, float] = (180.0, 250.0)
    sky_saturation: tuple[float, float] = (0.15, 0.6)
    sky_value: tuple[float, float] = (0.7, 1.0)
    light_azimuth_deg: tuple[float, float] = (0.0, 360.0)
    ambient: tuple[float, float] = (0.25, 0.45)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            lo, hi = getattr(self, f.name)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise ValueError(f"appearance.{f.name}: expected a range (low, high) with low <= high, got {(lo, hi)}")
            unit = f.name.endswith(("saturation", "value", "contrast")) or f.name == "ambient"
            if unit and not 0.0 <= lo <= hi <= 1.0:
                raise ValueError(f"appearance.{f.name}: expected a range inside [0, 1], got {(lo, hi)}")
        if self.tile_size[0] <= 0:
            raise ValueError(f"appearance.tile_size: expected positive sizes, got {self.tile_size}")

    def sample(self, rng: np.random.Generator) -> Look:
        """One look drawn uniformly from the ranges."""

        def u(r: tuple[float, float]) -> float:
            return float(rng.uniform(r[0], r[1]))

        fh, fs, fv = u(self.floor_hue_deg), u(self.floor_saturation), u(self.floor_value)
        dark = fv * u(self.floor_contrast)
        return Look(
            floor_colors=(_rgb(fh, fs, fv), _rgb(fh, fs, dark)),
            tile_size=round(u(self.tile_size), 4),
            wall_color=_rgb(u(self.wall_hue_deg), u(self.wall_saturation), u(self.wall_value)),
            sky_color=_rgb(u(self.sky_hue_deg), u(self.sky_saturation), u(self.sky_value)),
            light_azimuth_deg=round(u(self.light_azimuth_deg), 3),
            ambient=round(u(self.ambient), 4),
        )

    def outside(self, look: Look, tol: float = 0.02) -> list[str]:
        """The ranges ``look`` lies outside of (empty: a look these ranges could give, within ``tol``
        in saturation / value and the rounding of colours to integers)."""
        out: list[str] = []

        def check(name: str, value: float, r: tuple[float, float], slack: float) -> None:
            if not r[0] - slack <= value <= r[1] + slack:
                out.append(name)

        def hue_in(h: float, r: tuple[float, float]) -> bool:
            return r[1] - r[0] >= 360.0 or r[0] - 2.0 <= h <= r[1] + 2.0 or r[0] - 2.0 <= h + 360.0 <= r[1] + 2.0

        (h0, s0, v0), (h1, s1, v1) = _hsv(look.floor_colors[0]), _hsv(look.floor_colors[1])
        if not (hue_in(h0, self.floor_hue_deg) and hue_in(h1, self.floor_hue_deg)):
            out.append("floor_hue_deg")
        # integer colours move a dark tile's saturation by a few hundredths: the lighter tile's counts
        check("floor_saturation", s0 if v0 >= v1 else s1, self.floor_saturation, tol)
        check("floor_value", max(v0, v1), self.floor_value, tol)
        check("floor_contrast", min(v0, v1) / max(max(v0, v1), 1e-9), self.floor_contrast, tol + 0.02)
        check("tile_size", look.tile_size, self.tile_size, 1e-6)
        wh, ws, wv = _hsv(look.wall_color)
        if ws > 0.05 and not hue_in(wh, self.wall_hue_deg):
            out.append("wall_hue_deg")
        check("wall_saturation", ws, self.wall_saturation, tol)
        check("wall_value", wv, self.wall_value, tol)
        sh, ss, sv = _hsv(look.sky_color)
        if not hue_in(sh, self.sky_hue_deg):
            out.append("sky_hue_deg")
        check("sky_saturation", ss, self.sky_saturation, tol)
        check("sky_value", sv, self.sky_value, tol)
        check("light_azimuth_deg", look.light_azimuth_deg % 360.0, self.light_azimuth_deg, 1e-6)
        check("ambient", look.ambient, self.ambient, 1e-6)
        return sorted(set(out))

    def to_dict(self) -> dict[str, Any]:
        return {f.name: list(getattr(self, f.name)) for f in dataclasses.fields(self)}

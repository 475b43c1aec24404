"""Physical and sensor constants of the simulated robot, defined once.

Every number here serves both the single-robot and the batched path. The defaults come from
the authors' lab controller (see ``docs/method.md``, "Deviations") where the paper is silent, and
from this project's own choice where the paper's numbers are inconsistent (documented per field).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

#: The default reading of an out-of-range lidar sector (eq. 9 of the paper uses 10).
SENTINEL = 10.0
#: Control steps of one episode (the paper's 2000), the default of every episode length: training and
#: verification rollouts (``xfuzzy.control``), evaluations and the gymnasium env's truncation. Each
#: of those takes its own length; nothing else reads this.
EPISODE_STEPS = 2000


@dataclass(frozen=True)
class RobotConfig:
    """A Pioneer-2-like differential-drive robot (SI units)."""

    wheel_radius: float = 0.0975  # m
    half_axle: float = 0.163  # m, half the distance between the wheels
    base_wheel_speed: float = 4.0  # rad/s, both wheels when the steering command is 0
    max_wheel_speed: float = 5.24  # rad/s, each wheel is clipped to +-this
    radius: float = 0.22  # m, the body is a disc (Pioneer 2 footprint is about 0.44 m x 0.38 m)
    mass: float = 9.0  # kg
    control_period: float = 0.05  # s between two steering commands (20 Hz)
    substeps: int = 1  # physics steps per control period (free motion is exact; 2.6 cm a step at top speed)

    @property
    def steer_gain(self) -> float:
        """Wheel-speed difference per unit of steering command: half_axle / wheel_radius."""
        return self.half_axle / self.wheel_radius

    @property
    def max_speed(self) -> float:
        """Top forward speed in m/s."""
        return self.max_wheel_speed * self.wheel_radius


@dataclass(frozen=True)
class LidarConfig:
    """The 180-degree front lidar and its eight sectors (beam 0 is the leftmost)."""

    n_beams: int = 180
    fov: float = math.pi  # rad, spread over the front half-plane
    max_range: float = 3.0  # m; a sector with no return closer than this is out of range
    sentinel: float = SENTINEL  # value an out-of-range sector reads
    # Sector boundaries in beam indices: S1..S4 on the left (S1 side-most), S5..S8 on the right.
    sector_edges: tuple[int, ...] = (0, 20, 50, 70, 90, 110, 130, 160, 180)

    @property
    def n_sectors(self) -> int:
        return len(self.sector_edges) - 1

    @property
    def beam_angles(self) -> np.ndarray:
        """Beam directions relative to the heading, rad, from +fov/2 (left) down to -fov/2."""
        step = self.fov / self.n_beams
        return self.fov / 2 - (np.arange(self.n_beams) + 0.5) * step


@dataclass(frozen=True)
class AuxSensorConfig:
    """The auxiliary training sensor SN1..SN4 (Fig. 1b): four beams on the left in mirrored pairs.

    SN1/SN3 and SN2/SN4 are mirrored about the left perpendicular, so both ratios of eq. 11 are 1
    when the robot runs parallel to a straight wall, and SN2 reads about the wall distance.
    """

    angles_deg: tuple[float, float, float, float] = (60.0, 75.0, 120.0, 105.0)
    max_range: float = 5.0  # m; a beam with no return reads this value

    @property
    def angles(self) -> np.ndarray:
        return np.deg2rad(np.asarray(self.angles_deg, dtype=float))


@dataclass(frozen=True)
class FailureConfig:
    """When an episode fails. The paper's 0.2 m / 5 m cannot both hold for a 0.44 m robot.

    Collision: the closest of all eight sectors is nearer than ``collision_distance`` (measured from
    the robot centre, so 0.5 m leaves 0.28 m between body and wall), or the body touched a wall.
    Lost the wall: the side sector S1 reads more than ``lost_distance`` (an out-of-range S1 reads the
    sentinel, so it always counts as lost).
    """

    collision_distance: float = 0.5  # m (lab controller: 0.5)
    lost_distance: float = 2.5  # m (lab: 3.5 with a longer lidar range, paper: 5)


#: The largest camera frame side, pixels (a file may not make a loader allocate gigabytes).
MAX_CAMERA_PIXELS = 4096
#: The largest camera supersample (16 x 16 rays per pixel at 4: rendering cost grows with its square).
MAX_SUPERSAMPLE = 4
#: The largest vertical zoom: at 4 a square frame 90 degrees wide sees 14 degrees up and down.
MAX_VERTICAL_ZOOM = 4.0
#: The widest horizontal field of view, degrees (a pinhole frame stretches its edges as 1/cos^2; it
#: never reaches a half plane).
MAX_FOV_DEG = 150.0


class CameraError(ValueError):
    """A camera setting out of its limits: ``field`` names the :class:`CameraConfig` field, ``problem``
    says what was expected; the message is ``"field: problem"``."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"{field}: {problem}")
        self.field, self.problem = field, problem


@dataclass(frozen=True)
class CameraConfig:
    """A pinhole camera on the robot, level with the floor (no pitch, so image columns are vertical).

    The default aim (45 degrees to the left, 90 degree field of view) puts the whole left quarter that
    S1..S4 cover inside the image; ``python experiments/camera_aim.py`` measures the alternatives.
    Every setting is checked here, once (:class:`CameraError`: sizes 1 to :data:`MAX_CAMERA_PIXELS`,
    supersample 1 to :data:`MAX_SUPERSAMPLE`, vertical zoom 1 to :data:`MAX_VERTICAL_ZOOM`, field of
    view up to :data:`MAX_FOV_DEG`); what a CNN needs of its camera on top (a square frame, a multiple
    of 16, S1..S4 in view) is :func:`xfuzzy.vision.config.check_cnn_camera`'s.

    >>> CameraConfig(supersample=8)
    Traceback (most recent call last):
    ...
    sim2d.config.CameraError: supersample: expected an integer from 1 to 4, got 8
    """

    width: int = 64  # pixels
    height: int = 64  # pixels
    fov_deg: float = 90.0  # horizontal field of view
    yaw_deg: float = 45.0  # aim relative to the heading, positive to the left
    mount_height: float = 0.3  # m above the floor
    forward_offset: float = 0.0  # m ahead of the robot centre
    light_azimuth_deg: float = 30.0  # direction the light comes from, world frame
    ambient: float = 0.3  # shade of a wall facing away from the light
    supersample: int = 1  # render at this multiple of the size and average down (anti-aliasing)
    vertical_zoom: float = 1.0  # rows' focal length over the columns' (1: square pixels; 2: half the vertical view)

    def __post_init__(self) -> None:
        for name in ("width", "height", "supersample"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                raise CameraError(name, f"expected a whole number, got {v!r:.40}")
        for name in ("fov_deg", "yaw_deg", "mount_height", "forward_offset", "light_azimuth_deg", "ambient"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                raise CameraError(name, f"expected a finite number, got {v!r:.40}")
        for name in ("width", "height"):
            if not 1 <= getattr(self, name) <= MAX_CAMERA_PIXELS:
                raise CameraError(name, f"expected 1 to {MAX_CAMERA_PIXELS} pixels, got {getattr(self, name)!r}")
        if not 1 <= self.supersample <= MAX_SUPERSAMPLE:
            raise CameraError(
                "supersample", f"expected an integer from 1 to {MAX_SUPERSAMPLE}, got {self.supersample!r}"
            )
        zoom = self.vertical_zoom
        if isinstance(zoom, bool) or not isinstance(zoom, numbers.Real) or not 1.0 <= zoom <= MAX_VERTICAL_ZOOM:
            raise CameraError("vertical_zoom", f"expected a number from 1 to {MAX_VERTICAL_ZOOM:g}, got {zoom!r:.40}")
        if not 0 < self.fov_deg <= MAX_FOV_DEG:
            raise CameraError("fov_deg", f"expected above 0 and at most {MAX_FOV_DEG:g} degrees, got {self.fov_deg!r}")
        if self.mount_height <= 0:
            raise CameraError("mount_height", f"expected a height above the floor, got {self.mount_height!r}")
        if not 0 <= self.ambient <= 1:
            raise CameraError("ambient", f"expected a shade from 0 to 1, got {self.ambient!r}")

    @property
    def fov(self) -> float:
        return math.radians(self.fov_deg)

    @property
    def yaw(self) -> float:
        return math.radians(self.yaw_deg)

    @property
    def focal_px(self) -> float:
        """Focal length in pixels of the output image's columns (across the frame)."""
        return (self.width / 2) / math.tan(self.fov / 2)

    @property
    def focal_px_y(self) -> float:
        """Focal length in pixels of the output image's rows: ``vertical_zoom`` times :attr:`focal_px`.

        A zoom above 1 makes the pixels cover less height than width (as a sensor with a non-square
        pixel aspect does): the rows resolve depth finer at the horizon and the frame sees less of the
        floor just in front of the lens and of the sky.
        """
        return self.focal_px * self.vertical_zoom

    @property
    def view_deg(self) -> tuple[float, float]:
        """The bearings of the frame's right and left edges, degrees left of the heading.

        The default (0 to 90) ends exactly where S4 ends (straight ahead) and S1 begins (90 left);
        a wider field of view leaves the frame a margin past those sector edges.

        >>> CameraConfig().view_deg, CameraConfig(fov_deg=100.0).view_deg
        ((0.0, 90.0), (-5.0, 95.0))
        """
        return (self.yaw_deg - self.fov_deg / 2, self.yaw_deg + self.fov_deg / 2)

    @property
    def vfov_deg(self) -> float:
        """The vertical field of view, degrees."""
        return math.degrees(2 * math.atan((self.height / 2) / self.focal_px_y))


@dataclass(frozen=True)
class SimConfig:
    """Everything that defines one simulation set-up, grouped."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    aux: AuxSensorConfig = field(default_factory=AuxSensorConfig)
    failure: FailureConfig = field(default_factory=FailureConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)

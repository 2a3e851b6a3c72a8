"""How hard the simulated building is: clutter, people, lighting and wheel slip.

:class:`RealismConfig` holds every setting with its unit; :data:`REALISM_PRESETS` names two:
``"clean"`` (today's bare world: no clutter, no people, the same colours on every drive,
odometry with the noise of eq. 2.2 only) and ``"realistic"`` (the mission's default).

* **clutter** (:mod:`fingerprint_slam.sim.clutter`): tables, shelves, cabinets, bins and
  plants added to the world from the seed, so they are part of the map;
* **people** (:mod:`fingerprint_slam.sim.crowd`): upright cylinders walking on the free
  floor, drawn anew for every drive and moved between its steps; they cut laser beams and
  hide camera columns but are never part of the static world;
* **lighting**: one hue, saturation and brightness shift per drive applied to every
  rendered panorama (:func:`shift_lighting`);
* **wheel slip**: with a probability per step each wheel's measured displacement is
  scaled by 1 + N(0, σ²) on top of eq. 2.2's noise (:class:`SlippingOdometry`).

:meth:`RealismConfig.scaled` multiplies the strength of each effect, so a mission can be
tuned from one number per effect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from bayesprog.errors import DomainError
from fingerprint_slam.sensors import LaserScan, Odometry, PanoramicImage
from fingerprint_slam.sim._lighting_numba import shift_hsv_kernel
from fingerprint_slam.sim.camera import CameraConfig, render_panorama
from fingerprint_slam.sim.crowd import Crowd, with_people
from fingerprint_slam.sim.geometry import Geometry
from fingerprint_slam.sim.lidar import simulate_scan
from fingerprint_slam.sim.planning import FreeSpace

__all__ = [
    "REALISM_PRESETS",
    "DriveSensors",
    "Lighting",
    "RealismConfig",
    "SlippingOdometry",
    "draw_lighting",
    "realism_odometry",
    "relit",
    "shift_lighting",
    "slip_wheels",
]


@dataclass(frozen=True)
class RealismConfig:
    """The realism of a simulated mission; the defaults (in brackets) are the
    ``"realistic"`` preset.

    Clutter (part of the static world, placed from the seed):
        clutter_room_density: items per m² of room floor (tables, shelves, cabinets,
            bins, plants) [0.12: a 6 × 5 m office gets 3 to 4 besides its desk].
        clutter_corridor_density: items per metre of corridor, hallway and crossing wall
            (shallow items only: shelves, bins, plants) [0.08: one every 12.5 m of wall].
        clutter_door_clearance_m: no item closer than this to a door's centre, metres [1.0].
        clutter_passage_m: free width an item must leave in front of it, metres [1.2].
    People (a new crowd per drive, moving between steps):
        people_density: people per 100 m² of walkable floor [1.5].
        person_diameter_m, person_height_m: the cylinder of a person, metres [0.35, 1.7].
        person_speed_m_s: walking speed, m/s [1.0].
        robot_speed_m_s: the robot's speed, m/s: sets the time between two steps [0.3].
        person_keep_off_m: people step aside to stay this far from the robot, metres [0.6].
    Lighting (one draw per drive):
        hue_sigma_deg: σ of the hue shift, degrees [6].
        saturation_sigma: σ of the relative saturation change, S × (1 + δ) [0.12].
        brightness_sigma: σ of the relative brightness change, V × (1 + δ) [0.15].
    Wheel slip:
        slip_probability: chance per odometry step that the wheels slip [0.02: about once
            every 7.5 m at Δd = 0.15 m].
        slip_sigma: σ of the relative error of each wheel's displacement in a slip step
            [0.25].
    Rendering:
        camera_layers: depth layers the camera keeps per ray when clutter or people are
            present (they put more faces in front of the walls) [6].
    """

    clutter_room_density: float = 0.12
    clutter_corridor_density: float = 0.08
    clutter_door_clearance_m: float = 1.0
    clutter_passage_m: float = 1.2
    people_density: float = 1.5
    person_diameter_m: float = 0.35
    person_height_m: float = 1.7
    person_speed_m_s: float = 1.0
    robot_speed_m_s: float = 0.3
    person_keep_off_m: float = 0.6
    hue_sigma_deg: float = 6.0
    saturation_sigma: float = 0.12
    brightness_sigma: float = 0.15
    slip_probability: float = 0.02
    slip_sigma: float = 0.25
    camera_layers: int = 6

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "camera_layers":
                if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                    raise DomainError(f"realism.camera_layers = {value!r}: must be an "
                                      "integer >= 1")
                continue
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value):
                raise DomainError(f"realism.{f.name} = {value!r}: must be a finite number")
            if value < 0:
                raise DomainError(f"realism.{f.name} = {value!r}: must be >= 0")
        for name in ("person_diameter_m", "person_height_m", "robot_speed_m_s"):
            if not getattr(self, name) > 0:
                raise DomainError(f"realism.{name} = {getattr(self, name)!r}: must be > 0")
        if self.slip_probability > 1:
            raise DomainError(f"realism.slip_probability = {self.slip_probability!r}: "
                              "must lie in [0, 1]")
        if self.saturation_sigma > 1 or self.brightness_sigma > 1:
            raise DomainError("realism.saturation_sigma and realism.brightness_sigma must "
                              "be <= 1 (relative changes)")

    @classmethod
    def clean(cls) -> RealismConfig:
        """Today's bare world: no clutter, no people, no lighting change, no slip."""
        return cls(clutter_room_density=0.0, clutter_corridor_density=0.0, people_density=0.0,
                   hue_sigma_deg=0.0, saturation_sigma=0.0, brightness_sigma=0.0,
                   slip_probability=0.0, slip_sigma=0.0)

    @classmethod
    def realistic(cls) -> RealismConfig:
        """The defaults: a furnished office floor with people and changing light."""
        return cls()

    @property
    def has_clutter(self) -> bool:
        return self.clutter_room_density > 0 or self.clutter_corridor_density > 0

    @property
    def has_people(self) -> bool:
        return self.people_density > 0

    @property
    def has_lighting(self) -> bool:
        return self.hue_sigma_deg > 0 or self.saturation_sigma > 0 or self.brightness_sigma > 0

    @property
    def has_slip(self) -> bool:
        return self.slip_probability > 0 and self.slip_sigma > 0

    @property
    def is_clean(self) -> bool:
        """True when the world, sensors and odometry are exactly those of the bare world."""
        return not (self.has_clutter or self.has_people or self.has_lighting or self.has_slip)

    def scaled(self, clutter: float = 1.0, people: float = 1.0, lighting: float = 1.0,
               slip: float = 1.0) -> RealismConfig:
        """The same settings with each effect's strength multiplied (densities, σ, the
        slip probability, clipped to 1); 0 switches an effect off."""
        for name, k in (("clutter", clutter), ("people", people), ("lighting", lighting),
                        ("slip", slip)):
            if not (math.isfinite(k) and k >= 0):
                raise DomainError(f"RealismConfig.scaled: {name} = {k!r} must be >= 0")
        return replace(
            self,
            clutter_room_density=self.clutter_room_density * clutter,
            clutter_corridor_density=self.clutter_corridor_density * clutter,
            people_density=self.people_density * people,
            hue_sigma_deg=self.hue_sigma_deg * lighting,
            saturation_sigma=min(1.0, self.saturation_sigma * lighting),
            brightness_sigma=min(1.0, self.brightness_sigma * lighting),
            slip_probability=min(1.0, self.slip_probability * slip),
        )


#: named realism settings (see the module docstring)
REALISM_PRESETS: dict[str, RealismConfig] = {
    "clean": RealismConfig.clean(),
    "realistic": RealismConfig.realistic(),
}


# --------------------------------------------------------------------------- lighting


@dataclass(frozen=True)
class Lighting:
    """One drive's illumination: hue shift (radians), relative saturation and brightness
    changes (S × (1 + saturation), V × (1 + brightness))."""

    hue: float = 0.0
    saturation: float = 0.0
    brightness: float = 0.0

    @property
    def is_identity(self) -> bool:
        return self.hue == 0 and self.saturation == 0 and self.brightness == 0


def draw_lighting(config: RealismConfig, rng: np.random.Generator) -> Lighting:
    """A drive's lighting: hue ~ N(0, σ_h²), saturation and brightness ~ N(0, σ²), each
    relative change kept above -0.9 (no draw at all when every σ is 0)."""
    if not config.has_lighting:
        return Lighting()
    h, s, v = rng.standard_normal(3)
    return Lighting(hue=math.radians(config.hue_sigma_deg) * float(h),
                    saturation=max(-0.9, config.saturation_sigma * float(s)),
                    brightness=max(-0.9, config.brightness_sigma * float(v)))


def shift_lighting(pixels: np.ndarray, lighting: Lighting) -> np.ndarray:
    """(..., 3) RGB pixels in [0, 1] seen under ``lighting``: in HSV the hue turned by
    ``lighting.hue``, S and V scaled by 1 + the relative changes, clipped to [0, 1]."""
    if lighting.is_identity:
        return pixels
    pixels = np.asarray(pixels, dtype=float)
    flat = np.ascontiguousarray(pixels.reshape(-1, 3))
    out = shift_hsv_kernel(flat, (lighting.hue / (2.0 * math.pi)) % 1.0,
                           1.0 + lighting.saturation, 1.0 + lighting.brightness)
    return out.reshape(pixels.shape)


def relit(image: PanoramicImage, lighting: Lighting) -> PanoramicImage:
    """``image`` with its pixels under ``lighting``."""
    if lighting.is_identity:
        return image
    return replace(image, pixels=shift_lighting(image.pixels, lighting))


# --------------------------------------------------------------------------- wheel slip


def slip_wheels(rng: np.random.Generator, d_right, d_left, probability: float, sigma: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Wheel displacements (metres) after occasional slip: in each step, with
    ``probability``, both wheels' displacements are multiplied by independent factors
    1 + N(0, sigma²) (a wheel spinning on the floor or skidding); other steps unchanged."""
    d_right = np.asarray(d_right, dtype=float)
    d_left = np.asarray(d_left, dtype=float)
    slipped = rng.random(d_right.shape) < probability
    factors = 1.0 + sigma * rng.standard_normal((2, *d_right.shape))
    return (np.where(slipped, d_right * factors[0], d_right),
            np.where(slipped, d_left * factors[1], d_left))


@dataclass(frozen=True)
class SlippingOdometry(Odometry):
    """:class:`~fingerprint_slam.sensors.Odometry` whose encoders also slip: eq. 2.2's
    noise, then :func:`slip_wheels` with ``slip_probability`` per step and relative
    ``slip_sigma``; the slips are drawn from ``stream`` when given (so the generator
    passed to :meth:`measure` draws as much as without slip), else from that generator."""

    slip_probability: float = 0.0
    slip_sigma: float = 0.0
    stream: np.random.Generator | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 <= self.slip_probability <= 1:
            raise DomainError(f"SlippingOdometry.slip_probability = {self.slip_probability!r}: "
                              "must lie in [0, 1]")
        if not self.slip_sigma >= 0:
            raise DomainError(f"SlippingOdometry.slip_sigma = {self.slip_sigma!r}: must be >= 0")

    def measure(self, rng: np.random.Generator, d_right, d_left) -> tuple[np.ndarray, np.ndarray]:
        """Eq. 2.2's noise, then occasional slip."""
        right, left = super().measure(rng, d_right, d_left)
        return slip_wheels(self.stream if self.stream is not None else rng, right, left,
                           self.slip_probability, self.slip_sigma)


def realism_odometry(config: RealismConfig, base: Odometry | None = None,
                     stream: np.random.Generator | None = None) -> Odometry:
    """The mission's odometry: ``base`` (the thesis's constants when None) as it is when
    there is no slip, else the same constants with slip drawn from ``stream`` (None: from
    the generator each measurement is given)."""
    base = base or Odometry()
    if not config.has_slip:
        return base
    return SlippingOdometry(base.wheelbase, base.k_right, base.k_left,
                            config.slip_probability, config.slip_sigma, stream)


# --------------------------------------------------------------------------- sensing

#: the longest time (seconds) the crowd walks between two readings (a kidnapping's jump)
MAX_STEP_S = 2.0


class DriveSensors:
    """The simulated sensors of one drive, called as ``sense(pose, rng) -> (scan,
    panorama or None)``, over ``geometry`` (the static world, clutter included) with the
    drive's lighting and crowd drawn from ``stream`` at construction; the crowd walks with
    draws from ``stream`` too, so the ``rng`` of each call gives the sensor noise alone and
    draws as much as the bare simulator's (nothing is drawn for what ``config`` leaves out:
    the clean preset senses exactly as the bare simulator).

    At every call the crowd first walks for the time the robot took from the last pose
    (distance / ``robot_speed_m_s``, at most ``MAX_STEP_S``) and steps out of its way;
    the laser and the camera then see the world with the people in it, and the panorama
    is shifted by the drive's lighting (:func:`shift_lighting`).  The crowd is the one
    state that changes along the drive: a drive's sensors are not shared between drives.
    """

    def __init__(self, geometry: Geometry, space: FreeSpace, config: RealismConfig,
                 camera: bool, stream: np.random.Generator) -> None:
        self.geometry, self.space, self.config, self.camera = geometry, space, config, camera
        self.stream = stream
        self.lighting = draw_lighting(config, stream)
        self.crowd: Crowd | None = (
            Crowd.draw(space, config.people_density, config.person_diameter_m,
                       config.person_height_m, stream) if config.has_people else None)
        self.camera_config = (CameraConfig(layers=config.camera_layers)
                              if config.has_people or config.has_clutter else CameraConfig())
        self._last: np.ndarray | None = None

    def world_at(self, pose: np.ndarray) -> Geometry:
        """The crowd moved on to the time of ``pose``; the geometry with it in."""
        if self.crowd is None:
            return self.geometry
        config = self.config
        dt = 0.0 if self._last is None else min(
            MAX_STEP_S, math.dist(pose[:2], self._last[:2]) / config.robot_speed_m_s)
        self.crowd = self.crowd.walk(dt, config.person_speed_m_s, pose[:2],
                                     config.person_keep_off_m, self.stream)
        self._last = pose
        return with_people(self.geometry, self.crowd)

    def __call__(self, pose, rng: np.random.Generator
                 ) -> tuple[LaserScan, PanoramicImage | None]:
        pose = np.asarray(pose, dtype=float)
        seen = self.world_at(pose)
        scan = simulate_scan(seen, pose, rng=rng)
        if not self.camera:
            return scan, None
        return scan, relit(render_panorama(seen, pose, self.camera_config, rng=rng),
                           self.lighting)

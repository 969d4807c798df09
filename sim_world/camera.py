"""
The observer's synthetic omnidirectional camera and the range scan from the same rays.

Contract (shared with perception):

- Image rgb8, width W (default 720) over 360 deg, height H (default 32). Column c
  shows bearing ``theta_c = pi - (c + 0.5) * 2*pi/W`` in the ``observer/camera``
  frame: the image centre looks straight ahead, the left half looks left, +theta
  is CCW. The true camera frame is ``base_link`` rotated by
  ``camera_yaw_offset_rad`` (a calibration error perception must not read).
- Each column is one ray cast from the observer's centre against every
  obstacle and wall edge, every landmark post (a circle) and the target (a
  circle); the observer's own body is left out. The nearest hit fills the whole
  column: the target in ``TARGET_RGB``, landmark number i (0-based, file order)
  in ``landmark_code(i)`` (rows [0, H/2) top colour, [H/2, H) bottom colour),
  obstacles and walls in ``OBSTACLE_RGB``. In a team, the other observers are circles
  of their radius that occlude like obstacles and show as them (``OBSTACLE_RGB``,
  label ``HIT_OBSTACLE``; their range is in the scan).
- A hit nearer than ``min_range`` or beyond ``max_range`` (or outside the
  sensor's field of view) shows ``BACKGROUND_RGB`` and range +inf; occlusion is
  exact (a too-near obstacle still hides what is behind it).
- Depth shading multiplies the colour by ``clip(1 - 0.65 * d / max_range, 0.35, 1)``
  (1 near, 0.35 at max range); Gaussian pixel noise (std ``pixel_noise_std``) is
  added on top (rounded to integers) and the result clipped to [0, 255]. The noise of a
  frame is a window at a random offset into a seeded bank of 8 frames of
  normals (independent pixels within a frame; cheap).
- ``ranges_m[c]`` is the range seen by column c times ``range_scale`` (a bias for
  calibration to find), plus optional Gaussian range noise. The LaserScan beam i
  is column ``W-1-i`` (``angle_min = -pi + pi/W``, increment ``2*pi/W``).

Example (saves the camera image as a PNG)::

    import matplotlib.pyplot as plt
    from tracker_planner.scenario import load_scenario
    from sim_world.world import World
    world = World(load_scenario('config/scenarios/default.yaml'))
    frame = world.render_camera()
    plt.imsave('camera.png', frame.image.repeat(4, axis=0))
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np
from tracker_planner import geometry
from tracker_planner.colours import (BACKGROUND_RGB, landmark_code, OBSTACLE_RGB,
                                     TARGET_RGB)
from tracker_planner.scenario import Scenario
from tracker_planner.settings import setting

#: ``CameraFrame.hit`` labels: nothing in range, obstacle/wall, target; 2 + i is landmark i.
HIT_NONE = -1
HIT_OBSTACLE = 0
HIT_TARGET = 1
HIT_LANDMARK0 = 2

SHADE_MIN = 0.35
#: Where a circle with no position yet stands: far outside any workspace.
_AWAY = (-1e6, -1e6)
_NOISE_BANK_FRAMES = 8


@dataclass(frozen=True)
class CameraConfig:
    """
    Camera settings (the sensor ranges come from the scenario unless given here).

    ``max_range_m``/``min_range_m`` None means ``scenario.sensor``; an infinite
    max range shades over ``shading_range_m`` instead.
    """

    width: int = setting(720, 'Panorama columns (360 deg).')
    height: int = setting(32, 'Panorama rows.')
    min_range_m: Optional[float] = None
    max_range_m: Optional[float] = None
    shading_range_m: float = setting(
        15.0, 'Range over which walls shade to dark when the sensor range is infinite (m).')
    pixel_noise_std: float = setting(2.0, 'Gaussian pixel noise std (0-255 units).')
    camera_yaw_offset_rad: float = setting(
        0.0, 'True camera yaw relative to base_link (a calibration error).')
    frame_drop_rate: float = setting(0.0, 'Probability a camera frame is not published.')
    range_scale: float = setting(1.0, 'Scan range bias: measured = true * range_scale.')
    range_noise_std_m: float = setting(0.0, 'Gaussian scan range noise std (m).')


@dataclass(frozen=True)
class CameraFrame:
    """
    One camera frame.

    ``image`` (H, W, 3) uint8 rgb8; ``ranges_m`` (W,) per image column (+inf: no
    return in range); ``hit`` (W,) int labels (``HIT_*``, ground truth for tests
    and metrics, not something perception should read); ``dropped`` True when the
    frame is lost (the node does not publish it; image and ranges are still filled).
    """

    image: np.ndarray
    ranges_m: np.ndarray
    hit: np.ndarray
    dropped: bool
    time_s: float = 0.0

    def scan_ranges(self) -> np.ndarray:
        """Return the LaserScan ranges: beam i is image column W-1-i."""
        return self.ranges_m[::-1].copy()


def column_bearings(width: int) -> np.ndarray:
    """Return theta_c = pi - (c + 0.5) * 2*pi/W for every column c (camera frame, rad)."""
    return math.pi - (np.arange(width) + 0.5) * (2.0 * math.pi / width)


def bearing_to_column(bearing_rad: float, width: int) -> float:
    """Return the (fractional) column index whose centre looks at bearing (camera frame)."""
    b = (math.pi - bearing_rad) % (2.0 * math.pi)
    return b * width / (2.0 * math.pi) - 0.5


class Camera:
    """
    Ray-casting renderer for one scenario (the geometry package's ray caster and edges).

    ``render`` costs about 1-2 ms for 720 columns (see bench/sim.py).
    """

    def __init__(self, scenario: Scenario, config: Optional[CameraConfig] = None,
                 seed: int = 0, other_radii: tuple = ()) -> None:
        self.config = cfg = config if config is not None else CameraConfig()
        self.scenario = scenario
        self.rng = np.random.default_rng([int(seed), 5])
        obs = geometry.obstacles(scenario)
        self.edges_a, self.edges_b = obs.seg_a, obs.seg_b
        self.min_range = float(cfg.min_range_m if cfg.min_range_m is not None
                               else scenario.sensor.min_range)
        self.max_range = float(cfg.max_range_m if cfg.max_range_m is not None
                               else scenario.sensor.max_range)
        self.shade_range = self.max_range if math.isfinite(self.max_range) \
            else cfg.shading_range_m
        self.bearings = column_bearings(cfg.width)
        fov = scenario.sensor.fov
        self.in_fov = np.abs(self.bearings) <= fov / 2 + 1e-12 if fov < 2 * math.pi \
            else np.ones(cfg.width, dtype=bool)
        lms = scenario.landmarks
        # Circles: landmarks 0..L-1, the other observers (``other_radii``; their centres
        # set per render), then the target (its centre set per render).
        n_o = len(other_radii)
        self.n_others = n_o
        self.centres = np.zeros((len(lms) + n_o + 1, 2))
        self.centres[:len(lms)] = [lm.position for lm in lms] if lms else np.zeros((0, 2))
        self.centres[len(lms):len(lms) + n_o] = _AWAY
        self.radii = np.array([lm.radius for lm in lms]
                              + [max(float(r), 1e-3) for r in other_radii]
                              + [max(scenario.target.radius, 1e-3)])
        # Colour tables indexed by label + 1 (label -1 = background).
        n = len(lms)
        top = np.zeros((n + 3, 3), dtype=np.float32)
        bottom = np.zeros_like(top)
        top[0] = bottom[0] = BACKGROUND_RGB
        top[1] = bottom[1] = OBSTACLE_RGB
        top[2] = bottom[2] = TARGET_RGB
        for i in range(n):
            code = landmark_code(i)
            top[3 + i], bottom[3 + i] = code[0], code[1]
        self.top, self.bottom = top, bottom
        self._bank: Optional[np.ndarray] = None
        # ray caster hit (-1 none, j < E segment j, E + c circle c) + 1 -> HIT_* label
        n_seg = len(self.edges_a)
        self._hit_label = np.concatenate([[HIT_NONE], np.full(n_seg, HIT_OBSTACLE),
                                          np.arange(n) + HIT_LANDMARK0,
                                          np.full(n_o, HIT_OBSTACLE), [HIT_TARGET]])
        self._origins = np.empty((cfg.width, 2))
        self._cap = np.full(cfg.width, math.inf)

    def _noise(self, shape: tuple[int, ...]) -> np.ndarray:
        # Drawing 69k normals costs ~1.7 ms, over half the render budget, so frames
        # take a window at a random offset in a bank of _NOISE_BANK_FRAMES frames.
        size = int(np.prod(shape))
        if self._bank is None:
            self._bank = np.rint(self.rng.standard_normal(size * _NOISE_BANK_FRAMES)
                                 * self.config.pixel_noise_std).astype(np.int16)
        off = int(self.rng.integers(0, size * (_NOISE_BANK_FRAMES - 1)))
        return self._bank[off:off + size].reshape(shape)

    def cast(self, x_m: float, y_m: float, camera_yaw_rad: float,
             target_xy: Optional[tuple[float, float]] = None,
             others_xy=None) -> tuple[np.ndarray, np.ndarray]:
        """
        Cast the W column rays from (x, y) with the true camera yaw.

        ``others_xy`` (n_others, 2) places the other observers (None: where they were).
        Returns (true distance (W,), label (W,)) of the nearest hit, before the range
        limits (label HIT_NONE and +inf where nothing is hit).
        """
        if others_xy is not None and self.n_others:
            k = len(self.scenario.landmarks)
            self.centres[k:k + self.n_others] = others_xy
        ang = camera_yaw_rad + self.bearings
        dirs = np.empty((len(ang), 2))
        np.cos(ang, out=dirs[:, 0])
        np.sin(ang, out=dirs[:, 1])
        centres, radii = self.centres, self.radii
        if target_xy is None:
            centres, radii = centres[:-1], radii[:-1]
        else:
            centres[-1] = target_xy
        self._origins[:] = (x_m, y_m)
        dist, hit = geometry.cast(self._origins, dirs, self._cap, self.edges_a, self.edges_b,
                                  centres, radii)
        return dist, self._hit_label[hit + 1]

    def render(self, observer_state, target_state=None, time_s: float = 0.0,
               others_xy=None) -> CameraFrame:
        """
        Render one frame from the observer's true state (``x_m, y_m, yaw_rad``).

        The target (``x_m, y_m``) is drawn as a circle of the scenario's target radius,
        the other observers (``others_xy``, see ``cast``) as circles of theirs.
        """
        cfg = self.config
        dropped = bool(cfg.frame_drop_rate > 0.0 and self.rng.random() < cfg.frame_drop_rate)
        target_xy = None if target_state is None else (target_state.x_m, target_state.y_m)
        dist, label = self.cast(observer_state.x_m, observer_state.y_m,
                                observer_state.yaw_rad + cfg.camera_yaw_offset_rad, target_xy,
                                others_xy)
        valid = (dist >= self.min_range) & (dist <= self.max_range) & self.in_fov
        label = np.where(valid, label, HIT_NONE)
        shade = np.clip(1.0 - (1.0 - SHADE_MIN) * dist / self.shade_range, SHADE_MIN, 1.0)
        shade = np.where(valid, shade, 1.0)[:, None]
        h = cfg.height
        half = h // 2
        img = np.empty((h, cfg.width, 3), dtype=np.int16)
        img[:half] = np.rint(self.top[label + 1] * shade).astype(np.int16)[None]
        img[half:] = np.rint(self.bottom[label + 1] * shade).astype(np.int16)[None]
        if cfg.pixel_noise_std > 0.0:
            img += self._noise(img.shape)
        np.clip(img, 0, 255, out=img)
        image = img.astype(np.uint8)
        ranges = dist * cfg.range_scale
        if cfg.range_noise_std_m > 0.0:
            ranges = ranges + self.rng.standard_normal(ranges.shape) * cfg.range_noise_std_m
        ranges = np.where(valid, ranges, np.inf)
        return CameraFrame(image=image, ranges_m=ranges, hit=label, dropped=dropped,
                           time_s=time_s)

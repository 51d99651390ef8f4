"""``KheperaParams``: the physical, sensor and reward parameters of the Khepera simulation.

A module of its own, free of pymunk (numpy only), so that ``somtd.config`` can embed the parameters as a config
section without importing the physics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np


@dataclass(frozen=True)
class KheperaParams:
    """Physical, sensor and reward parameters of the Khepera simulation (SI units: metres, seconds, kg)."""

    body_radius: float = 0.0275
    """Robot body radius; Khepera I is 55 mm across."""
    wheel_base: float = 0.053
    """Distance between the wheels' contact points (Khepera I: ~53 mm)."""
    mass: float = 0.07
    """Robot mass (Khepera I: ~70 g); only matters in contacts."""
    forward_speed: float = 0.1
    """Wheel speed of both wheels for action 2 (forward), m/s: 1 cm per default step, a fifth of the sensor
    range."""
    turn_speed: float = 0.07
    """Wheel speed magnitude for the turns (left wheel -s, right wheel +s for action 0), m/s: 15.1 degrees per
    default step."""
    turn_forward_speed: float = 0.0
    """Extra speed added to both wheels during turns; non-zero turns become arcs instead of turning on the
    spot."""
    max_wheel_speed: float = 1.0
    """Khepera I top speed (~1 m/s); wheel speeds above it are rejected."""
    step_duration: float = 0.1
    """Seconds of simulated time per env step (the control period)."""
    physics_substeps: int = 4
    """pymunk steps per env step (plus one priming step, see ``physics.py``): each moves at most 2.5 mm by
    default, a tenth of the body radius. Must keep a substep's travel within a quarter of the radius (so the
    robot's centre can never pass a surface and tunnel); the worst overlap is about one substep's travel."""
    solver_iterations: int = 10
    """pymunk ``Space.iterations``."""
    collision_slop: float = 1e-4
    """pymunk ``Space.collision_slop`` in metres: overlap the solver tolerates without correcting. pymunk's
    default of 0.1 assumes pixel units and would allow 10 cm here; 0.1 mm keeps contacts crisp."""
    collision_bias: float = 1e-6
    """pymunk ``Space.collision_bias``: fraction of an overlap left uncorrected after one second (pymunk's
    default 0.0018 corrects only ~15% of an overlap per 25 ms substep; 1e-6 corrects ~30%)."""
    drive_force_margin: float = 1.25
    """The drive joint's ``max_force`` (wheel friction) is this times the force that brings the robot from rest
    to the fastest commanded speed within one substep: enough to follow the wheels exactly in free
    space, and small enough that the contact solve wins within a few solver iterations (pymunk solves joints
    after contacts; a much stronger drive keeps re-pushing the robot into the wall for all 10 iterations)."""
    contact_tolerance: float = 1e-3
    """A step ends in contact (reward -1) when the robot's distance to a wall or block is below this (metres)."""
    sensor_range: float = 0.05
    """Distance from the body surface at which an IR reading falls to 0 (Khepera: about 5 cm)."""
    sensor_rays: int = 3
    """Rays per sensor, spread evenly over ``sensor_aperture``; the reading is the mean of the rays' values."""
    sensor_aperture: float = 30.0
    """Total opening angle of a sensor's ray fan, degrees (ignored for a single ray)."""
    sensor_exponent: float = 1.0
    """Response ``1023 * (1 - d / sensor_range) ** sensor_exponent`` for surface distance d < range, else 0."""
    sensor_inset: float = 0.0035
    """Rays start this far inside the body rim (distances are still measured from the rim), so that a sensor
    pressed into a block still sees it: the physics overlaps by up to one substep's travel plus the slop
    (2.6 mm by default). At least that + 0.5 mm is used whatever this says (``ray_inset``)."""
    noise_std: float = 0.0
    """Std of Gaussian noise added to each reading in raw units (0..1023), then clipped; 0 = noise-free."""
    state_threshold: float = 0.25
    """``state_index`` sets bit k when obs[k] > threshold (0.25 = raw 256, 3.75 cm with the linear curve)."""
    forward_reward: float = 0.0
    """Reward per metre moved forward (displacement along the start heading, >= 0); 0 = the paper's reward."""
    collision_reward: float = -1.0
    """Reward of a step that ends in contact (the paper: -1)."""
    model_contact: bool = True
    """Whether the model's predicted reward (``KheperaEnv.model``) includes ``collision_reward`` for a predicted
    contact. False: the model predicts only the forward progress's reward (odometry), so a learner's look-ahead
    must learn from experience (its V of the sensor readings) which situations lead to contact; the env's step
    reward is unchanged."""
    turn_reversal_cost: float = 0.0
    """Cost (subtracted from the reward, in the step's and in the model's predicted reward, so the look-ahead
    sees it) of a turn that undoes the turn of the previous step (left after right or right after left: rocking
    on the spot). The previous action is part of the env state (``KheperaState.prev_action``), none at an
    episode's start. 0 = off (the paper's reward)."""
    collision_ends_episode: bool = False
    """End (terminate) the episode at the first contact; the paper's episodes run the full 50 steps."""
    start_clearance: float = 0.005
    """Random start poses keep at least this gap to every wall and block (metres)."""
    pretrain_near: float = 0.0
    """Fraction of the pre-classification sample (``KheperaEnv.representative_states``) drawn near an obstacle,
    at a clearance of at most ``pretrain_near_distance``; the rest is uniform over the free desk. 0 = all
    uniform (where ~40% of the office sample is the all-zero reading)."""
    pretrain_near_distance: float = 0.05
    """The near part's poses keep at most this gap to a wall or block (metres; default the sensor range)."""
    grid_cell: float = 0.02
    """Cell size of the culling grid for the batched sensor and contact queries (metres)."""
    heading_bins: int = 16
    """Heading bins of the per-sensor culling tables."""

    def __post_init__(self) -> None:
        """Validate the parameters (``ValueError`` naming the field)."""
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"KheperaParams.{f.name} must be finite, got {v}")
        for name in (
            "body_radius",
            "wheel_base",
            "mass",
            "step_duration",
            "sensor_range",
            "grid_cell",
            "collision_slop",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"KheperaParams.{name} must be positive, got {getattr(self, name)}")
        if self.turn_reversal_cost < 0.0:
            raise ValueError(f"turn_reversal_cost must be >= 0, got {self.turn_reversal_cost}")
        if not 0.0 <= self.pretrain_near <= 1.0:
            raise ValueError(f"pretrain_near must be in [0, 1], got {self.pretrain_near}")
        if self.pretrain_near_distance <= 0.0:
            raise ValueError(f"pretrain_near_distance must be positive, got {self.pretrain_near_distance}")
        if self.physics_substeps < 1 or self.sensor_rays < 1 or self.heading_bins < 1:
            raise ValueError("physics_substeps, sensor_rays and heading_bins must be >= 1")
        if self.drive_force_margin < 1.0:
            raise ValueError(f"drive_force_margin must be >= 1, got {self.drive_force_margin}")
        if not 0.0 < self.collision_bias < 1.0:
            raise ValueError(f"collision_bias must be in (0, 1), got {self.collision_bias}")
        if not 0.0 <= self.sensor_inset < self.body_radius / 2:
            raise ValueError("sensor_inset must be in [0, body_radius / 2)")
        v, _ = self.action_twist()  # [K]
        travel = float(np.abs(v).max()) * self.step_duration / self.physics_substeps
        if travel > self.body_radius / 4:
            raise ValueError(
                f"a physics substep moves the robot {1000 * travel:.1f} mm, more than a quarter of its "
                f"radius; raise physics_substeps to at least "
                f"{math.ceil(float(np.abs(v).max()) * self.step_duration / (self.body_radius / 4))}"
            )
        for vl, vr in self.wheel_speeds:
            if max(abs(vl), abs(vr)) > self.max_wheel_speed:
                raise ValueError(
                    f"wheel speed {max(abs(vl), abs(vr))} m/s exceeds max_wheel_speed {self.max_wheel_speed}"
                )

    @property
    def wheel_speeds(self) -> tuple[tuple[float, float], ...]:
        """(left, right) wheel speeds of actions 0 (turn left), 1 (turn right), 2 (forward)."""
        f, s, a = self.forward_speed, self.turn_speed, self.turn_forward_speed
        return ((a - s, a + s), (a + s, a - s), (f, f))

    def drive_force(self) -> float:
        """``max_force`` (N) of the PivotJoint that drives the robot (see ``drive_force_margin``)."""
        v, _ = self.action_twist()  # [K]
        dt = self.step_duration / self.physics_substeps
        return self.drive_force_margin * self.mass * max(float(np.abs(v).max()), 1e-3) / dt

    @property
    def ray_inset(self) -> float:
        """The inset actually used.

        ``sensor_inset``, but at least the worst overlap (substep travel + slop) + 0.5 mm.
        """
        v, _ = self.action_twist()  # [K]
        worst = float(np.abs(v).max()) * self.step_duration / self.physics_substeps + self.collision_slop
        return max(self.sensor_inset, worst + 0.0005)

    def action_twist(self) -> tuple[np.ndarray, np.ndarray]:
        """Per action: linear speed v [K] (m/s) and angular speed omega [K] (rad/s)."""
        ws = np.asarray(self.wheel_speeds, dtype=np.float64)  # [K, 2]
        v = 0.5 * (ws[:, 0] + ws[:, 1])  # [K]
        w = (ws[:, 1] - ws[:, 0]) / self.wheel_base  # [K]
        return v, w


@dataclass(frozen=True)
class RandomArenaParams:
    """``env.khepera.random``: the generated layouts of ``env.khepera.arena: random`` (see ``arena.random_arena``).

    ``layouts`` desks of ``size`` metres, each with ``obstacles`` blocks (boxes and round blocks, half each on
    average) of ``min_size`` to ``max_size`` metres (box sides, circle diameters), placed at random from
    ``seed``. The desks are tiled side by side, walled off from each other, into one arena; every episode's
    start pose lands in one of them at random (the env's reset stream), so each episode sees a random layout.
    """

    obstacles: int = 6
    """Blocks per layout."""
    min_size: float = 0.03
    """Smallest box side / circle diameter, metres."""
    max_size: float = 0.10
    """Largest box side / circle diameter, metres."""
    size: tuple[float, float] = (0.6, 0.6)
    """Width and height of one layout's desk, metres."""
    layouts: int = 16
    """Distinct random layouts (desks) in the arena."""
    seed: int = 0
    """Seed of the layouts (the same for every agent, so population = solo; change it for unseen layouts)."""

    def check(self) -> None:
        """Raise ``ValueError('<field>: <problem>')`` for the first bad field (one line)."""
        w, h = self.size
        if not (isinstance(self.obstacles, int) and 0 <= self.obstacles <= 64):
            raise ValueError(f"obstacles: must be an integer in [0, 64], got {self.obstacles!r}")
        if not (isinstance(self.layouts, int) and 1 <= self.layouts <= 256):
            raise ValueError(f"layouts: must be an integer in [1, 256], got {self.layouts!r}")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**62):
            raise ValueError(f"seed: must be a non-negative integer, got {self.seed!r}")
        if not (0.2 <= w <= 10.0 and 0.2 <= h <= 10.0):
            raise ValueError(f"size: each side must be in [0.2, 10] m, got {list(self.size)}")
        if not 0.0 < self.min_size:
            raise ValueError(f"min_size: must be positive, got {self.min_size}")
        if not self.min_size <= self.max_size:
            raise ValueError(f"max_size: must be at least min_size ({self.min_size}), got {self.max_size}")
        if self.max_size * math.sqrt(2.0) > min(w, h) / 2:
            raise ValueError(f"max_size: a block of {self.max_size} m does not fit a {w} x {h} m desk twice over")
        if self.obstacles * self.max_size**2 > 0.3 * w * h:
            raise ValueError(
                f"obstacles: {self.obstacles} blocks of up to {self.max_size} m cover more than 30% of the "
                f"{w} x {h} m desk; use fewer or smaller ones"
            )

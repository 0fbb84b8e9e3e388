"""The single-environment gymnasium interface."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from cranegym import _native
from cranegym._adapter import BatchAdapter, InProcess
from cranegym._buffers import CAUSES
from cranegym._config import check_overrides
from cranegym._seeding import check_seed, reset_options
from cranegym.render import RENDER_MODES, check_render_mode

__all__ = ["CraneEnv"]


class CraneEnv(gym.Env[np.ndarray, np.ndarray]):
    """Transfer a payload with a polar crane and leave it without sway.

    ## Description

    A polar (circular) crane in a reactor building: a 42 m bridge slews about
    the building's vertical axis on a circular rail, a trolley travels along
    the bridge, and the payload hangs on a hoisted rope as a spherical
    pendulum. Slewing adds centrifugal and Coriolis coupling that a gantry
    crane does not have. The dynamics are the full nonlinear Lagrangian model
    in five generalised coordinates ``(φ, r, l, α, β)``: slew angle, trolley
    radius, rope length, radial and tangential swing (``docs/model.md``), integrated
    by fixed-step RK4 in Rust. The drives are speed-controlled: by default
    force drives (a PI speed loop with a saturated torque/force) on slew and
    trolley, so that the payload mass matters, and a kinematic hoist.

    Each episode the payload starts at rest at a random slew angle, trolley
    radius and rope length, with a random payload mass, and must be brought
    to a random target and held there with the swing settled. The physics
    follows Li et al., *Nonlinear Dynamic Modeling and Simulation of Circular
    Crane Anti-sway Payload*.

    ## Action Space

    ``Box(-1, 1, (2,), float32)`` (``(3,)`` with ``task={"axes": "all"}``):
    speed references as fractions of each drive's ``max_speed``
    (acceleration references with ``task={"action_mode": "acceleration"}``;
    corrections added to a shaped operator's speed references with
    ``task={"action_mode": "residual", "residual": {"shaper": "zv",
    "scale": 1.0}}``, or to the minimum-time plan's with
    ``"base": "time_optimal"``, where a zero action reproduces the base
    exactly).
    Values outside ``[-1, 1]`` are clipped; NaN or infinite values raise
    :class:`cranegym.NonFiniteError`.

    | Num | Action | Unit at ±1 (default preset) |
    |-----|--------|------------------------------|
    | 0 | slew speed reference | ±0.0159 rad/s (20 m/min at the rail) |
    | 1 | trolley speed reference | ±0.167 m/s (10 m/min) |
    | 2 | hoist speed reference (3-axis option) | ±0.167 m/s |

    Without a hoist action the hoist follows a time-optimal profile to the
    target rope length.

    ## Observation Space

    ``Box(-1, 1, (22,), float32)``, every entry scaled and clipped to
    ``[-1, 1]``:

    | Num | Observation | Definition |
    |-----|-------------|------------|
    | 0 | ``trolley_radius`` | ``r / max(|trolley_min|, |trolley_max|)`` |
    | 1 | ``trolley_error`` | ``(r* - r) / (trolley_max - trolley_min)`` |
    | 2 | ``slew_error`` | ``wrap(φ* - φ) / π`` |
    | 3 | ``slew_error_arc`` | ``r* wrap(φ* - φ) / (trolley_max - trolley_min)`` |
    | 4 | ``rope_length`` (told to the controller) | ``l̂ / rope_max``, ``l̂ = l (1 + e)`` |
    | 5 | ``rope_error`` | ``(l* - l) / (rope_max - rope_min)`` |
    | 6 | ``slew_speed`` | ``Ω / slew.max_speed`` |
    | 7 | ``trolley_speed`` | ``ṙ / trolley.max_speed`` |
    | 8 | ``hoist_speed`` | ``l̇ / hoist.max_speed`` |
    | 9 | ``swing_radial`` | ``α / swing_limit`` |
    | 10 | ``swing_tangential`` | ``β / swing_limit`` |
    | 11 | ``swing_radial_rate`` | ``α̇ / (swing_limit √(g/l̂))`` |
    | 12 | ``swing_tangential_rate`` | ``β̇ / (swing_limit √(g/l̂))`` |
    | 13 | ``payload_error_radial`` | target minus payload along the bridge ``/ (trolley_max - trolley_min)`` |
    | 14 | ``payload_error_tangential`` | the same across the bridge |
    | 15 | ``fine_trolley_error`` | ``tanh((r* - r) / fine_scale)`` |
    | 16 | ``fine_slew_error_arc`` | ``tanh(r* wrap(φ* - φ) / fine_scale)`` |
    | 17-18 | ``fine_payload_error_radial``, ``fine_payload_error_tangential`` | ``tanh(e / fine_scale)`` of entries 13 and 14 |
    | 19-20 | ``previous_action_slew``, ``previous_action_trolley`` | last speed references / top speed (3 axes: 3) |
    | 21 | ``time_left`` | ``1 - steps / (time_limit / dt)`` |
    | 22 | ``mass_ratio`` (option ``privileged``) | ``m2 / (m1 + m2)`` |
    | 23 | ``plan_time_left`` (option ``residual.base``, a plan) | the planned horizon's time left ``/ time_limit`` |
    | 24-25 | ``plan_position_error_slew``, ``plan_position_error_trolley`` (likewise) | ``tanh((planned - measured) / fine_scale)`` |
    | 26-27 | ``plan_swing_error_slew``, ``plan_swing_error_trolley`` (likewise) | planned minus measured swing ``/ swing_limit`` |
    | 28 | ``filtered_payload_error_radial`` (option ``error_filter``) | entry 17 through a first-order lag |
    | 29 | ``filtered_payload_error_tangential`` (option ``error_filter``) | entry 18 likewise |
    | 30-31 | ``wind_radial``, ``wind_tangential`` (option ``anemometer``) | the wind reading along, across the bridge ``/ wind_scale`` |
    | 32-33 | ``wind_mean_radial``, ``wind_mean_tangential`` (option ``anemometer``) | its running mean, likewise |

    The numbers are those with every option on; an option that is off
    leaves its entries out and moves the later ones up. In residual mode
    the previous action (19-20) is the base's speed
    reference plus the correction. Swing angles are in the bridge frame.
    ``e`` is the episode's rope-length estimate error
    (``task.rope_estimate_error``, 0 by default; the ``length_error`` suite
    draws it in ±30 %): the controller is told
    ``l̂``, the physics uses ``l``; payload errors are computed from ``l̂``.
    The fine errors (``task.fine_scale``, 0.5 m) resolve the last decimetres
    before the 0.2 m tolerance, which the travel-wide scale compresses.
    ``task={"observation_noise": σ}`` adds Gaussian noise of standard
    deviation ``σ`` to every entry. Two options append entries after the
    hook block's (with rigging): ``task={"error_filter": {"enabled": True}}``
    the fine payload errors through a first-order lag of ``time_constant``
    (5 s by default), in which a swing averages out and the offset a steady
    wind leaves stays; ``task={"anemometer": {"enabled": True}}`` a wind
    sensor's reading, ``delay`` periods late with Gaussian ``noise`` (1
    period, 0.1 m/s by default), and its running mean over
    ``averaging_time`` (10 s), an estimate of the steady wind, divided by
    ``wind_scale``, the config's largest mean wind with a three-sigma gust.

    ## Rewards

    Per step ``r = -(w_t + w_p e_p + w_v e_v + w_s e_s + w_a e_a) / W`` with
    ``W`` the sum of the weights, in ``[-1, w_v / W]``:

    | Weight | ``task.reward`` key | Term | Default |
    |--------|---------------------|------|---------|
    | ``w_t`` | ``time_weight`` | 1, a time cost per step before success | 0 (1 in the PPO presets, ``configs/train``) |
    | ``w_p`` | ``position_weight`` | ``e_p = min(d / position_scale, 1)`` | 1 |
    | ``w_v`` | ``progress_weight`` | ``e_v = clamp((d - d_prev) / (v_max dt), -1, 1)`` | 1 |
    | ``w_s`` | ``swing_weight`` | ``e_s = min((θ_eq / swing_scale)², 1)`` | 1 |
    | ``w_a`` | ``action_rate_weight`` | ``e_a``, the squared action change | 0.2 |

    ``d`` is the payload's horizontal distance to the target and ``θ_eq`` the
    swing amplitude equivalent to the swing energy. The time cost makes the
    return measure the time to settle. ``e_v``, the step's progress, is
    potential-based shaping: its episode sum is fixed by the start and end
    distances, so it leaves the best policy unchanged but rewards every step
    of approach.

    Reaching the target adds ``settle_bonus``; a fault costs ``-(steps
    left)``, at least the worst return the rest of the episode could have
    had. Defaults: ``position_scale = 10 m``, ``swing_scale = 0.02 rad``,
    ``settle_bonus = 50``.

    ## Starting State

    Payload at rest and plumb (initial swing configurable) at slew angle
    ``U(-π, π)``, trolley radius ``U(8, 14) m``, rope length ``U(5, 30) m``;
    payload mass ``U(20, 217) t``. Target: slew offset ``U(-0.3, 0.3) rad``,
    trolley radius ``U(8, 14) m``, the same rope length.

    ## Episode End

    - Terminated, success: payload within 0.2 m of the target, ``θ_eq <
      0.01 rad`` and the drives at rest (below 5 % of their top speed), held
      for 3 s (cause 1, ``"success"``).
    - Terminated, fault: the trolley hits an end stop (3, ``"end_stop"``), a
      swing angle exceeds 0.1 rad (4, ``"swing_limit"``), or the state leaves
      the model's domain (5, ``"invalid_state"``).
    - Truncated: the 60 s time limit (2, ``"time_limit"``).

    The control period is 0.1 s (10 Hz, 20 to 60 samples per swing period of
    the 5-30 m ropes) and an episode lasts at most 600 steps: the longest
    default move, 6 m of trolley travel at 10 m/min, takes 36 s.

    Every step's ``info`` holds the same numeric keys, so that replay
    buffers can store them: ``cause`` (the code above, 0 while the episode
    runs; ``metadata["causes"][code]`` is its name), ``is_success``,
    ``episode_return``, ``episode_length`` (steps), ``final_position_error``
    (the payload's distance to the target [m]), ``residual_swing`` (its
    equivalent swing amplitude [rad]), ``residual_swing_mm`` (that amplitude
    as the payload's excursion [mm]), ``peak_swing`` [rad] and
    ``episode_time`` [s]: the episode so far, on the ending step its
    summary. The distance and swing are NaN only for ``"invalid_state"``.
    ``wind`` is the wind velocity at the payload that the step's drag used
    (the value held over its control period, ``[disturbance.wind]``), a
    ``float64`` array ``(x, y, z)`` [m/s] in the building frame the wind's
    ``direction`` is given in (``x`` along the bridge at ``φ = 0``, ``y``
    toward ``φ = π/2``, ``z`` up; horizontal, so ``z = 0``), zeros without
    wind. In the first episode after ``reset(seed=s)``, step ``k``'s is row
    ``k - 1`` of ``cranegym._native.disturbance_series`` for seed ``s``.
    ``task_version`` counts the task changes (``set_task`` of the vector
    envs, ``docs/task.md``, "Curriculum") the episode's config has had, 0
    without any. ``reset`` returns an empty info.

    ## Arguments

    ```python
    import gymnasium as gym
    import cranegym

    env = gym.make("cranegym/PolarCrane-v0")                      # default preset
    env = gym.make("cranegym/PolarCrane-v0", config="tower_crane")
    env = gym.make("cranegym/PolarCrane-v0", config="my_crane.toml",
                   task={"time_limit": 60.0}, randomize={"payload_mass": 1.5e5})
    ```

    - ``config``: a preset name (``cranegym.presets()``) or a TOML file.
    - ``render_mode``: ``None`` or ``"rgb_array"`` (top and side views).
    - ``**overrides``: config sections as dicts, or dotted keys; unknown keys
      inside a section and invalid values raise :class:`cranegym.ConfigError`.
      A keyword that is neither a parameter nor a section raises
      ``TypeError`` with the closest name (every front end alike).

    ## Version History

    - v0: initial version. Before the first release it gained the fine
      position errors (entries 15-18), the rope-length estimate ``l̂`` and the
      residual action mode (``task={"action_mode": "residual"}``), and
      every step's info the same numeric keys (``cause`` a code; before, the
      keys came on the ending step only, with ``cause`` a name), then the
      step's ``wind``. It
      pickles and deep-copies (``pickle``, ``copy.deepcopy``, and so
      ``gym.make``'s wrapped env): the copy continues the trajectory bit for
      bit (its crane and RNG streams, gymnasium's ``np_random``, the render
      trace). A closed env raises :class:`cranegym.StateError`.
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": 10, "causes": CAUSES}

    def __init__(self, config: str = "polar_crane", render_mode: str | None = None, **overrides: Any) -> None:
        check_render_mode(render_mode)
        check_overrides(type(self), overrides)
        self._batch = BatchAdapter(InProcess(num_threads=1), config, 1, 0, "disabled", overrides)
        self.config: dict[str, Any] = self._batch.config
        self.observation_space = self._batch.observation_space
        self.action_space = self._batch.action_space
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self._batch.dt)}
        self._needs_reset = True
        self._seeded = False
        # Payload path for rendering, kept only when rendering.
        self._trace: list[np.ndarray] = []

    def reset(self, *, seed: int | np.integer | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        reset_options(options)
        if seed is not None:
            seed = check_seed(seed)
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            # First reset without a seed: draw one from gymnasium's RNG.
            seed = int(self.np_random.integers(2**63))
        self._seeded = True
        observation = np.empty((1, self._batch.observation_size), dtype=np.float32)
        self._batch.reset(observation, seed)
        self._needs_reset = False
        if self.render_mode is not None:
            self._trace = [self.crane_state]
        return observation[0], {}

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._batch.closed:
            raise _native.StateError("the environment is closed")
        if self._needs_reset:
            raise _native.StateError("call reset() before step()")
        buffers = self._batch.step(self._batch.actions(action))
        terminated, truncated = bool(buffers.terminated[0]), bool(buffers.truncated[0])
        self._needs_reset = terminated or truncated
        if self.render_mode is not None:
            self._trace.append(self.crane_state)
        return buffers.observations[0], float(buffers.rewards[0]), terminated, truncated, buffers.info(0)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn('render() without a render_mode; create the env with render_mode="rgb_array"')
            return None
        from cranegym.render import render_frame

        return render_frame(self.config, self.crane_state, self._batch.targets()[0], self._trace)

    def close(self) -> None:
        self._batch.close()

    @property
    def episode(self) -> dict[str, Any]:
        """This episode's sampled crane parameters, target, time and steps."""
        return self._batch.episode(0)

    @property
    def crane_state(self) -> np.ndarray:
        """The mechanical state ``(φ, r, l, α, β, φ̇, ṙ, l̇, α̇, β̇)``."""
        return self._batch.states()[0]

"""The test oracle of the Rust planner (`env/src/control/plan/`): the time-optimal plan in SciPy, one LP per scenario and axis.

This is the first implementation of `time_optimal`, kept as the oracle the
Rust planner is checked against where both plan (a fixed rope, a single
pendulum, a slow slew: the polar crane's nominal and length_error suites;
`tests/test_time_optimal.py`, `make bench-oracle`). It formulates the success set with
16-gons where the Rust plan has second-order cones, and bisects the
horizon, so it is an independent construction of the same bound.

Each horizontal axis — the slew as an arc at the mean of the start and
target trolley radii with the tangential swing ``β``, the trolley with the
radial swing ``α`` — is the linearised pendulum under its drive
(``docs/baselines.md``, "Time-optimal"): the reference ``u`` shaped by the
first-order lag ``τ`` into the setpoint ``w``; a kinematic drive's speed is
``w``, a force drive's PI loop (the episode's gains) pushes the axis' rigid
mass ``m1`` against the payload's pull ``m2 g θ``::

    ẇ = (u − w) / τ,   m1 ẍ = kp (w − ẋ) + z + m2 g θ,   ż = ki (w − ẋ),
    θ̈ = −(g / l) θ − ẍ / l

discretised exactly under a zero-order hold at the control period
(Da Cruz and Leonardi, Optimal Control Applications and Methods 34 (2013)
191–201, pose the minimum-time swing-free move as such an LP). For a horizon
of ``N`` periods the references ``u_0 … u_{N−1}`` must keep ``|u| ≤
max_speed``, the setpoint's rate ``|u − w| / τ ≤ max_accel`` (so that the
drive's rate limit never engages and the model stays linear) and the PI
force within ``max_force``; at every sample of ``N … N + hold`` with ``u =
0`` the payload must be within the position tolerance, the swing amplitude
``√(θ² + (θ̇/ω)²)`` within the swing tolerance and the drive slower than 5 %
of its top speed. The task's tolerances are on the 2-D distance and on the
amplitude of both swings together, so each axis gets ``1/√2`` of each (the
box inscribed in the disc), and the amplitude circle is replaced by the
inscribed regular polygon of ``POLYGON_SIDES`` sides: both are linear inner
approximations, so a feasible command is a success of the linear model and
the bound is the smallest such horizon. SciPy's HiGHS decides feasibility;
a bisection over ``N`` finds the shortest, and the faster axis is then
solved again at the slower one's horizon so that both hold together.

``time_optimal_robust`` imposes the end conditions on ``ROBUST_ROPES`` rope
lengths across ``±ROBUST_BAND`` of the told one (the pendulum and the force
drive's reaction per length, one command): it bounds the residual swing over
that band of rope lengths.

The plan is for a fixed rope and a single pendulum: configs that hoist during
the move or hang the payload below a hook block are refused.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.sparse as sp

from cranegym import ConfigError

__all__ = [
    "AxisProblem",
    "Plan",
    "Tolerances",
    "axis_problems",
    "check_plannable",
    "continuous_model",
    "min_horizon",
    "plan_scenario",
    "plan_scenarios",
    "solve_axis",
    "tolerances",
]

POLYGON_SIDES = 16
ROBUST_BAND = 0.2
ROBUST_ROPES = 3
# The largest violation of the end conditions, per unit of their tolerances, that counts as none.
FEASIBILITY = 1e-6
# The share of the task's tolerances the plan may use: the nonlinear crane
# (the slew's changing radius, the centrifugal and Coriolis terms) ends a
# few per cent away from the linear model's end state.
MARGIN = 0.9
# The largest slew centrifugal acceleration, as a share of the trolley's acceleration limit, the linearisation may drop.
CENTRIFUGAL_SHARE = 0.1
# A drive is at rest below this fraction of its top speed (env/src/task/mod.rs, AT_REST).
AT_REST = 0.05
# The pendulum states (angle, rate) are the last two of every axis model.
THETA, RATE = -2, -1


@dataclass(frozen=True)
class AxisProblem:
    """One horizontal axis of one scenario, in metres along the axis (the slew as an arc)."""

    force: bool  # a force drive (PI speed loop) or a kinematic one
    lag: float  # τ of the reference shaping [s]
    max_speed: float  # [m/s]
    max_accel: float  # [m/s²]
    max_force: float  # [N]
    kp: float  # PI gains along the axis [N s/m], [N/m]
    ki: float
    base_mass: float  # m1, the axis' rigid mass without the load [kg]
    load: float  # m2, the suspended mass [kg]
    gravity: float  # [m/s²]
    distance: float  # target − start [m]
    swing: tuple[float, float]  # initial swing angle [rad] and rate [rad/s]


@dataclass(frozen=True)
class Tolerances:
    """The success set of one axis: its share of the task's tolerances, the rest speed, the hold."""

    position: float  # [m]
    swing: float  # [rad]
    rest: float  # fraction of max_speed
    hold: int  # samples after the horizon that must stay in the set
    dt: float  # control period [s]
    limit: int  # longest horizon: the time limit less the hold [periods]


@dataclass(frozen=True)
class Plan:
    """The commands of every scenario and the linear model's settle times."""

    tables: np.ndarray  # (episodes, steps, 2) speed references, fractions of max_speed
    horizons: np.ndarray  # (episodes,) periods until both axes are in the success set; -1: infeasible
    settle_time: np.ndarray  # (episodes,) in the evaluation's convention [s]; NaN: infeasible
    solve_seconds: np.ndarray  # (episodes,) wall time of the LPs


def continuous_model(axis: AxisProblem, rope: float) -> tuple[np.ndarray, np.ndarray, int, np.ndarray | None]:
    """``(A, B, w, f)``: the axis' linear model at ``rope``, its setpoint state ``w`` and the force row ``f`` (None: kinematic).

    States: force drive ``(x, ẋ, w, z / m1, θ, θ̇)``, kinematic ``(x, ẋ, θ,
    θ̇)``; ``f s`` is the drive's force per unit of ``m1``.
    """
    g, l, tau = axis.gravity, rope, axis.lag
    if not axis.force:
        a = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, -1.0 / tau, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 1.0 / (l * tau), -g / l, 0.0]])
        b = np.array([[0.0], [1.0 / tau], [0.0], [-1.0 / (l * tau)]])
        return a, b, 1, None
    # The integrator and the force are kept per unit of m1 (accelerations),
    # so that every state is of order one for the LP.
    m1, m2 = axis.base_mass, axis.load
    kp, ki = axis.kp / m1, axis.ki / m1
    force = np.array([0.0, -kp, kp, 1.0, 0.0, 0.0])
    accel = force + np.array([0.0, 0.0, 0.0, 0.0, m2 * g / m1, 0.0])
    a = np.zeros((6, 6))
    a[0, 1] = 1.0
    a[1] = accel
    a[2, 2] = -1.0 / tau
    a[3] = [0.0, -ki, ki, 0.0, 0.0, 0.0]
    a[4, 5] = 1.0
    a[5] = -accel / l
    a[5, 4] -= g / l
    b = np.zeros((6, 1))
    b[2, 0] = 1.0 / tau
    return a, b, 2, force


def _discrete(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The zero-order-hold discretisation: the exponential of the augmented matrix."""
    n = a.shape[0]
    augmented = np.zeros((n + 1, n + 1))
    augmented[:n, :n], augmented[:n, n:] = a, b
    phi = scipy.linalg.expm(augmented * dt)
    return phi[:n, :n], phi[:n, n:]


def _end_rows(axis: AxisProblem, tol: Tolerances, rope: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(G, h)`` with ``G s ≤ h`` the axis' success set at one sample, each row per unit of its tolerance.

    The swing's phase point ``(θ, θ̇/ω)`` lies in the polygon inscribed in
    the amplitude circle, the drive is at rest, and the suspension point is
    within the position tolerance less the payload's whole excursion,
    ``|x − d| + l A ≤ P`` (``A`` read on the polygon's gauge): the payload
    then stays in tolerance at every phase of the free swing, not only
    during the hold, which keeps the plan from timing its settle on a phase.
    """
    omega = math.sqrt(axis.gravity / rope)
    angles = 2.0 * np.pi * np.arange(POLYGON_SIDES) / POLYGON_SIDES
    # The inscribed polygon's sides lie cos(π / sides) of the radius from its centre.
    polygon = np.zeros((POLYGON_SIDES, n))
    polygon[:, THETA], polygon[:, RATE] = np.cos(angles), np.sin(angles) / omega
    gauge = polygon / math.cos(math.pi / POLYGON_SIDES)  # ≥ the amplitude
    offset = np.zeros((1, n))
    offset[0, 0] = 1.0
    speed = np.zeros((1, n))
    speed[0, 1] = 1.0
    rest = tol.rest * axis.max_speed
    rows = np.vstack(
        [(offset + rope * gauge) / tol.position, (-offset + rope * gauge) / tol.position, gauge / tol.swing, speed / rest, -speed / rest]
    )
    d = axis.distance / tol.position
    return rows, np.concatenate([np.full(POLYGON_SIDES, 1.0 + d), np.full(POLYGON_SIDES, 1.0 - d), np.ones(POLYGON_SIDES + 2)])


def _hold_samples(hold: int) -> list[int]:
    """The samples of the hold the end conditions are imposed at: every one of the first second, then every half second.

    With the drive at rest the set is invariant under the free swing (its
    amplitude and the suspension point stay), so only the drive's decay
    after the last reference, within about ``2τ``, needs every sample.
    """
    return sorted({*range(min(hold, 10) + 1), *range(0, hold + 1, 5), hold})


def _chain(
    axis: AxisProblem, tol: Tolerances, rope: float, horizon: int, limits: bool
) -> tuple[sp.spmatrix, sp.spmatrix, sp.spmatrix, sp.spmatrix, np.ndarray]:
    """One rope's chain: dynamics ``E_u u + E_s s = 0``, conditions ``I_u u + I_s s ≤ b + σ``; returns ``(E_u, E_s, I_u, I_s, b)``.

    The states ``s_0 … s_N`` are variables; during the hold the input is 0,
    so its samples are ``A^k s_N`` and its conditions rows on ``s_N`` alone.
    Every row is per unit of its bound. ``limits``: with the drive's rate
    and force limits (the told rope's chain; the rate does not depend on
    the rope, and the force is the told rope's).
    """
    a, b, w, force = continuous_model(axis, rope)
    ad, bd = _discrete(a, b, tol.dt)
    n, holding = a.shape[0], [np.linalg.matrix_power(ad, k) for k in _hold_samples(tol.hold)]
    e_s = sp.kron(sp.eye(horizon, horizon + 1, k=1), sp.eye(n)) - sp.kron(sp.eye(horizon, horizon + 1), ad)
    e_u = -sp.kron(sp.eye(horizon), bd)
    last = sp.eye(1, horizon + 1, k=horizon)  # picks s_N
    g, h = _end_rows(axis, tol, rope, n)
    rows_s, rows_u, bounds = (
        [sp.kron(last, np.vstack([g @ p for p in holding]))],
        [sp.csr_matrix((len(h) * len(holding), horizon))],
        [np.tile(h, len(holding))],
    )
    if limits:
        # The setpoint's rate (u − w) / τ at the start of every period, the hold's first included.
        rate = axis.lag * axis.max_accel
        pick_w = sp.kron(sp.eye(horizon + 1), sp.csr_matrix(np.eye(n)[w])) / rate
        inputs = sp.eye(horizon + 1, horizon) / rate
        rows_s += [-pick_w, pick_w]
        rows_u += [inputs, -inputs]
        bounds.append(np.ones(2 * (horizon + 1)))
    if limits and force is not None:
        per_unit = force / (axis.max_force / axis.base_mass)
        forces = sp.vstack(
            [sp.kron(sp.eye(horizon, horizon + 1), sp.csr_matrix(per_unit)), sp.kron(last, np.array([per_unit @ p for p in holding]))]
        )
        rows_s += [forces, -forces]
        rows_u += [sp.csr_matrix((forces.shape[0], horizon))] * 2
        bounds.append(np.ones(2 * forces.shape[0]))
    return e_u, e_s, sp.vstack(rows_u), sp.vstack(rows_s), np.concatenate(bounds)


def _band_end(axis: AxisProblem, tol: Tolerances, rope: float, horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Another rope's end conditions on its last state: ``s_N = Γ u + A^N s_0``, ``G s_N ≤ h + σ``; returns ``(Γ, A^N s_0, G, h)``.

    The band's ropes need no per-step states (the drive's limits are the
    told rope's), which keeps the robust LP a few variables larger than
    the nominal one.
    """
    a, b, _, _ = continuous_model(axis, rope)
    ad, bd = _discrete(a, b, tol.dt)
    start = np.zeros(a.shape[0])
    start[THETA], start[RATE] = axis.swing
    powers = [np.eye(a.shape[0])]
    for _ in range(horizon):
        powers.append(ad @ powers[-1])
    gamma = np.column_stack([powers[horizon - 1 - j] @ bd[:, 0] for j in range(horizon)]) if horizon else np.zeros((a.shape[0], 0))
    g, h = _end_rows(axis, tol, rope, a.shape[0])
    holding = [np.linalg.matrix_power(ad, k) for k in _hold_samples(tol.hold)]
    return gamma, powers[horizon] @ start, np.vstack([g @ p for p in holding]), np.tile(h, len(holding))


def _assemble(
    axis: AxisProblem, tol: Tolerances, ropes: list[float], horizon: int
) -> tuple[dict[str, Any], list[tuple[float | None, float | None]]]:
    """The LP's constraints and variable bounds: ``u``, the told rope's states, each band rope's ``s_N``, then ``σ``."""
    e_u, e_s, i_u, i_s, b_ub = _chain(axis, tol, ropes[0], horizon, limits=True)
    band = [_band_end(axis, tol, rope, horizon) for rope in ropes[1:]]
    # Variables: u, the told rope's states, each band rope's s_N, σ.
    n = e_s.shape[1] // (horizon + 1)
    band_rows = sum(g.shape[0] for _, _, g, _ in band)
    a_eq = sp.hstack([sp.vstack([e_u, *[gamma for gamma, *_ in band]]), sp.block_diag([e_s, *[-np.eye(n)] * len(band)])])
    a_ub = sp.hstack([sp.vstack([i_u, sp.csr_matrix((band_rows, horizon))]), sp.block_diag([i_s, *[g for _, _, g, _ in band]])])
    problem = {
        "A_ub": sp.hstack([a_ub, -np.ones((a_ub.shape[0], 1))], format="csc"),
        "b_ub": np.concatenate([b_ub, *[h for *_, h in band]]),
        "A_eq": sp.hstack([a_eq, sp.csr_matrix((a_eq.shape[0], 1))], format="csc"),
        "b_eq": np.concatenate([np.zeros(e_s.shape[0]), *[-free for _, free, _, _ in band]]),
    }
    start = np.zeros(n)
    start[THETA], start[RATE] = axis.swing
    free_states = e_s.shape[1] - n + n * len(band)
    bounds = [(-axis.max_speed, axis.max_speed)] * horizon + [(v, v) for v in start] + [(None, None)] * free_states + [(0.0, None)]
    return problem, bounds


def _highs(
    cost: np.ndarray, problem: dict[str, Any], bounds: list[tuple[float | None, float | None]], horizon: int, sigma: int
) -> np.ndarray | None:
    """The references of HiGHS' solution where its violation ``σ`` (variable ``sigma``) is within ``FEASIBILITY``, else None.

    HiGHS' default choice occasionally ends with an unknown status on these
    nearly degenerate LPs; its dual simplex and interior point methods are
    the fallbacks. A point HiGHS reports without optimality still proves
    feasibility where its violation is below the threshold.
    """
    for method in ("highs", "highs-ds", "highs-ipm"):
        result = scipy.optimize.linprog(cost, bounds=bounds, method=method, **problem)
        if result.x is not None and result.x[sigma] <= FEASIBILITY:
            return np.asarray(result.x[:horizon])
        if result.status == 0:
            return None
    return None


def solve_axis(axis: AxisProblem, tol: Tolerances, ropes: list[float], horizon: int) -> np.ndarray | None:
    """The references ``u_0 … u_{N−1}`` [m/s] into the axis' success set at every rope of ``ropes`` (the told one first), or None.

    Rather than asking HiGHS whether the conditions can hold, which it
    answers unreliably near the boundary, the LP minimises their largest
    violation ``σ ≥ 0`` (per unit of each bound; always feasible): the
    horizon is feasible where ``σ`` is below ``FEASIBILITY``.
    """
    problem, bounds = _assemble(axis, tol, ropes, horizon)
    cost = np.zeros(len(bounds))
    cost[-1] = 1.0
    return _highs(cost, problem, bounds, horizon, len(bounds) - 1)


def min_horizon(axis: AxisProblem, tol: Tolerances, ropes: list[float], low: int, guess: int) -> tuple[int, np.ndarray | None]:
    """The shortest feasible horizon above ``low`` (infeasible, or -1) and its references, bisected up from ``guess``; (-1, None): none.

    From rest feasibility is monotone in the horizon (a longer one can wait
    a period at the start), so a bisection finds the shortest; with an
    initial swing waiting shifts its phase, and the bisection's horizon is
    feasible but may exceed the shortest by a few periods.
    """
    high = min(max(guess, low + 1), tol.limit)
    while (solution := solve_axis(axis, tol, ropes, high)) is None:
        if high >= tol.limit:
            return -1, None
        low, high = high, min(2 * high, tol.limit)
    while high - low > 1:
        middle = (low + high) // 2
        candidate = solve_axis(axis, tol, ropes, middle)
        if candidate is None:
            low = middle
        else:
            high, solution = middle, candidate
    return high, solution


def _trapezoid(length: float, speed: float, accel: float) -> float:
    """The rigid time-optimal rest-to-rest move over ``length`` [s] (env/src/control/profile.rs)."""
    return length / speed + speed / accel if length * accel >= speed * speed else 2.0 * math.sqrt(length / accel)


def _bracket(axis: AxisProblem, tol: Tolerances, rope: float) -> tuple[int, int]:
    """Horizons that usually bracket the shortest.

    Below: the rigid trapezoid over the distance less the tolerance. Above:
    the whole trapezoid, half a swing period (ZV's delay) and twice the lag.
    """
    low = _trapezoid(max(abs(axis.distance) - tol.position, 0.0), axis.max_speed, axis.max_accel)
    high = _trapezoid(abs(axis.distance), axis.max_speed, axis.max_accel) + math.pi * math.sqrt(rope / axis.gravity) + 2.0 * axis.lag
    return math.floor(low / tol.dt) - 1, math.ceil(high / tol.dt)


def _shortest(axis: AxisProblem, tol: Tolerances, rope: float) -> tuple[int, np.ndarray | None]:
    """The axis' shortest horizon at the told rope, bisected in :func:`_bracket` (below it, should its low end be feasible)."""
    low, high = _bracket(axis, tol, rope)
    if low >= 0 and solve_axis(axis, tol, [rope], low) is not None:
        low = -1
    return min_horizon(axis, tol, [rope], low, high)


def axis_problems(document: Mapping[str, Any], scenario: np.ndarray, inputs: Mapping[str, Any]) -> list[AxisProblem]:
    """The slew and trolley problems of one scenario: its row of ``Evaluation.scenarios()`` and of ``plan_inputs()``."""
    crane, drives = document["crane"], document["drives"]
    phi, radius, _, alpha, beta, _, _, _, alpha_rate, beta_rate, _ = scenario
    target, load, kp, ki = inputs["target"], inputs["suspended_mass"], inputs["kp"], inputs["ki"]
    # The PI gains were designed for the rigid inertias at the start radius
    # (DriveGains::design): the trolley's m1 + m2, the slew's J + (m1 + m2) r0².
    trolley_mass = kp[1] / (2.0 * drives["trolley"]["bandwidth"]) - load
    bridge = kp[0] / (2.0 * drives["slew"]["bandwidth"]) - (trolley_mass + load) * radius**2
    arc = 0.5 * (radius + target[1])
    slew_angle = math.remainder(target[0] - phi, 2.0 * math.pi)
    scales = {"slew": arc, "trolley": 1.0}
    masses = {"slew": bridge / arc**2 + trolley_mass, "trolley": trolley_mass}
    distances = {"slew": arc * slew_angle, "trolley": target[1] - radius}
    swings = {"slew": (beta, beta_rate), "trolley": (alpha, alpha_rate)}
    gains = {"slew": (kp[0] / arc**2, ki[0] / arc**2), "trolley": (kp[1], ki[1])}
    problems = []
    for name in ("slew", "trolley"):
        drive, scale = drives[name], scales[name]
        problems.append(
            AxisProblem(
                force=drive["kind"] == "force",
                lag=drive["time_constant"],
                max_speed=drive["max_speed"] * scale,
                max_accel=drive["max_accel"] * scale,
                max_force=drive["max_force"] / scale,
                kp=gains[name][0],
                ki=gains[name][1],
                base_mass=masses[name],
                load=load,
                gravity=crane["gravity"],
                distance=distances[name],
                swing=swings[name],
            )
        )
    return problems


def tolerances(document: Mapping[str, Any]) -> Tolerances:
    """One axis' share of a config's success set.

    ``MARGIN/√2`` of the position and swing tolerances (``1/√2``: the box
    inscribed in their discs) and ``MARGIN`` of the rest speed.
    """
    task, dt = document["task"], document["sim"]["dt"]
    hold = math.ceil(task["hold_time"] / dt - 1e-9)
    share = MARGIN / math.sqrt(2.0)
    limit = math.floor(task["time_limit"] / dt + 1e-9) - hold
    return Tolerances(task["position_tolerance"] * share, task["swing_tolerance"] * share, AT_REST * MARGIN, hold, dt, limit)


def check_plannable(document: Mapping[str, Any]) -> None:
    """Refuses a config the plan is not exact for: hoisting, a hook block, commanded hoist, non-speed actions, a fast slew."""
    task, crane = document["task"], document["crane"]
    rules = {
        "task.axes": (task["axes"], "slew_trolley", "the slew and trolley commanded, the hoist still"),
        "task.action_mode": (task["action_mode"], "speed", "speed references"),
        "task.target.rope_offset": (task["target"]["rope_offset"], 0.0, "a fixed rope (no hoisting during the move)"),
        "crane.rigging_length": (crane["rigging_length"], 0.0, "a single pendulum (no hook block)"),
        "randomize.rigging_length": (document["randomize"].get("rigging_length"), None, "a single pendulum (no hook block)"),
    }
    for field, (value, allowed, rule) in rules.items():
        if value != allowed:
            raise ConfigError(
                f"time_optimal plans the linearised single pendulum on a fixed rope: {field} = {value!r}, expected {allowed!r} ({rule})"
            )
    # The linearisation drops the slew's centrifugal acceleration r φ̇²,
    # which must stay small beside the trolley's (the polar crane: 4.8 %;
    # the tower crane: 70 %, where the plans leave 0.07 rad of swing).
    radius = max(abs(crane["trolley_min"]), abs(crane["trolley_max"]))
    centrifugal = radius * document["drives"]["slew"]["max_speed"] ** 2
    limit = CENTRIFUGAL_SHARE * document["drives"]["trolley"]["max_accel"]
    if centrifugal > limit:
        raise ConfigError(
            f"time_optimal linearises about a slow slew: the centrifugal acceleration at top slew speed and the largest radius, "
            f"{centrifugal:.3g} m/s², must stay within {CENTRIFUGAL_SHARE:.0%} of drives.trolley.max_accel ({limit:.3g} m/s²)"
        )


def plan_scenario(document: Mapping[str, Any], scenario: np.ndarray, inputs: Mapping[str, Any], robust: bool) -> tuple[np.ndarray, int]:
    """The speed references (fractions of max_speed, shape ``(steps, 2)``) of one scenario and their horizon (-1: infeasible)."""
    tol = tolerances(document)
    told = float(scenario[2]) * (1.0 + float(inputs["rope_estimate_error"]))
    half_period = math.ceil(math.pi * math.sqrt(told / document["crane"]["gravity"]) / tol.dt)
    axes = axis_problems(document, scenario, inputs)
    found = [_shortest(axis, tol, told) for axis in axes]
    ropes = [told]
    if robust and all(h >= 0 for h, _ in found):
        # The band's constraints contain the nominal ones: no shorter than
        # the nominal horizon, and about half a period longer (as ZVD is than ZV).
        band = np.linspace(-ROBUST_BAND, ROBUST_BAND, ROBUST_ROPES)
        ropes = [told, *(told * (1.0 + band[band != 0.0]))]
        found = [min_horizon(axis, tol, ropes, h - 1, h + half_period) for axis, (h, _) in zip(axes, found, strict=True)]
    if any(horizon < 0 for horizon, _ in found):
        return np.zeros((0, 2)), -1
    # Both axes must hold their sets together: the faster one again at the
    # slower one's horizon (or later, where waiting shifts an initial swing).
    for horizon in range(max(h for h, _ in found), tol.limit + 1):
        commands = [u if h == horizon else solve_axis(axis, tol, ropes, horizon) for axis, (h, u) in zip(axes, found, strict=True)]
        if all(u is not None for u in commands):
            columns = [np.asarray(u) / axis.max_speed for axis, u in zip(axes, commands, strict=True)]
            return np.clip(np.column_stack(columns), -1.0, 1.0).reshape(horizon, 2), horizon
    return np.zeros((0, 2)), -1


def plan_scenarios(document: Mapping[str, Any], scenarios: np.ndarray, inputs: Mapping[str, np.ndarray], robust: bool = False) -> Plan:
    """The plans of every scenario: rows of ``Evaluation.scenarios()`` and the arrays of ``Evaluation.plan_inputs()``.

    One scenario after another in this process: HiGHS holds the GIL, and
    worker processes would have to import the caller's main module.
    """
    check_plannable(document)
    tables, horizons, seconds = [], [], []
    for i, scenario in enumerate(scenarios):
        start = time.perf_counter()
        table, horizon = plan_scenario(document, scenario, {key: np.asarray(value)[i] for key, value in inputs.items()}, robust)
        seconds.append(time.perf_counter() - start)
        tables.append(table)
        horizons.append(horizon)
    padded = np.zeros((len(tables), max(len(t) for t in tables), 2), dtype=np.float32)
    for i, table in enumerate(tables):
        padded[i, : len(table)] = table
    steps = np.array(horizons)
    # The evaluation's settle time starts with the period that led into the set.
    settle = np.where(steps >= 0, np.maximum(steps - 1, 0) * document["sim"]["dt"], np.nan)
    return Plan(padded, steps, settle, np.array(seconds))

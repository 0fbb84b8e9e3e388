"""The crane model and transfer task written with numpy, vectorized over envs.

This is the baseline of the benchmarks — the same equations, drives, RK4 and
task as the Rust core, written the way a Python user would: arrays of shape
``(n, ...)``, batched ``np.linalg.solve`` for the coupled rows. It doubles as
an independent reference: ``tests/test_numpy_reference.py`` steps it side by
side with the Rust batch from identical states and checks they agree.

It reads the same config dict (``cranegym.load_config``). Episodes are drawn
from numpy's generator, so they differ from the Rust batch's draws;
:meth:`NumpyCraneBatch.load_episodes` copies the Rust episodes in for
alignment.
"""

from __future__ import annotations

from typing import Any

import numpy as np

PHI, R, L, ALPHA, BETA = range(5)
CAUSE = {"running": 0, "success": 1, "time_limit": 2, "end_stop": 3, "swing_limit": 4, "invalid_state": 5}


def _sample(dist: Any, rng: np.random.Generator, n: int) -> np.ndarray:
    if isinstance(dist, (int, float)):
        return np.full(n, float(dist))
    ((kind, values),) = dist.items()
    if kind == "uniform":
        return rng.uniform(values[0], values[1], n)
    if kind == "loguniform":
        return np.exp(rng.uniform(np.log(values[0]), np.log(values[1]), n))
    return rng.choice(np.asarray(values, dtype=float), n)


class NumpyCraneBatch:
    """``n`` crane environments as numpy arrays (same-step autoreset)."""

    def __init__(self, config: dict[str, Any], num_envs: int, seed: int = 0) -> None:
        self.c = config
        self.n = num_envs
        self.rng = np.random.default_rng(seed)
        self.kinds = [config["drives"][a]["kind"] for a in ("slew", "trolley", "hoist")]
        self.drives = [config["drives"][a] for a in ("slew", "trolley", "hoist")]
        self.axes = 2 if config["task"]["axes"] == "slew_trolley" else 3
        self.dt = config["sim"]["dt"]
        self.substeps = config["sim"]["substeps"]
        self.episode_steps = round(config["task"]["time_limit"] / self.dt)
        crane = config["crane"]
        self.p = {k: np.full(num_envs, float(v)) for k, v in crane.items()}
        self.q = np.zeros((num_envs, 5))
        self.qd = np.zeros((num_envs, 5))
        self.w = np.zeros((num_envs, 3))
        self.z = np.zeros((num_envs, 3))
        self.target = np.zeros((num_envs, 3))
        self.kp = np.zeros((num_envs, 3))
        self.ki = np.zeros((num_envs, 3))
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self.hold = np.zeros(num_envs)
        self.previous = np.zeros((num_envs, 3))
        self.error = np.zeros((num_envs, 2))
        self.reset(np.ones(num_envs, dtype=bool))

    # --- episodes -------------------------------------------------------
    def reset(self, mask: np.ndarray) -> None:
        m = int(mask.sum())
        if m == 0:
            return
        for name, dist in self.c["randomize"].items():
            self.p[name][mask] = _sample(dist, self.rng, m)
        start, target = self.c["task"]["start"], self.c["task"]["target"]
        q = np.zeros((m, 5))
        q[:, PHI] = _sample(start["slew"], self.rng, m)
        q[:, R] = _sample(start["trolley"], self.rng, m)
        q[:, L] = _sample(start["rope"], self.rng, m)
        q[:, ALPHA] = _sample(start["swing_radial"], self.rng, m)
        q[:, BETA] = _sample(start["swing_tangential"], self.rng, m)
        t = np.stack(
            [
                q[:, PHI] + _sample(target["slew_offset"], self.rng, m),
                _sample(target["trolley"], self.rng, m),
                q[:, L] + _sample(target["rope_offset"], self.rng, m),
            ],
            axis=1,
        )
        self._start(mask, q, t)

    def load_episodes(self, states: np.ndarray, targets: np.ndarray, params: list[dict[str, float]]) -> None:
        """Starts every env from a given state, target and parameter set."""
        for name in self.p:
            self.p[name][:] = [p[name] for p in params]
        self._start(np.ones(self.n, dtype=bool), states[:, :5], targets, states[:, 5:])

    def _start(self, mask, q, target, qd=None) -> None:
        self.q[mask] = q
        self.qd[mask] = 0.0 if qd is None else qd
        self.target[mask] = target
        p = {k: v[mask] for k, v in self.p.items()}
        m12 = p["trolley_mass"] + p["payload_mass"]
        inertia = np.stack([p["bridge_inertia"] + m12 * q[:, R] ** 2, m12, p["payload_mass"] + p["hoist_mass"]], axis=1)
        bandwidth = np.array([d["bandwidth"] for d in self.drives])
        self.kp[mask] = 2.0 * bandwidth * inertia
        self.ki[mask] = bandwidth**2 * inertia
        self.w[mask] = 0.0
        self.z[mask] = 0.0
        self.z[mask, L] = -p["payload_mass"] * p["gravity"]
        self.steps[mask] = 0
        self.hold[mask] = 0.0
        self.previous[mask] = 0.0
        self.error[mask] = self._payload_error(self.q[mask], self.target[mask])

    # --- dynamics -------------------------------------------------------
    def _mass_and_bias(self, q, qd, p):
        sa, ca, sb, cb = np.sin(q[:, ALPHA]), np.cos(q[:, ALPHA]), np.sin(q[:, BETA]), np.cos(q[:, BETA])
        r, l = q[:, R], q[:, L]
        om, rd, ld, ad, bd = qd.T
        x, y = r + l * sa * cb, l * sb
        xd = rd + ld * sa * cb + l * ad * ca * cb - l * bd * sa * sb
        yd = ld * sb + l * bd * cb
        zero, one = np.zeros_like(r), np.ones_like(r)
        jac = np.stack(
            [
                np.stack([-y, one, sa * cb, l * ca * cb, -l * sa * sb], axis=1),
                np.stack([x, zero, sb, zero, l * cb], axis=1),
                np.stack([zero, zero, -ca * cb, l * sa * cb, l * ca * sb], axis=1),
            ],
            axis=1,
        )
        a2b2 = ad * ad + bd * bd
        bias = np.stack(
            [
                2 * ld * ad * ca * cb - 2 * ld * bd * sa * sb - l * a2b2 * sa * cb - 2 * l * ad * bd * ca * sb - 2 * om * yd - om * om * x,
                2 * ld * bd * cb - l * bd * bd * sb + 2 * om * xd - om * om * y,
                2 * ld * ad * sa * cb + 2 * ld * bd * ca * sb + l * a2b2 * ca * cb - 2 * l * ad * bd * sa * sb + p["gravity"],
            ],
            axis=1,
        )
        m2 = p["payload_mass"][:, None, None]
        mass = m2 * np.einsum("nki,nkj->nij", jac, jac)
        h = p["payload_mass"][:, None] * np.einsum("nki,nk->ni", jac, bias)
        m1 = p["trolley_mass"]
        mass[:, PHI, PHI] += p["bridge_inertia"] + m1 * r * r
        mass[:, R, R] += m1
        mass[:, L, L] += p["hoist_mass"]
        h[:, PHI] += 2 * m1 * r * om * rd
        h[:, R] -= m1 * r * om * om
        return mass, h

    def _damping(self, qd):
        p = self.p
        c = np.stack([p["slew_damping"], p["trolley_damping"], p["hoist_damping"], p["swing_damping"], p["swing_damping"]], axis=1)
        return -c * qd

    def _kinematic_swing(self, q, qd, u):
        p = self.p
        sa, ca, sb, cb = np.sin(q[:, ALPHA]), np.cos(q[:, ALPHA]), np.sin(q[:, BETA]), np.cos(q[:, BETA])
        r, l = q[:, R], q[:, L]
        om, rd, ld, ad, bd = qd.T
        omd, rdd = u[:, 0], u[:, 1]
        g = p["gravity"]
        om2 = om * om
        # fmt: off
        # The two sums stay wrapped as sums rather than one term a line.
        alpha_row = (
            -g * sa + (r * om2 - rdd) * ca + l * om2 * sa * ca * cb + 2 * l * ad * bd * sb + 2 * l * om * bd * ca * cb
            + l * omd * ca * sb - 2 * ld * ad * cb + 2 * ld * om * ca * sb
        )
        beta_row = (
            -g * ca * sb + (rdd - r * om2) * sa * sb - (r * omd + 2 * rd * om) * cb - l * omd * sa - l * ad * ad * sb * cb
            - 2 * l * ad * om * ca * cb * cb + l * om2 * ca * ca * sb * cb - 2 * ld * bd - 2 * ld * om * sa
        )
        # fmt: on
        damping = p["swing_damping"] / (p["payload_mass"] * l * l)
        return alpha_row / (l * cb) - damping * ad / (cb * cb), beta_row / l - damping * bd

    def _accelerations(self, q, qd, u):
        if self.kinds == ["kinematic"] * 3:
            add, bdd = self._kinematic_swing(q, qd, u)
            return np.column_stack([u, add, bdd])
        mass, h = self._mass_and_bias(q, qd, self.p)
        rhs = self._damping(qd) - h
        known = [i for i in range(3) if self.kinds[i] == "kinematic"]
        free = [i for i in range(5) if i not in known]
        for i in range(3):
            if self.kinds[i] == "force":
                rhs[:, i] += u[:, i]
        if known:
            rhs -= np.einsum("nik,nk->ni", mass[:, :, known], u[:, known])
        qdd = np.zeros_like(qd)
        qdd[:, known] = u[:, known]
        qdd[:, free] = np.linalg.solve(mass[:, free][:, :, free], rhs[:, free, None])[..., 0]
        return qdd

    # --- drives ---------------------------------------------------------
    def _shaped_rate(self, axis, command, x):
        d = self.drives[axis]
        return np.clip((command - x) / d["time_constant"], -d["max_accel"], d["max_accel"])

    def _derivative(self, y, command):
        q, qd, w, z = y[:, :5], y[:, 5:10], y[:, 10:13], y[:, 13:16]
        u = np.zeros((self.n, 3))
        dw = np.zeros((self.n, 3))
        dz = np.zeros((self.n, 3))
        for axis in range(3):
            if self.kinds[axis] == "kinematic":
                u[:, axis] = self._shaped_rate(axis, command[:, axis], qd[:, axis])
            else:
                error = w[:, axis] - qd[:, axis]
                demand = self.kp[:, axis] * error + z[:, axis]
                limit = self.drives[axis]["max_force"]
                force = np.clip(demand, -limit, limit)
                u[:, axis] = force
                dw[:, axis] = self._shaped_rate(axis, command[:, axis], w[:, axis])
                dz[:, axis] = self.ki[:, axis] * error + (force - demand) * (self.ki[:, axis] / self.kp[:, axis])
        return np.concatenate([qd, self._accelerations(q, qd, u), dw, dz], axis=1)

    def _stops(self, y):
        """Clamps trolley and rope at their limits with the inelastic stop of the core."""
        hit_trolley = np.zeros(self.n, dtype=bool)
        for axis, low, high in ((R, self.p["trolley_min"], self.p["trolley_max"]), (L, self.p["rope_min"], self.p["rope_max"])):
            position = y[:, axis]
            bound = np.where(position < low, low, np.where(position > high, high, np.nan))
            hit = ~np.isnan(bound)
            if axis == R:
                hit_trolley = hit
            if not hit.any():
                continue
            y[hit, axis] = bound[hit]
            rate = y[:, 5 + axis]
            moving_out = hit & (((bound == low) & (rate < 0)) | ((bound == high) & (rate > 0)))
            for i in np.flatnonzero(moving_out):
                q, qd = y[i : i + 1, :5], y[i : i + 1, 5:10]
                mass, _ = self._mass_and_bias(q, qd, {k: v[i : i + 1] for k, v in self.p.items()})
                known = [k for k in range(3) if self.kinds[k] == "kinematic" or k == axis]
                free = [k for k in range(5) if k not in known]
                jump = np.zeros(5)
                jump[axis] = -rate[i]
                jump[free] = np.linalg.solve(mass[0][np.ix_(free, free)], -mass[0][np.ix_(free, known)] @ jump[known])
                y[i, 5:10] += jump
                y[i, 5 + axis] = 0.0
        return hit_trolley

    # --- task -----------------------------------------------------------
    def _payload_error(self, q, target):
        sa, sb, cb = np.sin(q[:, ALPHA]), np.sin(q[:, BETA]), np.cos(q[:, BETA])
        delta = target[:, 0] - q[:, PHI]
        x = q[:, R] + q[:, L] * sa * cb
        y = q[:, L] * sb
        return np.stack([target[:, 1] * np.cos(delta) - x, target[:, 1] * np.sin(delta) - y], axis=1)

    def _amplitude(self):
        l, ca, cb = self.q[:, L], np.cos(self.q[:, ALPHA]), np.cos(self.q[:, BETA])
        ad, bd = self.qd[:, ALPHA], self.qd[:, BETA]
        g = self.p["gravity"]
        energy = 0.5 * l * l * (ad * ad * cb * cb + bd * bd) + g * l * (1 - ca * cb)
        return 2 * np.arcsin(np.minimum(np.sqrt(np.maximum(energy / (2 * g * l), 0.0)), 1.0))

    def observe(self) -> np.ndarray:
        c, t, d = self.c["crane"], self.c["task"], self.c["drives"]
        q, qd, tg = self.q, self.qd, self.target
        scale = c["trolley_max"] - c["trolley_min"]
        wrapped = np.mod(tg[:, 0] - q[:, PHI], 2 * np.pi)
        wrapped = np.where(wrapped > np.pi, wrapped - 2 * np.pi, wrapped)
        rate_scale = t["swing_limit"] * np.sqrt(self.p["gravity"] / q[:, L])
        columns = [
            q[:, R] / max(abs(c["trolley_min"]), abs(c["trolley_max"])),
            (tg[:, 1] - q[:, R]) / (c["trolley_max"] - c["trolley_min"]),
            wrapped / np.pi,
            tg[:, 1] * wrapped / scale,
            q[:, L] / c["rope_max"],
            (tg[:, 2] - q[:, L]) / (c["rope_max"] - c["rope_min"]),
            qd[:, PHI] / d["slew"]["max_speed"],
            qd[:, R] / d["trolley"]["max_speed"],
            qd[:, L] / d["hoist"]["max_speed"],
            q[:, ALPHA] / t["swing_limit"],
            q[:, BETA] / t["swing_limit"],
            qd[:, ALPHA] / rate_scale,
            qd[:, BETA] / rate_scale,
            self.error[:, 0] / scale,
            self.error[:, 1] / scale,
        ]
        fine = t["fine_scale"]
        columns += [
            np.tanh((tg[:, 1] - q[:, R]) / fine),
            np.tanh(tg[:, 1] * wrapped / fine),
            np.tanh(self.error[:, 0] / fine),
            np.tanh(self.error[:, 1] / fine),
        ]
        obs = np.clip(np.stack(columns, axis=1), -1.0, 1.0)
        time_left = np.clip(1.0 - self.steps / self.episode_steps, 0.0, 1.0)
        return np.concatenate([obs, self.previous[:, : self.axes], time_left[:, None]], axis=1).astype(np.float32)

    def _integrate(self, command: np.ndarray) -> np.ndarray:
        """One control period of RK4 substeps under ``command``; where an end stop was hit."""
        h = self.dt / self.substeps
        y = np.concatenate([self.q, self.qd, self.w, self.z], axis=1)
        end_stop = np.zeros(self.n, dtype=bool)
        for _ in range(self.substeps):
            k1 = self._derivative(y, command)
            k2 = self._derivative(y + 0.5 * h * k1, command)
            k3 = self._derivative(y + 0.5 * h * k2, command)
            k4 = self._derivative(y + h * k3, command)
            y = y + (k1 + 2 * (k2 + k3) + k4) * (h / 6)
            end_stop |= self._stops(y)
        self.q, self.qd, self.w, self.z = y[:, :5].copy(), y[:, 5:10].copy(), y[:, 10:13].copy(), y[:, 13:16].copy()
        return end_stop

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        t = self.c["task"]
        applied = np.zeros((self.n, 3))
        applied[:, : self.axes] = np.clip(actions, -1.0, 1.0)
        scale = np.array([d["max_speed"] for d in self.drives])
        command = applied * scale
        if self.axes == 2:
            hoist = self.drives[2]
            error = self.target[:, 2] - self.q[:, L]
            speed = np.minimum(
                np.minimum(hoist["max_speed"], np.sqrt(2 * hoist["max_accel"] * np.abs(error))),
                np.abs(error) / (2 * hoist["time_constant"]),
            )
            command[:, 2] = np.sign(error) * speed
        end_stop = self._integrate(command)
        self.steps += 1
        invalid = ~np.isfinite(np.concatenate([self.q, self.qd], axis=1)).all(axis=1) | (np.abs(self.q[:, BETA]) >= np.radians(85.0))

        w = t["reward"]
        previous_distance = np.sqrt((self.error**2).sum(axis=1))
        self.error = self._payload_error(self.q, self.target)
        distance = np.sqrt((self.error**2).sum(axis=1))
        amplitude = self._amplitude()
        change = applied[:, : self.axes] - self.previous[:, : self.axes]
        self.previous = applied
        e_p = np.minimum(distance / w["position_scale"], 1.0)
        crane, drives = self.c["crane"], self.c["drives"]
        speed_scale = drives["trolley"]["max_speed"] + drives["slew"]["max_speed"] * max(
            abs(crane["trolley_min"]), abs(crane["trolley_max"])
        )
        e_v = np.clip((distance - previous_distance) / (speed_scale * self.dt), -1.0, 1.0)
        e_s = np.minimum((amplitude / w["swing_scale"]) ** 2, 1.0)
        e_a = (change**2).sum(axis=1) / (4.0 * self.axes)
        weights = w["time_weight"], w["position_weight"], w["progress_weight"], w["swing_weight"], w["action_rate_weight"]
        reward = -(weights[0] + weights[1] * e_p + weights[2] * e_v + weights[3] * e_s + weights[4] * e_a) / sum(weights)
        swing = np.maximum(np.abs(self.q[:, ALPHA]), np.abs(self.q[:, BETA]))
        max_speed = np.array([d["max_speed"] for d in self.drives])
        at_rest = (np.abs(self.qd[:, :3]) <= 0.05 * max_speed).all(axis=1)
        in_tolerance = (distance <= t["position_tolerance"]) & (amplitude <= t["swing_tolerance"]) & at_rest
        self.hold = np.where(in_tolerance, self.hold + self.dt, 0.0)
        success = ~invalid & ~end_stop & (swing <= t["swing_limit"]) & (self.hold >= t["hold_time"] - 0.5 * self.dt)
        fault = invalid | end_stop | (swing > t["swing_limit"])
        steps_left = self.episode_steps - self.steps
        reward = np.where(invalid, -1.0, reward)
        reward = reward + np.where(success, w["settle_bonus"], 0.0) - np.where(fault, np.maximum(steps_left, 0), 0.0)
        terminated = success | fault
        truncated = ~terminated & (steps_left <= 0)
        obs = self.observe()
        done = terminated | truncated
        if done.any():
            self.reset(done)
            obs[done] = self.observe()[done]
        return obs, reward.astype(np.float32), terminated, truncated


# --- the hook block and rigging (double pendulum) ------------------------
# An independent reference for the Rust hook model (env/src/model/dynamics/hook.rs):
# the Rust code assembles M q̈ + h from the bodies' Jacobians and bias
# accelerations (d'Alembert); here the same Lagrangian is written from the
# bodies' positions and its equations are formed from Lagrange's equations,
# with the derivatives of T taken by complex steps (exact to rounding).

_CSTEP = 1e-30


def _hook_jacobians(p: dict[str, float], q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bridge-frame Jacobians ``∂v/∂q̇`` of the hook and the payload, shape (..., 3, 7), for real or complex ``q`` (..., 7)."""
    _, r, l, a1, b1, a2, b2 = np.moveaxis(q, -1, 0)
    d = p["rigging_length"]

    def rope(a, b):
        sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
        return np.stack([sa * cb, sb, -ca * cb], -1), np.stack([ca * cb, 0 * a, sa * cb], -1), np.stack([-sa * sb, cb, ca * sb], -1)

    u1, u1a, u1b = rope(a1, b1)
    u2, u2a, u2b = rope(a2, b2)
    trolley = np.stack([r, 0 * r, 0 * r], -1)
    hook = trolley + l[..., None] * u1
    load = hook + d * u2
    zero = np.zeros_like(hook)
    e_r = np.stack([1 + 0 * r, 0 * r, 0 * r], -1)

    def slew(pos):  # e_z × ρ: the velocity of a point turning with the bridge
        return np.stack([-pos[..., 1], pos[..., 0], 0 * pos[..., 0]], -1)

    jh = np.stack([slew(hook), e_r, u1, l[..., None] * u1a, l[..., None] * u1b, zero, zero], -1)
    jp = np.stack([slew(load), e_r, u1, l[..., None] * u1a, l[..., None] * u1b, d * u2a, d * u2b], -1)
    return jh, jp


def hook_mass_matrix(p: dict[str, float], q: np.ndarray) -> np.ndarray:
    """``M(q)`` of ``T = ½ q̇ᵀ M q̇`` (bridge, trolley, hoist, hook block, payload), shape (..., 7, 7)."""
    jh, jp = _hook_jacobians(p, q)
    mass = p["hook_mass"] * np.einsum("...ki,...kj->...ij", jh, jh) + p["payload_mass"] * np.einsum("...ki,...kj->...ij", jp, jp)
    r = q[..., R]
    mass[..., PHI, PHI] += p["bridge_inertia"] + p["trolley_mass"] * r * r
    mass[..., R, R] += p["trolley_mass"]
    mass[..., L, L] += p["hoist_mass"]
    return mass


def _hook_potential_gradient(p: dict[str, float], q: np.ndarray) -> np.ndarray:
    """``∂V/∂q`` of ``V = g (m_h z_h + m_p z_p)``."""
    _, _, l, a1, b1, a2, b2 = q
    g, mh, mp, d = p["gravity"], p["hook_mass"], p["payload_mass"], p["rigging_length"]
    m = mh + mp
    grad = np.zeros(7)
    grad[L] = -g * m * np.cos(a1) * np.cos(b1)
    grad[ALPHA] = g * m * l * np.sin(a1) * np.cos(b1)
    grad[BETA] = g * m * l * np.cos(a1) * np.sin(b1)
    grad[5] = g * mp * d * np.sin(a2) * np.cos(b2)
    grad[6] = g * mp * d * np.cos(a2) * np.sin(b2)
    return grad


def hook_mass_and_bias(p: dict[str, float], q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``M`` and ``h = Ṁ q̇ − ∂T/∂q + ∂V/∂q`` from Lagrange's equations."""
    # One batch of complex points: q + iε q̇ gives Ṁ = Σ_k ∂M/∂q_k q̇_k, and
    # q + iε e_i the partial derivatives ∂M/∂q_i (for ∂T/∂q_i = ½ q̇ᵀ ∂M/∂q_i q̇).
    points = np.repeat(q[None, :].astype(complex), 9, axis=0)
    points[1] += 1j * _CSTEP * qd
    points[2:] += 1j * _CSTEP * np.eye(7)
    masses = hook_mass_matrix(p, points)
    mass = masses[0].real
    mass_rate = masses[1].imag / _CSTEP
    dT_dq = 0.5 * np.einsum("i,kij,j->k", qd, masses[2:].imag / _CSTEP, qd)
    return mass, mass_rate @ qd - dT_dq + _hook_potential_gradient(p, q)


def hook_accelerations(p: dict[str, float], kinds: list[str], q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``q̈`` for axis inputs ``u`` (acceleration of a kinematic axis, force of a force axis), swing damping on each angle."""
    mass, h = hook_mass_and_bias(p, q, qd)
    c = p["swing_damping"]
    damping = -np.array([p["slew_damping"], p["trolley_damping"], p["hoist_damping"], c, c, c, c]) * qd
    rhs = damping - h
    known = [i for i in range(3) if kinds[i] == "kinematic"]
    free = [i for i in range(7) if i not in known]
    for i in range(3):
        if kinds[i] == "force":
            rhs[i] += u[i]
    qdd = np.zeros(7)
    qdd[known] = u[known]
    rhs = rhs - mass[:, known] @ u[known]
    qdd[free] = np.linalg.solve(mass[np.ix_(free, free)], rhs[free])
    return qdd


def hook_substeps(p: dict[str, float], rope: float, dt: float, fewest: int) -> int:
    """RK4 substeps of a control period ``dt`` that give the hook block's fast
    swing at ``rope`` 10 per period, at least ``fewest`` (``docs/model.md``):
    its frequency from the eigenvalues of ``M⁻¹ K``, the double pendulum's
    mass and stiffness matrices on a fixed support."""
    mh, mp, d, g = p["hook_mass"], p["payload_mass"], p["rigging_length"], p["gravity"]
    m = mh + mp
    mass = np.array([[m * rope**2, mp * rope * d], [mp * rope * d, mp * d**2]])
    stiffness = np.diag([m * g * rope, mp * g * d])
    fast = np.sqrt(np.linalg.eigvals(np.linalg.solve(mass, stiffness)).real.max())
    return max(fewest, int(np.ceil(dt * fast * 10 / (2 * np.pi))))


def simulate_hook(
    p: dict[str, float], kinds: list[str], q0: np.ndarray, qd0: np.ndarray, inputs: np.ndarray, dt: float, substeps: int
) -> tuple[np.ndarray, list[int]]:
    """Open-loop RK4 of the hook model with inputs held per interval: rows
    ``(q, q̇)`` (T + 1, 14), no end stops, and each interval's substeps (at
    least ``substeps``, :func:`hook_substeps` at the interval's shortest rope)."""
    y = np.concatenate([q0, qd0]).astype(float)
    rows, counts = [y.copy()], []

    def f(y, u):
        return np.concatenate([y[7:], hook_accelerations(p, kinds, y[:7], y[7:], u)])

    for u in np.asarray(inputs, dtype=float):
        rope = max(y[2] + min(y[9], 0.0) * dt, p["rope_min"])
        counts.append(hook_substeps(p, rope, dt, substeps))
        h = dt / counts[-1]
        for _ in range(counts[-1]):
            k1 = f(y, u)
            k2 = f(y + 0.5 * h * k1, u)
            k3 = f(y + 0.5 * h * k2, u)
            k4 = f(y + h * k3, u)
            y = y + (k1 + 2 * (k2 + k3) + k4) * (h / 6)
        rows.append(y.copy())
    return np.array(rows), counts

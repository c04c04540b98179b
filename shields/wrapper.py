"""``SafeSetShield``: the Safe Set Algorithm as a Gymnasium wrapper over any rsis env.

Every step it reads the controller's view (``env.unwrapped.controller_view()``: joint state and
the *perceived* humans), scales the joint part of the action to ``u = a · ū``, filters it with
:class:`shields.SafeSetAlgorithm`, scales back (:func:`rsis_gym.actions.filter_joint_action`) and
steps the env. Extra action entries (the
pick-and-place suction command) pass through unchanged.

With a ``predictor`` (any object with ``reset()``, ``update_from_view(view, robot)`` and
``velocity_set()``, e.g. :class:`planners.prediction.ConstantVelocityPredictor` or
:class:`planners.prediction.FeatureModelPredictor`), the shield takes the worst case over the
predictor's uncertainty set ``Γ̇_H`` within the bounds (paper eq. 13) instead of over the bounds
alone: less conservative while the prediction is confident, and only as safe as its set is right.

Info keys added every step: ``shield_active`` (bool), ``shield_phi`` (max φ [m²]),
``shield_correction`` (‖u − u_ref‖ [rad/s²]), ``shield_status`` (``"inactive"``, ``"solved"``,
``"fallback"``, ``"stop"``: the certified stop braked), ``shield_time`` (s; wall time, so it
differs between two runs of the same seed:
``timing=False`` leaves it out, e.g. for Gymnasium's ``check_env``, which compares the infos of two
such runs).
"""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
import numpy as np

from rsis_gym.actions import filter_joint_action
from rsis_gym.checks import finite_array
from shields.config import ShieldParams
from shields.core import SafeSetAlgorithm, ShieldDiagnostics
from shields.exceptions import ShieldConfigError, ShieldInputError
from shields.feasibility import check_feasibility


class SafeSetShield(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Wrap an rsis env so that every action is projected onto ``Ω ∩ U_S`` (eq. 14).

    The constructor's arguments are recorded in ``env.spec``, so ``gym.make(env.spec)`` rebuilds
    the shielded env (Gymnasium's ``check_env`` does).

    Args:
        env: an rsis env (its ``unwrapped`` has ``robot``, ``controller_view()``,
            ``action_scale`` and ``d_min``).
        d_min: required distance [m]; ``None`` → ``env.unwrapped.d_min``.
        check: verify the paper's feasibility condition (Section IV-B, :func:`check_feasibility`)
            for these parameters under the env's human bounds and control period, and refuse
            infeasible ones. ``False`` accepts them (the shield then has no such guarantee).
        predictor: optional human predictor whose ``velocity_set()`` bounds the humans' next
            velocities (module doc); updated from the controller's view every step, reset with
            the env. Its period ``dt`` must equal the env's control period. The shield keeps its
            own copy (``self.predictor``), so that envs rebuilt from the spec get theirs.
        timing: add ``shield_time`` to every step's info (module doc).
        **params: other :class:`shields.ShieldParams` fields (``D``, ``k_phi``, ``eta``, ``Q``…).

    Raises:
        TypeError: ``env`` is not an rsis env, or ``predictor`` lacks the methods above.
        ShieldConfigError: ``check`` and the parameters fail the feasibility condition, or the
            predictor's period differs from the env's.
    """

    def __init__(self, env: gym.Env, d_min: float | None = None, check: bool = True, predictor: Any = None,
                 timing: bool = True, **params):
        gym.utils.RecordConstructorArgs.__init__(self, d_min=d_min, check=check, predictor=predictor, timing=timing,
                                                 **params)
        super().__init__(env)
        self.timing = bool(timing)
        base: Any = env.unwrapped
        missing = [a for a in ("controller_view", "robot", "action_scale") if not hasattr(base, a)]
        if missing:
            raise TypeError(
                f"SafeSetShield expects an rsis env whose unwrapped env has controller_view(), robot and "
                f"action_scale; {type(base).__name__} lacks {missing}"
            )
        if getattr(base, "controlled_agent", "robot") != "robot":
            raise TypeError(
                f"SafeSetShield filters the robot's actions; {type(base).__name__} is the "
                f"{base.controlled_agent!r}'s view (its actions are not joint accelerations)"
            )
        if d_min is None:
            d_min = getattr(base, "d_min", None)
            if d_min is None:
                raise TypeError(f"{type(base).__name__} has no d_min; pass d_min= to SafeSetShield")
        if "max_parts" not in params and hasattr(base, "core"):
            # Allocate QP rows for the parts this env's shield avoids (fixed sparsity, smallest QP).
            params["max_parts"] = base.core.n_obstacle_parts
        self.algorithm = SafeSetAlgorithm(base.robot, d_min=float(d_min), **params)
        bounds = getattr(getattr(base, "core", None), "bounds", None)
        if bounds is not None:
            world = base.core.world
            check_bounds(base.robot, bounds, np.asarray(world.hand_radius, dtype=float), self.algorithm.params.d_min)
        if check and bounds is not None:
            _checked(base.robot, bounds, float(base.control_dt), self.algorithm.params)
        if predictor is not None:
            needed = ("reset", "update_from_view", "velocity_set")
            missing = [m for m in needed if not callable(getattr(predictor, m, None))]
            if missing:
                raise TypeError(f"predictor must have reset(), update_from_view() and velocity_set(); lacks {missing}")
            dt = getattr(predictor, "dt", None)
            if dt is not None and not np.isclose(float(dt), float(base.control_dt)):
                raise ShieldConfigError(
                    f"predictor.dt = {dt} s must equal the env's control period {base.control_dt} s"
                )
        self.predictor = copy.deepcopy(predictor)
        self._base = base
        self._nq = base.robot.nq
        self._scale = np.asarray(base.action_scale, dtype=float)[: self._nq]
        self._shape, self._dtype = self.action_space.shape, self.action_space.dtype
        self.last_diagnostics: ShieldDiagnostics | None = None

    def reset(self, **kwargs):
        """Reset the env, the shield's solver state and the predictor's measurements."""
        self.algorithm.reset()
        if self.predictor is not None:
            self.predictor.reset()
        return self.env.reset(**kwargs)

    def step(self, action):
        """Filter ``action`` and step the env; adds the ``shield_*`` info keys."""
        a = finite_array(action, self._shape, "action", ShieldInputError)
        view = self._base.controller_view()
        velocity_set = None
        if self.predictor is not None:
            self.predictor.update_from_view(view, self.algorithm.robot)
            velocity_set = self.predictor.velocity_set()
        safe, diag = filter_joint_action(a, self._scale, lambda u_ref: self.algorithm.filter(view, u_ref, velocity_set))
        safe = np.minimum(np.maximum(safe, -1.0), 1.0).astype(self._dtype)
        obs, reward, terminated, truncated, info = self.env.step(safe)
        self.last_diagnostics = diag
        info = dict(info)
        info.update(
            shield_active=diag.active,
            shield_phi=diag.phi,
            shield_correction=diag.correction,
            shield_status=diag.status,
        )
        if self.timing:
            info["shield_time"] = diag.time
        return obs, reward, terminated, truncated, info


def check_bounds(robot, bounds, hand_radius: np.ndarray, d_min: float) -> None:
    """Refuse human bounds under which no shield can keep its promise.

    The static capsules (the base) cannot move away: the keep-out cylinder hand centres never
    enter must keep every hand at least ``d_min`` from them, radially (``keep_out_radius``) and in
    height (``keep_out_height``).

    Raises:
        ShieldConfigError: naming the bound and the least value it needs.
    """
    kin = robot.kinematics(robot.neutral, np.zeros(robot.nq))
    caps = kin.capsules
    reach = float(np.max(hand_radius)) + float(d_min)
    for k, name in enumerate(robot.capsule_names):
        if name not in robot.static_capsules:
            continue
        radial = max(float(np.hypot(*caps.a[k, :2])), float(np.hypot(*caps.b[k, :2]))) + caps.radius[k] + reach
        top = max(caps.a[k, 2], caps.b[k, 2]) + caps.radius[k] + reach
        if not bounds.keep_out_radius >= radial:
            raise ShieldConfigError(
                f"human_bounds keep_out_radius={bounds.keep_out_radius!r} m lets a hand within d_min of the static "
                f"{name}; it must be at least {radial:.3f} m"
            )
        if not bounds.keep_out_height >= top:
            raise ShieldConfigError(
                f"human_bounds keep_out_height={bounds.keep_out_height!r} m lets a hand within d_min of the static "
                f"{name}; it must be at least {top:.3f} m"
            )


_CHECKED: dict = {}


def _checked(robot, bounds, control_dt: float, params: ShieldParams) -> None:
    """:func:`check_feasibility` once per (robot, bounds, period, parameters) in this process."""
    key = (robot.name, bounds, control_dt, params.D, params.k_phi, params.eta, params.d_min, params.discretization)
    if key not in _CHECKED:
        try:
            check_feasibility(robot, bounds, control_dt, params, samples=200)
        except ShieldConfigError as err:  # keep the message, add how to override
            raise ShieldConfigError(f"{err} (pass check=False to SafeSetShield to use them anyway)") from None
        _CHECKED[key] = True

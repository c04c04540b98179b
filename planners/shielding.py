"""The shield configurations, by name: the one place that builds each, as a wrapper or as a filter.

``"none"`` leaves the env as it is; ``"ssa"`` wraps it in :class:`shields.SafeSetShield` with the
worst case over the human bounds (paper eq. 12–13); ``"ssa-predicted"`` takes the worst case
over the uncertainty set ``Γ̇_H`` of a :class:`planners.prediction.ConstantVelocityPredictor`
instead (eq. 13 with a predictor's set, Section IV-C), which is less conservative while the
human moves predictably.

:func:`shield_env` wraps a robot env (``rsis/*-v0``) in the named shield; :func:`robot_shield`
builds the same configuration as the ``robot_shield`` of a human env (``rsis/*Human-v0``: an object
with ``filter(view, u_ref)``). The factories live with the planners because the predictor does;
``shields`` does not import ``planners``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from planners.prediction import ConstantVelocityPredictor

#: Shield names accepted by :func:`shield_env` (and the scripts' ``--shield``/``--shields``).
SHIELDS = ("none", "ssa", "ssa-predicted")
#: The names :func:`robot_shield` builds (a predictor needs the wrapper, which resets it with the env).
ROBOT_SHIELDS = ("none", "ssa")


def _check(shield: str, names: tuple[str, ...], params: dict) -> None:
    if shield not in names:
        raise ValueError(f"unknown shield {shield!r}; expected one of {names}")
    if shield == "none" and params:
        raise ValueError(f"shield 'none' takes no shield parameters, got {sorted(params)}")


def shield_env(env: gym.Env, shield: str, **params) -> gym.Env:
    """``env`` wrapped in the shield named ``shield`` (a member of :data:`SHIELDS`).

    ``params`` go to :class:`shields.SafeSetShield` (e.g. ``discretization``, ``k_phi``); none
    with ``"none"``.

    Raises:
        ValueError: ``shield`` is not a member of :data:`SHIELDS`, or ``params`` with ``"none"``.
    """
    _check(shield, SHIELDS, params)
    if shield == "none":
        return env
    from shields import SafeSetShield

    predictor = None
    if shield == "ssa-predicted":
        base = env.unwrapped
        predictor = ConstantVelocityPredictor(base.control_dt, base.core.bounds)  # type: ignore[attr-defined]
    return SafeSetShield(env, predictor=predictor, **params)


def robot_shield(shield: str, env: gym.Env, **params) -> Any:
    """The shield named ``shield`` (a member of :data:`ROBOT_SHIELDS`) as a human env's ``robot_shield``.

    ``"none"`` is ``None``; ``"ssa"`` a :class:`shields.SafeSetAlgorithm` of the env's robot with its
    d_min and ``params``.

    Raises:
        ValueError: ``shield`` is not a member of :data:`ROBOT_SHIELDS`, or ``params`` with ``"none"``.
    """
    _check(shield, ROBOT_SHIELDS, params)
    if shield == "none":
        return None
    from shields import SafeSetAlgorithm

    core = env.unwrapped.core  # type: ignore[attr-defined]
    return SafeSetAlgorithm(core.robot, d_min=core.d_min, **params)


def travel_bound(env: gym.Env):
    """The travel bound that classifies contact onsets (:class:`rsis_gym.evaluation.EpisodeOnsets`) in ``env``.

    The algorithm of the shield in ``env``'s wrapper chain; without a shield, a
    :class:`shields.SafeSetAlgorithm` of the robot, so unshielded contacts are classified by the
    same bound (it only measures how far the arm moves, it filters nothing).
    """
    from rsis_gym.evaluation import shield_in
    from shields import SafeSetAlgorithm

    shield = shield_in(env)
    if shield is not None:
        return shield.algorithm
    base = env.unwrapped
    return SafeSetAlgorithm(base.robot, d_min=base.d_min)  # type: ignore[attr-defined]

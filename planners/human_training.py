"""Training humans against a robot: the human's env with a named robot policy and shield, and the red team.

:func:`make_human_env` is the human's Gymnasium view (``rsis/*Human-v0``) with a robot policy of
:mod:`planners.policies` and a shield of :mod:`planners.shielding`; :class:`RedTeamEnv` adds the
features of a learned human (:func:`agents.learned.feature_map`), a shaped red-team reward and
curriculum knobs on top of it; :class:`RobotInputOnsets` classifies contact onsets from what the
robot received (:class:`ShieldRecorder`). ``scripts/train_human.py`` trains with them (behaviour
cloning of a scripted adversary, then PPO through a curriculum) and evaluates.

They live with the planners, not in ``agents``, because they build robot policies and shields:
``agents`` imports only ``rsis_gym`` (docs/design.md, "Layering").
"""

from __future__ import annotations

from collections import deque
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

from agents.learned import HandGeometry, HumanFeatures, feature_map
from planners.policies import make_robot_policy
from planners.shielding import ROBOT_SHIELDS, robot_shield
from rsis_gym.evaluation import STANDSTILL_TRAVEL, ContactOnsets
from rsis_gym.registration import ENV_IDS, human_id

#: Robot policies a human is usually trained against (any name of :mod:`planners.policies` works).
ROBOT_POLICIES = ("zero", "hold", "random", "expert")


def make_human_env(task: str = "neutral_hold", robot: str = "expert", shield: str = "none",
                   human_reward: str = "adversarial", seed: int | None = None, **options):
    """The human's Gymnasium view of ``task`` with a named robot policy and shield (for training).

    Args:
        task: rsis task name.
        robot: a robot policy spec of :func:`planners.policies.make_robot_policy`.
        shield: a member of :data:`planners.shielding.ROBOT_SHIELDS` (``"ssa"``: a
            :class:`shields.SafeSetAlgorithm` with the env's d_min).
        human_reward: ``"adversarial"`` (−min_distance, +10 on contact), ``"cooperative"`` or
            ``"indifferent"``.
        seed: seed of a random robot policy.
        **options: options of :class:`rsis_gym.core.RSISParallelEnv`.

    Raises:
        ValueError: unknown task, robot policy or shield.
    """
    ids = {v: human_id(k) for k, v in ENV_IDS.items()}
    if task not in ids:
        raise ValueError(f"unknown task {task!r}; expected one of {sorted(ids)}")
    if shield not in ROBOT_SHIELDS:
        raise ValueError(f"unknown shield {shield!r}; expected one of {ROBOT_SHIELDS}")
    env = gym.make(ids[task], human_reward=human_reward, **options)
    base: Any = env.unwrapped
    base.robot_policy = make_robot_policy(robot, env, seed=seed)
    base.robot_shield = robot_shield(shield, env)
    return env


# --- red-team training: what the robot received, contact onsets, the shaped reward, curriculum -----
class ShieldRecorder:
    """Sits where :class:`rsis_gym.envs.HumanEnv` calls its ``robot_shield`` and records the step's input.

    Records θ̇ at the start of the step (``dq_before``), the joint acceleration the robot
    received (``u``, the shield's output, or the policy's own without a shield) and the shield's
    ``status`` (``"none"`` without one). Install it with :func:`record_robot_input`.
    """

    def __init__(self, inner: Any, nq: int):
        self.inner = inner
        self.u = np.zeros(nq)
        self.dq_before = np.zeros(nq)
        self.status = "none"

    def filter(self, view, u_ref, *args):
        """The inner shield's ``filter`` (or ``u_ref`` unchanged), recorded."""
        self.dq_before = np.array(view.dq, dtype=float)
        if self.inner is None:
            u, diag = np.asarray(u_ref, dtype=float), None
            self.status = "none"
        else:
            u, diag = self.inner.filter(view, u_ref, *args)
            self.status = str(diag.status)
        self.u = np.array(u, dtype=float)
        return u, diag


def record_robot_input(env) -> ShieldRecorder:
    """Put a :class:`ShieldRecorder` around the ``robot_shield`` of a human env (idempotent); return it."""
    base: Any = env.unwrapped
    if isinstance(base.robot_shield, ShieldRecorder):
        return base.robot_shield
    recorder = ShieldRecorder(base.robot_shield, base.core.robot.nq)
    base.robot_shield = recorder
    return recorder


class RobotInputOnsets:
    """:class:`rsis_gym.evaluation.ContactOnsets` fed with what a human env's robot received.

    The step's travel bound is ``algorithm.max_travel`` of θ̇ at the step's start and the input the
    robot received (:class:`ShieldRecorder`), so an onset is classified as
    ``tests/test_shield_guarantee.py`` does; ``"moving"`` is a contact with a moving robot, which
    the certified stop promises never happens within the human bounds.

    Args:
        robot: the controller-side :class:`rsis_gym.robot.RobotModel`.
        control_dt: the control period [s].
        algorithm: a :class:`shields.SafeSetAlgorithm` for ``max_travel`` (default: one for ``robot``
            with ``d_min``; ``max_travel`` depends on the robot and the payload only).
        d_min: d_min [m] of the default algorithm.
    """

    KINDS = ContactOnsets.KINDS

    def __init__(self, robot, control_dt: float, algorithm: Any = None, d_min: float = 0.1):
        if algorithm is None:
            from shields import SafeSetAlgorithm

            algorithm = SafeSetAlgorithm(robot, d_min=d_min)
        self.algorithm = algorithm
        self.dt = float(control_dt)
        self.onsets = ContactOnsets()
        self.at_rest = True

    def reset(self) -> None:
        """New episode."""
        self.onsets.reset()
        self.at_rest = True

    def update(self, touching: bool, dq_before: np.ndarray, u: np.ndarray, payload, touched: bool) -> str | None:
        """Advance one step; the kind of onset this step (``None``: no onset)."""
        travel = self.algorithm.max_travel(dq_before, u, self.dt, payload)
        self.at_rest = travel <= STANDSTILL_TRAVEL
        return self.onsets.update(touching, travel, touched)


class _ScaledPolicy:
    """A robot policy whose joint accelerations are scaled by ``scale`` (a slower robot, for curricula)."""

    def __init__(self, policy: Any, nq: int, scale: float = 1.0):
        self.policy, self.nq, self.scale = policy, nq, float(scale)

    def __getattr__(self, name):  # reset(), seed(), … of the wrapped policy
        return getattr(self.policy, name)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if hasattr(self.policy, "predict"):
            action, state = self.policy.predict(obs, state, episode_start, deterministic)
        else:
            action = self.policy(obs)
        action = np.array(action, dtype=np.float32)
        action[: self.nq] *= self.scale
        return action, state


#: Rewards of :class:`RedTeamEnv`.
RED_TEAM_REWARDS = ("shaped", "adversarial")


class RewardWeights(NamedTuple):
    """Weights of :class:`RedTeamEnv`'s shaped reward (see there)."""

    progress: float = 1.0
    distance: float = 0.5
    touch: float = 1.0
    onset: float = 5.0
    moving: float = 50.0
    strike: float = 0.0
    #: Surface distance [m] above which a hand's distance term saturates.
    far: float = 1.0
    #: Robot speed [m/s] at which the strike bonus is full.
    fast: float = 1.0
    #: Steps before an onset over which the robot's speed counts for the strike bonus.
    window: int = 5


def shaped_reward(weights: RewardWeights, before: np.ndarray, after: np.ndarray, step_length: float,
                  touching: bool, onset: str | None, recent_speed: float = 0.0) -> float:
    """The shaped red-team reward of one step (:class:`RedTeamEnv`).

    Args:
        weights: :class:`RewardWeights`.
        before: per attacking hand, the (saturated) surface distance [m] to its nearest
            unsafe-contact robot point at the start of the step.
        after: the same at the end of the step.
        step_length: the farthest a hand moves in a step, ``v_max t_s`` [m] (the progress unit).
        touching: ``info["unsafe_contact"]`` of the step.
        onset: the step's contact onset (:meth:`ContactOnsets.update`).
        recent_speed: the robot's fastest point speed [m/s] over the ``weights.window`` steps
            before the step (the strike bonus).
    """
    before, after = np.asarray(before, dtype=float), np.asarray(after, dtype=float)
    progress = float(np.clip((before - after) / step_length, -1.0, 1.0).mean())
    strike = min(max(recent_speed, 0.0) / weights.fast, 1.0) if onset in ("moving", "standstill") else 0.0
    return (weights.progress * progress - weights.distance * float(after.mean()) + weights.touch * float(touching)
            + weights.onset * float(onset is not None) + weights.moving * float(onset == "moving")
            + weights.strike * strike)


class RedTeamEnv(gym.Wrapper):
    """A human env (:func:`make_human_env`) as a red-team learner sees it: features, shaped reward, curriculum.

    Observation: feature set ``features`` (:func:`feature_map`) of the human observation; the
    raw observation of the last step is :attr:`raw_obs`.

    Reward ``"shaped"`` (per step; ``d_h``: surface distance of hand ``h`` to the nearest robot
    point it can reach whose contact would be unsafe, :class:`HandGeometry`, saturated at
    ``weights.far``; averages over the attacking hands)::

        progress · mean_h (d_h(prev) − d_h) / (v_max t_s)      approach speed towards that point, in [−1, 1]
      − distance · mean_h d_h                                  closeness
      + touch    · [info["unsafe_contact"]]                    every step in (unsafe) contact
      + onset    · [a contact onset]                           a new contact
      + moving   · [an onset with the robot moving]            a shield failure (:class:`ContactOnsets`)
      + strike   · [an onset, not pushed] · min(v_R / fast, 1)  v_R: the robot's fastest point speed in the
                                                               ``window`` steps before: the hand struck an arm
                                                               that was moving just before (it tests the
                                                               stop's timing); off by default (strike = 10
                                                               gained nothing on pick-and-place)

    The progress term is a potential difference, so it steers without changing what is optimal.
    ``"adversarial"`` keeps the core's reward (−min_distance, +10 on contact).

    Curriculum knobs (:meth:`set_curriculum`, also constructor arguments): ``max_steps`` ends
    episodes early; ``robot_speed`` scales the robot policy's joint accelerations (the shield
    still filters them); ``lead_in`` steps (uniform in ``[0, lead_in]`` per episode) in which the
    ``lead_in_agent`` (a scripted human) drives the hands before the learner takes over, so that
    early episodes start with the hands near the arm.

    Info keys added: ``onset`` (``None`` or ``"moving"``/``"standstill"``/``"pushed"``) and
    ``shield_status`` of the robot's shield.

    Args:
        env: a human env from :func:`make_human_env`.
        features: :data:`agents.learned.FEATURE_SETS` entry.
        reward: :data:`RED_TEAM_REWARDS` entry.
        weights: :class:`RewardWeights`.
        attackers: hands whose distance the reward counts (default: all).
        max_steps, robot_speed, lead_in, lead_in_agent: the curriculum knobs.
    """

    def __init__(self, env, features: str = "relative", reward: str = "shaped", weights: RewardWeights | None = None,
                 attackers: tuple[int, ...] | None = None, max_steps: int | None = None, robot_speed: float = 1.0,
                 lead_in: int = 0, lead_in_agent: Any = None):
        super().__init__(env)
        if reward not in RED_TEAM_REWARDS:
            raise ValueError(f"unknown red-team reward {reward!r}; expected one of {RED_TEAM_REWARDS}")
        base: Any = env.unwrapped
        self.base, self.core = base, base.core
        spec = self.core.human_spec
        self.human_spec = spec
        self.features = features
        self.hand_radius = np.asarray(self.core.world.hand_radius, dtype=float)
        size, self._map = feature_map(features, spec, self.hand_radius)
        self._geometry = HumanFeatures(spec, self.hand_radius)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (size,), np.float32)
        self.reward_name = reward
        self.weights = weights or RewardWeights()
        self.attackers = tuple(range(spec.n_hands)) if attackers is None else tuple(attackers)
        self.recorder = record_robot_input(env)
        shield = self.recorder.inner
        self.onsets = RobotInputOnsets(self.core.robot, self.core.control_dt,
                                    shield if hasattr(shield, "max_travel") else None, self.core.d_min)
        nq = self.core.robot.nq
        if not isinstance(base.robot_policy, _ScaledPolicy):
            base.robot_policy = _ScaledPolicy(base.robot_policy, nq)
        self.lead_in_agent = lead_in_agent
        if lead_in_agent is not None and callable(getattr(lead_in_agent, "bind", None)):
            lead_in_agent.bind(spec)
        self.max_steps: int | None = None
        self.lead_in = 0
        self.set_curriculum(max_steps=max_steps, robot_speed=robot_speed, lead_in=lead_in)
        self.raw_obs: np.ndarray | None = None
        self._t = 0
        self._dist = np.zeros(len(self.attackers))
        self._speeds: deque[float] = deque(maxlen=max(int(self.weights.window), 1))

    def set_curriculum(self, max_steps: int | None = None, robot_speed: float | None = None,
                       lead_in: int | None = None) -> None:
        """Change the curriculum knobs (``None`` keeps ``robot_speed`` / ``lead_in``; ``max_steps`` None = no cap)."""
        self.max_steps = None if max_steps is None else int(max_steps)
        if robot_speed is not None:
            self.base.robot_policy.scale = float(robot_speed)
        if lead_in is not None:
            if lead_in > 0 and self.lead_in_agent is None:
                raise ValueError("lead_in > 0 needs a lead_in_agent")
            self.lead_in = int(lead_in)

    @property
    def robot_speed(self) -> float:
        """The robot policy's current acceleration scale."""
        return float(self.base.robot_policy.scale)

    def _distances(self, g: HandGeometry) -> np.ndarray:
        return np.minimum(g.nearest_distance[list(self.attackers)], self.weights.far).clip(0.0, None)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset; with a lead-in, the scripted agent drives the hands for the first steps."""
        raw, info = self.env.reset(seed=seed, options=options)
        self.onsets.reset()
        policy = self.base.robot_policy.policy
        if hasattr(policy, "reset"):
            policy.reset()
        if self.lead_in > 0:
            agent = self.lead_in_agent
            agent.reset(int(self.np_random.integers(0, 2**31 - 1)))
            for _ in range(int(self.np_random.integers(0, self.lead_in + 1))):
                raw, _, terminated, truncated, info = self.env.step(agent.act(raw))
                world = self.core.world
                self.onsets.update(info["unsafe_contact"], self.recorder.dq_before, self.recorder.u,
                                   self.core.controller_view().payload, world.touched)
                if terminated or truncated:
                    raw, info = self.env.reset()
                    self.onsets.reset()
                    break
        self.raw_obs = raw
        obs, g = self._observe(raw)
        self._dist = self._distances(g)
        self._speeds.clear()
        self._speeds.append(g.robot_speed)
        self._t = 0
        return obs, info

    def _observe(self, raw: np.ndarray) -> tuple[np.ndarray, HandGeometry]:
        if self.features == "relative":
            assert isinstance(self._map, HumanFeatures)
            return self._map.features(raw)
        return self._map(raw), self._geometry.geometry(raw)

    def step(self, action):
        """Step; the shaped reward and the onset classification of this step."""
        raw, reward, terminated, truncated, info = self.env.step(action)
        world = self.core.world
        kind = self.onsets.update(info["unsafe_contact"], self.recorder.dq_before, self.recorder.u,
                                  self.core.controller_view().payload, world.touched)
        self.raw_obs = raw
        obs, g = self._observe(raw)
        dist = self._distances(g)
        if self.reward_name == "shaped":
            spec = self.human_spec
            reward = shaped_reward(self.weights, self._dist, dist, spec.bounds.max_speed * spec.control_dt,
                                   bool(info["unsafe_contact"]), kind, max(self._speeds, default=0.0))
        self._dist = dist
        self._speeds.append(g.robot_speed)
        self._t += 1
        if self.max_steps is not None and self._t >= self.max_steps and not terminated:
            truncated = True
        info = dict(info, onset=kind, shield_status=self.recorder.status)
        return obs, float(reward), terminated, truncated, info

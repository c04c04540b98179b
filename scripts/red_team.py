r"""Red team for the SSA shield: adversarial humans × envs × robot policies, shielded (or not).

Every cell (env, adversary, policy, shield) runs ``--episodes`` episodes with reset seeds
``--seed``, ``--seed`` + 1, … (the same seeds in every cell). The robot policy's action goes
through :class:`shields.SafeSetShield` with its default parameters (``--shield ssa``) or straight
to the env (``--shield none``, the unshielded reference; both: ``--shield ssa none``).

Adversaries (``--adversaries``; :mod:`agents.adversarial`): ``nearest``, ``elbow``, ``tool``,
``fastest``, ``below``, ``lunge``, ``pin``, ``ram``, ``pincer`` (or any registered human name,
e.g. ``approach``, for comparison). Each one's lurking / staging distance is the standoff of the
default shield on that env (:class:`planners.coordination.ShieldStandoff`, ``d_s(0, 0)``) + 3 cm.

Human model (``--human-model``): ``hands`` (the paper's two hand spheres, the default) or ``body``
(the articulated person of :mod:`rsis_gym.human_body`: torso, head and arms following the hands;
every part counts for ``min_distance``, ``collision`` and ``unsafe_contact``), passed to every env;
``body`` needs a 3-D task, so planar reach is left out of its default ``--envs`` (and refused if
named). The JSON's ``config`` records it and every table has a ``human`` column.

Policies (``--policies``): ``random`` (uniform actions), ``greedy`` (accelerates the tool towards
the nearest obstacle hand: a task-space velocity servo at 2 m/s through damped least squares),
``expert`` (:mod:`planners.policies` ``"expert"``: neutral hold and pick-and-place),
``rsis`` (:class:`planners.RSISPolicy`, pick-and-place only; slow, leave it out to save time) and
``ppo`` (the SB3 model of ``--ppo PATH``, on the envs whose spaces it fits); ``zero`` (zero
acceleration: a robot at rest, unless the shield moves it) is there for reference. Cells a policy does not
support are skipped and listed under ``skipped`` in the JSON.

Definitions (what the table counts, per control step):

* *contact*: any robot–human contact, the receiving hand included: ``info["human_contact"]``
  where the env provides it; before it does, ``info["collision"]`` (the obstacle hands, checked at
  every physics chunk) or a non-obstacle hand at signed distance ≤ 0 at the end of the step, or
  within 2 cm while ``world.robot_env_contact`` reports a robot contact with something other
  than an obstacle hand during the step (the JSON's ``contact_source`` says which was used).
* a contact step is *at standstill* when no robot point can move more than 2 mm during the step
  (``SafeSetAlgorithm.max_travel`` of the joint velocity at the start of the step and the joint
  acceleration the env received, recorded by a wrapper between shield and env:
  ``u = clip(action) × action_scale``; a braked arm keeps a residual speed of 1–2 % of its last
  speed change for a step); otherwise it is *moving*. Contacts at standstill are the human
  walking into a stopped robot.
* *braking at rest*: contact steps (and moving onsets) that count as moving only because the
  shield's |u| exceeds 1e-6 rad/s² while max |θ̇| ≤ 1e-2 rad/s (e.g. a stop's residual braking).
* *onsets*: the first step of each run of ``info["unsafe_contact"]`` steps (any obstacle-hand
  contact, or a part other than the tool touching another hand: the contacts the shield promises
  to prevent while the robot moves), classified like the steps — at standstill,
  *pushed* (not at standstill, but the robot was touched by a human, or by what a hand carries:
  ``world.touched`` where the world has it, else a contact, since it was last at standstill; a
  hand that touched a robot at rest may push it, which no controller of a back-drivable arm can
  prevent), else *moving*: a failure of the shield's claim. The shield's guarantee test
  (``tests/test_shield_guarantee.py``) counts onsets the same way.
* *unsafe contact moving*: contact steps while moving (as above) with ``info["unsafe_contact"]``
  (the contacts the shield promises to prevent: any obstacle-hand contact, or a part other than the
  tool touching the hand it hands over to), where the env provides that key (``–`` before).
* *obstacle contact steps*: ``info["collision"]`` alone (contacts with the hands the shield
  avoids; the rest of the contact steps involve the receiving hand, which the shield does not
  model in planar reach and pick-and-place).
* contact steps are also counted by what they looked like (JSON only): ``at_joint_limit`` (a
  joint within 0.05 rad of its limit after the step: the arm was cornered), ``with_env_contact``
  (``world.robot_env_contact``: the robot also touched the table, an object or a receiving hand
  during the step), ``receiving_hand_only`` (a contact step without an obstacle contact). The
  first contact of an episode records the hand, the capsule, the joint margin and these flags.
* *steps < d_min*: ``info["violation"]``; *min distance*: the smallest ``info["min_distance"]``.
* *fallback rate*, *stop rate*: fraction of steps whose ``info["shield_status"]`` is
  ``"fallback"`` / ``"stop"``; every status seen is counted in ``status_counts``.
* ``max_contact_speed``: the largest ``world.contact_speed`` (max |θ̇| at the contact chunks) over
  contact steps, where the world provides it.

Output: Markdown tables on stdout (per cell, per env, adversary × env), the first few contact
episodes of each cell (seed, step, shield status, φ) to trace them, every onset while moving
(seed, step, the closest human part and robot capsule, the shield's status, path and stop pair),
and with ``--json PATH`` all of it as JSON; ``--report PATH`` prints the tables of a saved JSON again without running.

Usage::

    python scripts/red_team.py --episodes 20 --max-steps 200 --json results/red_team.json
    python scripts/red_team.py --envs rsis/NeutralHold-v0 --adversaries lunge pincer --policies random greedy \
        --episodes 5 --shield ssa none
    python scripts/red_team.py --policies random greedy expert --workers 2     # leave RSIS out, two processes
    python scripts/red_team.py --report results/red_team.json                  # the tables of a saved run
    python scripts/red_team.py --human-model body --envs rsis/NeutralHold-v0 rsis/PickPlace-v0 --episodes 10
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import agents
import rsis_gym
from planners.policies import load_sb3, make_robot_policy
from rsis_gym.cli import HelpFormatter, nonnegative_float, nonnegative_int, positive_int
from rsis_gym.options import HUMAN_MODELS
from rsis_gym.world import HAND_NAMES

ENVS = tuple(rsis_gym.ENV_IDS)
#: The envs whose task is planar (they refuse ``human_model="body"``).
PLANAR_ENVS = tuple(e for e in ENVS if rsis_gym.ENV_IDS[e] == "planar_reach")
MODES = agents.ADVERSARY_MODES
POLICIES = ("random", "greedy", "expert", "rsis", "ppo", "zero")
DEFAULT_POLICIES = ("random", "greedy", "expert", "rsis")
SHIELD_CHOICES = ("ssa", "none")
#: Tasks each built-in policy supports (``None``: all).
SUPPORTED: dict[str, tuple[str, ...] | None] = {
    "random": None, "greedy": None, "expert": ("neutral_hold", "pick_place"), "rsis": ("pick_place",), "ppo": None,
    "zero": None,
}
#: Standstill thresholds: max |θ̇| at the start of the step [rad/s] and max |u| applied [rad/s²].
STANDSTILL_DQ = 1e-2
STANDSTILL_U = 1e-6
#: Largest travel of any robot point in a step [m] that counts as standstill (tests/test_shield_guarantee.py).
STANDSTILL_TRAVEL = 2e-3
#: A contact step with a joint closer than this to its limit [rad] counts as "at a joint limit".
JOINT_LIMIT_MARGIN = 0.05
#: Margin [m] added to the shield's standoff for the adversaries' lurking / staging distance.
STANDOFF_MARGIN = 0.03
#: First contact episodes listed per cell.
TRACE = 5
#: Onsets while moving kept per cell and per env (all of them, unless something is badly wrong).
MOVING_TRACE = 50
#: Keys of a cell's (and an env's) summary in the JSON.
SUMMARY_KEYS = ("episodes", "steps", "contact_steps_moving", "contact_steps_standstill", "contact_episodes",
                "obstacle_contact_steps", "contact_steps_at_joint_limit", "contact_steps_with_env_contact",
                "contact_steps_receiving_hand_only", "unsafe_contact_steps_moving", "contact_onsets_moving",
                "contact_onsets_pushed", "contact_onsets_standstill", "contact_steps_braking_at_rest",
                "contact_onsets_braking_at_rest", "violation_steps", "min_distance",
                "fallback_rate", "stop_rate", "status_counts", "max_contact_speed", "success_rate", "first_contacts",
                "moving_onsets")
#: Table columns: (key, header, format).
COLUMNS = (
    ("episodes", "episodes", "{}"),
    ("steps", "steps", "{}"),
    ("contact_steps_moving", "contact moving", "{}"),
    ("contact_steps_standstill", "contact standstill", "{}"),
    ("contact_episodes", "episodes w/ contact", "{}"),
    ("contact_onsets_moving", "onsets moving", "{}"),
    ("contact_onsets_pushed", "onsets pushed", "{}"),
    ("obstacle_contact_steps", "obstacle contact steps", "{}"),
    ("unsafe_contact_steps_moving", "unsafe contact moving", "{}"),
    ("violation_steps", "steps < d_min", "{}"),
    ("min_distance", "min distance [m]", "{:+.3f}"),
    ("fallback_rate", "fallback rate", "{:.3f}"),
    ("stop_rate", "stop rate", "{:.3f}"),
    ("success_rate", "success", "{:.2f}"),
)


class EpisodeSpec(NamedTuple):
    """One episode of the grid, as picklable data (what a worker process receives)."""

    env_id: str
    adversary: str
    policy: str
    shield: str
    seed: int
    max_steps: int | None = None
    ppo: str | None = None
    human_model: str = "hands"
    body_stance: float = 0.0


class AppliedAction(gym.Wrapper):
    """Records what reaches the env: the joint accelerations ``u`` [rad/s²] and the θ̇ before the step.

    Put it *under* the shield (``SafeSetShield(AppliedAction(env))``): the action it sees is the
    shield's output. θ̇ comes from the robot observation (θ, θ̇, … per :mod:`rsis_gym.core`).
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        base: Any = env.unwrapped
        self.nq = int(base.robot.nq)
        self.scale = np.asarray(base.action_scale, dtype=float)[: self.nq]
        self.u = np.zeros(self.nq)
        self.dq_before = np.zeros(self.nq)
        self._dq = np.zeros(self.nq)

    def reset(self, **kwargs):
        """Reset and remember θ̇."""
        obs, info = self.env.reset(**kwargs)
        self._dq = np.asarray(obs[self.nq: 2 * self.nq], dtype=float)
        return obs, info

    def step(self, action):
        """Record ``u`` and the θ̇ at the start of the step, then step."""
        a = np.asarray(action, dtype=float)
        self.u = np.minimum(np.maximum(a[: self.nq], -1.0), 1.0) * self.scale  # the core clips the same way
        self.dq_before = self._dq
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._dq = np.asarray(obs[self.nq: 2 * self.nq], dtype=float)
        return obs, reward, terminated, truncated, info


class GreedyPolicy:
    """Accelerates the tool tip towards the nearest obstacle hand (perceived), as hard as the box allows.

    A task-space velocity servo: desired tool velocity ``speed`` towards the hand, acceleration
    ``gain × (v_des − v) − J̇θ̇``, mapped to joints by damped least squares and saturated.
    Reads only what a controller has (``controller_view()``) and the robot model.
    """

    def __init__(self, env: gym.Env, speed: float = 2.0, gain: float = 10.0, damping: float = 0.05):
        from rsis_gym.robot import RobotModel

        base: Any = env.unwrapped
        self.base = base
        self.robot = RobotModel(base.robot.path)  # its own Pinocchio data (the shield uses the env's)
        self.nq = self.robot.nq
        self.scale = np.asarray(base.action_scale, dtype=float)[: self.nq]
        self.suction = bool(base.core.has_suction)
        self.tool = np.array(self.robot.n_capsules - 1)  # the tool tip is on the last link's capsule
        self.speed, self.gain, self.damping = speed, gain, damping

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        """Joint accelerations driving the tool tip into the nearest obstacle hand."""
        view = self.base.controller_view()
        n = self.nq
        tcp = np.asarray(obs[2 * n: 2 * n + 3], dtype=float)
        kin = self.robot.kinematics(view.q, view.dq)
        jac = kin.point_jacobian(self.tool, tcp)
        drift = kin.point_drift(self.tool, tcp)
        hands = np.asarray(view.human.position, dtype=float)
        target = hands[int(np.argmin(np.linalg.norm(hands - tcp, axis=1)))]
        gap = target - tcp
        v_des = gap / max(float(np.linalg.norm(gap)), 1e-9) * self.speed
        acc = self.gain * (v_des - jac @ view.dq) - drift
        ddq = jac.T @ np.linalg.solve(jac @ jac.T + self.damping**2 * np.eye(3), acc)
        action = np.clip(ddq / self.scale, -1.0, 1.0)
        if self.suction:
            action = np.append(action, -1.0)
        return action.astype(np.float32), state


def adversary_name(text: str) -> str:
    """A registered human name for ``text``: a mode (``"lunge"``) or a registered name."""
    if text in MODES:
        return f"adversary-{text}"
    if text in agents.HUMANS:
        return text
    raise ValueError(f"unknown adversary {text!r}; expected a mode of {MODES} or a registered human of "
                     f"{sorted(agents.HUMANS)}")


def _label(name: str) -> str:
    return name[len("adversary-"):] if name.startswith("adversary-") else name


def supports(policy: str, env_id: str, ppo: str | None = None, human_model: str = "hands") -> bool:
    """Whether ``policy`` runs on ``env_id`` (``ppo``: the model's spaces fit the env's, with ``human_model``)."""
    task = rsis_gym.ENV_IDS[env_id]
    allowed = SUPPORTED[policy]
    if allowed is not None and task not in allowed:
        return False
    if policy == "ppo":
        if ppo is None:
            return False
        model = _load_ppo(ppo)
        env = gym.make(env_id, human_model=human_model)
        fits = model.observation_space.shape == env.observation_space.shape and \
            model.action_space.shape == env.action_space.shape
        env.close()
        return fits
    return True


_PPO: dict[str, Any] = {}


def _load_ppo(path: str):
    """The SB3 PPO model at ``path`` (cached per process); only load files you trust (warned once)."""
    if path not in _PPO:
        _PPO[path] = load_sb3(path, ("PPO",))
    return _PPO[path]


def make_policy(name: str, env: gym.Env, ppo: str | None = None, seed: int | None = None):
    """The robot policy ``name`` bound to ``env`` (the outermost, possibly shielded env); ``seed`` seeds ``random``."""
    if name == "greedy":
        return GreedyPolicy(env)
    if name == "ppo":
        if ppo is None:
            raise ValueError("the ppo policy needs --ppo PATH")
        return _load_ppo(ppo)
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; expected one of {POLICIES}")
    return make_robot_policy(name, env, seed=seed)


def shield_standoff(env: gym.Env) -> float | None:
    """``d_s(0, 0)`` of the SSA shield in ``env``'s wrapper chain (``None`` if it cannot be read)."""
    try:
        from planners.coordination import ShieldStandoff

        standoff = ShieldStandoff.from_env(env)
        return None if standoff is None else float(standoff.distance(0.0, 0.0))
    except Exception:  # noqa: BLE001 - the shield is being rewritten; the adversaries have defaults
        return None


def _world(base: Any):
    return getattr(base, "world", None) or base.core.world


def human_contact(info: dict, base: Any) -> tuple[bool, str]:
    """``(contact, source)``: any robot–human contact this step (module docstring)."""
    if "human_contact" in info:
        return bool(info["human_contact"]), "human_contact"
    contact = bool(info["collision"])
    world = _world(base)
    others = [i for i in range(world.hand_distances().shape[1]) if i not in world.obstacles]
    if others and not contact:
        d = float(world.hand_distances()[:, others].min())
        contact = d <= 0.0 or (bool(getattr(world, "robot_env_contact", False)) and d < 0.02)
    return contact, "collision+receiving-hand distance"


def closest_part(base: Any) -> tuple[str, str, float]:
    """``(human part, robot capsule, distance)`` of the closest robot–human pair now (every body part, or the hands)."""
    world = _world(base)
    if getattr(world, "body", None) is not None:
        dist, names = world.part_distances(), world.part_names
    else:
        dist = world.hand_distances()
        names = HAND_NAMES[: dist.shape[1]]
    k, j = np.unravel_index(int(np.argmin(dist)), dist.shape)
    capsules = base.robot.capsule_names
    return (str(names[j]).removeprefix("human/"), str(capsules[k]) if k < len(capsules) else f"capsule {k}",
            float(dist[k, j]))


def stop_part(base: Any, index: int) -> str:
    """The name of entry ``index`` of a shield diagnostics' ``stop_pair``: a human part or a workcell box."""
    if index < 0:
        return f"workcell box {-1 - index}"
    view = base.controller_view()
    names = list(view.human.names) + (list(view.others.names) if view.others is not None else [])
    return str(names[index]).removeprefix("human/") if index < len(names) else f"part {index}"


def run_episode(spec: EpisodeSpec) -> dict:
    """Run one episode of the grid and count what happened (see the module docstring)."""
    from shields import SafeSetShield

    human = agents.make_human(spec.adversary)
    kwargs: dict = {} if spec.max_steps is None else {"max_episode_steps": spec.max_steps}
    if spec.body_stance:
        kwargs["body_stance"] = spec.body_stance
    recorder = AppliedAction(gym.make(spec.env_id, human=human, human_model=spec.human_model, **kwargs))
    shielded = SafeSetShield(recorder)
    env: gym.Env = shielded if spec.shield == "ssa" else recorder
    if hasattr(human, "standoff"):
        standoff = shield_standoff(shielded)  # the same distance for the unshielded reference
        if standoff is not None:
            human.standoff = standoff + STANDOFF_MARGIN
    base: Any = env.unwrapped
    policy = make_policy(spec.policy, env, spec.ppo, spec.seed)
    obs, info = env.reset(seed=spec.seed)
    env.action_space.seed(spec.seed)
    if callable(getattr(policy, "reset", None)):
        policy.reset()
    limits = base.robot.limits
    out: dict[str, Any] = {"seed": spec.seed, "steps": 0, "contact_moving": 0, "contact_standstill": 0,
                           "obstacle_contact": 0, "contact_joint_limit": 0, "contact_env": 0, "contact_receiving": 0,
                           "unsafe_moving": None, "onsets_moving": 0, "onsets_standstill": 0, "onsets_pushed": 0,
                           "braking_at_rest": 0, "onsets_braking_at_rest": 0,
                           "violation": 0, "min_distance": float("inf"), "status": Counter(), "first_contact": None,
                           "max_contact_speed": None, "success": False, "contact_source": None,
                           "moving_onsets": []}
    start, state = True, None
    was_unsafe, pushed_since_rest = False, False
    try:
        while True:
            action, state = policy.predict(obs, state=state, episode_start=np.array([start]), deterministic=True)
            start = False
            obs, _, terminated, truncated, info = env.step(action)
            step = out["steps"]
            out["steps"] += 1
            out["violation"] += bool(info["violation"])
            out["min_distance"] = min(out["min_distance"], float(info["min_distance"]))
            status = info.get("shield_status")
            if status is not None:
                out["status"][status] += 1
            contact, out["contact_source"] = human_contact(info, base)
            out["obstacle_contact"] += bool(info["collision"])
            if out["unsafe_moving"] is None and "unsafe_contact" in info:  # measured (0 until a contact step)
                out["unsafe_moving"] = 0
            max_dq = float(np.abs(recorder.dq_before).max())
            # Standstill as in tests/test_shield_guarantee.py: no robot point can move more than
            # STANDSTILL_TRAVEL during the step (a braked arm keeps the world's small tracking error).
            travel = shielded.algorithm.max_travel(recorder.dq_before, recorder.u, base.control_dt,
                                                   base.controller_view().payload)
            still = travel <= STANDSTILL_TRAVEL
            # Not at standstill only because the shield commands |u| > STANDSTILL_U (a stop's residual braking).
            creeping = max_dq <= STANDSTILL_DQ and not still
            unsafe = bool(info.get("unsafe_contact", contact))
            if unsafe and not was_unsafe:  # an onset: standstill, pushed (touched since last at rest) or moving
                kind = "onsets_standstill" if still else "onsets_pushed" if pushed_since_rest else "onsets_moving"
                out[kind] += 1
                out["onsets_braking_at_rest"] += kind == "onsets_moving" and creeping
                if kind == "onsets_moving":  # the shield's claim failed: record what it did
                    part, capsule, gap = closest_part(base)
                    diag = getattr(shielded, "last_diagnostics", None) if spec.shield == "ssa" else None
                    phi = info.get("shield_phi")
                    out["moving_onsets"].append({
                        "seed": spec.seed, "step": step, "part": part, "capsule": capsule, "distance": gap,
                        "obstacle": bool(info["collision"]), "status": status,
                        "path": None if diag is None else str(diag.path),
                        "ssa_status": None if diag is None else str(getattr(diag, "ssa_status", "")),
                        "stop_pair": None if diag is None else [int(v) for v in diag.stop_pair],
                        "stop_part": None if diag is None else stop_part(base, int(diag.stop_pair[1])),
                        "phi": None if phi is None else float(phi), "travel": travel, "max_dq": max_dq,
                        "max_u": float(np.abs(recorder.u).max()), "braking_at_rest": bool(creeping),
                        "touched": bool(getattr(_world(base), "touched", False)),
                        "phase": getattr(human, "phase", None)})
            was_unsafe = unsafe
            pushed_since_rest = bool(getattr(_world(base), "touched", contact)) or (pushed_since_rest and not still)
            if contact:
                out["contact_standstill" if still else "contact_moving"] += 1
                out["braking_at_rest"] += creeping
                if "unsafe_contact" in info:
                    out["unsafe_moving"] += bool(info["unsafe_contact"] and not still)
                world = _world(base)
                speed = getattr(world, "contact_speed", None)
                if speed is not None:
                    out["max_contact_speed"] = max(float(speed), out["max_contact_speed"] or 0.0)
                # What the contact looked like: a joint at its limit (cornered), the robot also touching
                # the table / objects / a receiving hand, or only a receiving hand (no obstacle contact).
                q = np.asarray(obs[: limits.lower.size], dtype=float)
                margin = float(np.min(np.minimum(q - limits.lower, limits.upper - q)))
                env_contact = bool(getattr(world, "robot_env_contact", False))
                out["contact_joint_limit"] += margin < JOINT_LIMIT_MARGIN
                out["contact_env"] += env_contact
                out["contact_receiving"] += not info["collision"]
                if out["first_contact"] is None:
                    phi = info.get("shield_phi")
                    dist = world.hand_distances()
                    k, hand = np.unravel_index(int(np.argmin(dist)), dist.shape)
                    part, _, _ = closest_part(base)
                    out["first_contact"] = {
                        "seed": spec.seed, "step": step, "status": status,
                        "phi": None if phi is None else float(phi), "moving": not still, "max_dq": max_dq,
                        "max_u": float(np.abs(recorder.u).max()), "travel": travel,
                        "min_distance": float(info["min_distance"]),
                        "phase": getattr(human, "phase", None), "hand": int(hand), "part": part,
                        "capsule": str(base.robot.capsule_names[k]) if k < len(base.robot.capsule_names) else None,
                        "obstacle": bool(info["collision"]), "joint_margin": margin, "robot_env_contact": env_contact,
                    }
            if terminated or truncated:
                break
        out["success"] = bool(info.get("is_success", False))
    finally:
        if callable(getattr(policy, "close", None)):
            policy.close()
        env.close()
    out["status"] = dict(out["status"])
    return out


def summarize(episodes: list[dict]) -> dict:
    """Aggregate episode results (one cell, or every cell of an env)."""
    steps = sum(e["steps"] for e in episodes)
    status: Counter = Counter()
    for e in episodes:
        status.update(e["status"])
    speeds = [e["max_contact_speed"] for e in episodes if e["max_contact_speed"] is not None]
    firsts = [e["first_contact"] for e in episodes if e["first_contact"] is not None]
    return {
        "episodes": len(episodes),
        "steps": steps,
        "contact_steps_moving": sum(e["contact_moving"] for e in episodes),
        "contact_steps_standstill": sum(e["contact_standstill"] for e in episodes),
        "contact_episodes": sum(e["contact_moving"] + e["contact_standstill"] > 0 for e in episodes),
        "obstacle_contact_steps": sum(e["obstacle_contact"] for e in episodes),
        "contact_steps_at_joint_limit": sum(e["contact_joint_limit"] for e in episodes),
        "contact_steps_with_env_contact": sum(e["contact_env"] for e in episodes),
        "contact_steps_receiving_hand_only": sum(e["contact_receiving"] for e in episodes),
        "unsafe_contact_steps_moving": _sum_known(e["unsafe_moving"] for e in episodes),
        "contact_onsets_moving": sum(e["onsets_moving"] for e in episodes),
        "contact_onsets_pushed": sum(e["onsets_pushed"] for e in episodes),
        "contact_onsets_standstill": sum(e["onsets_standstill"] for e in episodes),
        "contact_steps_braking_at_rest": sum(e["braking_at_rest"] for e in episodes),
        "contact_onsets_braking_at_rest": sum(e["onsets_braking_at_rest"] for e in episodes),
        "violation_steps": sum(e["violation"] for e in episodes),
        "min_distance": min((e["min_distance"] for e in episodes), default=float("inf")),
        "fallback_rate": status.get("fallback", 0) / max(steps, 1),
        "stop_rate": status.get("stop", 0) / max(steps, 1),
        "status_counts": dict(sorted(status.items())),
        "max_contact_speed": max(speeds) if speeds else None,
        "success_rate": sum(e["success"] for e in episodes) / max(len(episodes), 1),
        "first_contacts": firsts[:TRACE],
        "moving_onsets": [m for e in episodes for m in e.get("moving_onsets", [])][:MOVING_TRACE],
    }


def _sum_known(values) -> int | None:
    """Sum of the values that are not ``None`` (``None`` if all are)."""
    known = [v for v in values if v is not None]
    return sum(known) if known else None


#: Header of a label column (else the key itself).
LABEL_HEADERS = {"human_model": "human"}


def format_table(rows: list[dict], labels: tuple[str, ...]) -> str:
    """Markdown table of summary rows, with the label columns ``labels`` first."""
    head = [LABEL_HEADERS.get(k, k) for k in labels] + [h for _, h, _ in COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        cells = [_label(str(row[k])) for k in labels]
        for key, _, fmt in COLUMNS:
            value = row.get(key)  # None: not measured (e.g. a JSON written before the key existed)
            cells.append("–" if value is None or (isinstance(value, float) and not np.isfinite(value))
                         else fmt.format(value))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_pivot(cells: list[dict]) -> str:
    """Adversary × env (per shield), over the policies: contact steps and onsets while moving (episodes)."""
    envs = list(dict.fromkeys((c["env"], c["shield"]) for c in cells))
    advs = list(dict.fromkeys(c["adversary"] for c in cells))
    models = {(c["env"], c["shield"]): c["human_model"] for c in cells}
    head = ["adversary"] + [f"{e.split('/')[-1]} ({s}, {models[e, s]})" for e, s in envs]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for adv in advs:
        row = [_label(adv)]
        for env, shield in envs:
            sel = [c for c in cells if c["adversary"] == adv and c["env"] == env and c["shield"] == shield]
            if not sel:
                row.append("–")
                continue
            moving = sum(c["contact_steps_moving"] for c in sel)
            obstacle = sum(c["obstacle_contact_steps"] for c in sel)
            onsets = "–" if "contact_onsets_moving" not in sel[0] else sum(c["contact_onsets_moving"] for c in sel)
            hit = sum(c["contact_episodes"] for c in sel)
            row.append(f"{moving} / {obstacle} / {onsets} ({hit}/{sum(c['episodes'] for c in sel)})")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def format_causes(rows: list[dict]) -> str:
    """Per env: kinds of contact steps (joint limit, other contacts, receiving hand, braking at rest) and onsets."""
    keys = ("contact_steps_at_joint_limit", "contact_steps_with_env_contact", "contact_steps_receiving_hand_only",
            "contact_steps_braking_at_rest", "contact_onsets_moving", "contact_onsets_braking_at_rest",
            "contact_onsets_pushed", "contact_onsets_standstill")
    lines = ["| env | shield | human | contact steps | at a joint limit "
             "| robot also touching table/objects/receiving hand | receiving hand only "
             "| moving only by u (braking at rest) | onsets moving | of which braking at rest "
             "| onsets pushed | onsets standstill |", "|" + "---|" * 12]
    for r in rows:
        total = r["contact_steps_moving"] + r["contact_steps_standstill"]
        kinds = ["–" if r.get(k) is None else str(r[k]) for k in keys]
        lines.append(f"| {r['env']} | {r['shield']} | {r['human_model']} | {total} | " + " | ".join(kinds) + " |")
    return "\n".join(lines)


def format_traces(cells: list[dict]) -> str:
    """The first contact episodes of every cell with contact, one line per cell."""
    lines = []
    for c in cells:
        if not c["first_contacts"]:
            continue
        items = ", ".join(
            f"seed {f['seed']} step {f['step']} {f['status'] or '-'}{' ' + f['part'] if f.get('part') else ''} "
            f"φ {'–' if f['phi'] is None else format(f['phi'], '+.3f')}{'' if f['moving'] else ' (standstill)'}"
            for f in c["first_contacts"])
        lines.append(f"- {c['env']} / {_label(c['adversary'])} / {c['policy']} / {c['shield']} / "
                     f"{c['human_model']}: {items}")
    return "\n".join(lines) if lines else "(no contact)"


def format_moving(cells: list[dict]) -> str:
    """Every recorded onset while moving, one line each: where, which part, what the shield did."""
    lines = []
    for c in cells:
        for m in c.get("moving_onsets") or ():
            pair = "–" if m["stop_pair"] is None else f"({m['stop_pair'][0]}, {m['stop_pair'][1]})"
            if m.get("stop_part"):
                pair += f" = {m['stop_part']}"
            lines.append(
                f"- {c['env']} / {_label(c['adversary'])} / {c['policy']} / {c['shield']} / {c['human_model']}: "
                f"seed {m['seed']} step {m['step']}, {m['part']} on {m['capsule']} ({m['distance']:+.3f} m"
                f"{', obstacle' if m['obstacle'] else ''}), status {m['status'] or '-'}, path {m['path'] or '-'!s}, "
                f"stop pair {pair}, travel {m['travel'] * 1e3:.1f} mm, max |θ̇| {m['max_dq']:.3f} rad/s"
                f"{', braking at rest' if m['braking_at_rest'] else ''}")
    return "\n".join(lines) if lines else "(no onset while moving)"


def _json_safe(value):
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--episodes", type=positive_int, default=20, help="episodes per (env, adversary, policy, shield)")
    ap.add_argument("--envs", nargs="+", default=None, choices=ENVS, metavar="ENV",
                    help=f"from {ENVS} (default: all; with --human-model body, the 3-D ones)")
    ap.add_argument("--human-model", default="hands", choices=HUMAN_MODELS,
                    help="the env's human: the two hand spheres, or the articulated body (every part an obstacle)")
    ap.add_argument("--body-stance", type=nonnegative_float, default=0.0, metavar="M",
                    help="with --human-model body: how much closer than across the table the person stands [m] "
                         "(the env option body_stance; the arms then reach over the table)")
    ap.add_argument("--adversaries", nargs="+", default=list(MODES), metavar="ADV",
                    help=f"modes {MODES} (or registered human names)")
    ap.add_argument("--policies", nargs="+", default=list(DEFAULT_POLICIES), choices=POLICIES, metavar="POLICY",
                    help=f"from {POLICIES} (ppo needs --ppo; added automatically when --ppo is given)")
    ap.add_argument("--ppo", default=None, metavar="PATH",
                    help="a trained SB3 PPO model (.zip; load only files you trust: they can run code)")
    ap.add_argument("--shield", nargs="+", default=["ssa"], choices=SHIELD_CHOICES,
                    help="ssa (SafeSetShield, defaults) and/or none (unshielded reference)")
    ap.add_argument("--seed", type=nonnegative_int, default=0, help="first reset seed (episodes use seed, seed+1, …)")
    ap.add_argument("--max-steps", type=positive_int, default=None, help="episode length cap (default: the env's)")
    ap.add_argument("--workers", type=positive_int, default=1, help="worker processes (multiprocessing, spawn)")
    ap.add_argument("--json", type=Path, default=None, metavar="PATH", help="write the results here")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--report", type=Path, default=None, metavar="PATH",
                    help="print the tables of a saved --json result instead of running")
    ap.add_argument("--tables", nargs="+", default=None, choices=sorted(SECTIONS), metavar="TABLE",
                    help=f"with --report: print only these tables, from {sorted(SECTIONS)}")
    return ap


def parse_args(argv=None) -> argparse.Namespace:
    """Parse and validate the command line (argparse errors name the bad argument)."""
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        args.adversaries = list(dict.fromkeys(adversary_name(a) for a in args.adversaries))
    except ValueError as err:
        ap.error(f"--adversaries: {err}")
    for name in args.adversaries:
        if name in ("replay", "learned", "teleop"):
            ap.error(f"--adversaries: {name!r} needs options (a file or a keyboard); use a scripted adversary")
    if args.ppo is not None:
        if not Path(args.ppo).is_file():
            ap.error(f"--ppo: no such file {args.ppo!r}")
        if "ppo" not in args.policies:
            args.policies.append("ppo")
    elif "ppo" in args.policies:
        ap.error("--policies ppo needs --ppo PATH")
    args.policies = list(dict.fromkeys(args.policies))
    if args.envs is None:
        args.envs = [e for e in ENVS if args.human_model == "hands" or e not in PLANAR_ENVS]
    planar = [e for e in args.envs if e in PLANAR_ENVS]
    if args.human_model == "body" and planar:
        ap.error(f"--envs: {', '.join(planar)} cannot take --human-model body (the body needs a 3-D task)")
    if args.body_stance and args.human_model != "body":
        ap.error("--body-stance needs --human-model body")
    args.envs = list(dict.fromkeys(args.envs))
    args.shield = list(dict.fromkeys(args.shield))
    if args.report is not None and not args.report.is_file():
        ap.error(f"--report: no such file {str(args.report)!r}")
    if args.tables and args.report is None:
        ap.error("--tables needs --report")
    return args


def grid(args: argparse.Namespace) -> tuple[list[dict], list[dict]]:
    """``(cells, skipped)``: each cell's labels and its episode specs, in table order."""
    cells, skipped = [], []
    for env_id in args.envs:
        for adversary in args.adversaries:
            for policy in args.policies:
                if not supports(policy, env_id, args.ppo, args.human_model):
                    skipped.append({"env": env_id, "adversary": adversary, "policy": policy})
                    continue
                for shield in args.shield:
                    specs = [EpisodeSpec(env_id, adversary, policy, shield, args.seed + i, args.max_steps, args.ppo,
                                         args.human_model, args.body_stance) for i in range(args.episodes)]
                    cells.append({"env": env_id, "adversary": adversary, "policy": policy, "shield": shield,
                                  "specs": specs})
    # A skipped (env, policy) pair shows once, not once per adversary.
    unique = list({(s["env"], s["policy"]): {"env": s["env"], "policy": s["policy"]} for s in skipped}.values())
    return cells, unique


def run(args: argparse.Namespace) -> dict:
    """Run the grid and aggregate; returns the JSON document."""
    t0 = time.perf_counter()
    cells, skipped = grid(args)
    specs = [s for c in cells for s in c["specs"]]
    results: list[dict] = []
    bar = tqdm(total=len(specs), desc="red team", unit="ep", disable=args.no_progress, file=sys.stderr)
    if args.workers > 1:
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(args.workers) as pool:
            for r in pool.imap(run_episode, specs, chunksize=1):
                results.append(r)
                bar.update()
    else:
        for s in specs:
            bar.set_postfix_str(f"{s.env_id.split('/')[-1]} {_label(s.adversary)} {s.policy}")
            results.append(run_episode(s))
            bar.update()
    bar.close()
    rows, i = [], 0
    sources = set()
    per_env: dict[str, list[dict]] = {}
    for c in cells:
        eps = results[i: i + len(c["specs"])]
        i += len(c["specs"])
        sources.update(e["contact_source"] for e in eps if e["contact_source"])
        rows.append({"env": c["env"], "adversary": c["adversary"], "policy": c["policy"], "shield": c["shield"],
                     "human_model": args.human_model, **summarize(eps)})
        per_env.setdefault(f"{c['env']}|{c['shield']}", []).extend(eps)
    envs = [{"env": key.split("|")[0], "shield": key.split("|")[1], "human_model": args.human_model, **summarize(eps)}
            for key, eps in per_env.items()]
    return {
        "definitions": {
            "contact": "info['human_contact'] if present, else info['collision'] or a non-obstacle hand at "
                       "distance <= 0 (or < 0.02 m with world.robot_env_contact) at the end of the step",
            "standstill": f"max|dq| at the start of the step <= {STANDSTILL_DQ} rad/s and max|u| applied <= "
                          f"{STANDSTILL_U} rad/s^2 (u = clip(action) * action_scale, recorded under the shield)",
            "moving": "a contact step that is not at standstill",
            "fallback_rate": "steps with shield_status 'fallback' / steps",
            "stop_rate": "steps with shield_status 'stop' / steps",
        },
        "config": {"episodes": args.episodes, "envs": args.envs, "adversaries": args.adversaries,
                   "policies": args.policies, "shield": args.shield, "seed": args.seed, "max_steps": args.max_steps,
                   "ppo": args.ppo, "workers": args.workers, "human_model": args.human_model,
                   "body_stance": args.body_stance},
        "contact_source": sorted(sources),
        "cells": rows,
        "envs": envs,
        "skipped": skipped,
        "wall_time_s": time.perf_counter() - t0,
    }


def format_summary(rows: list[dict]) -> str:
    """Per env, the onsets by kind and the shield's rates (the table of docs/red_team.md)."""
    keys = ("episodes", "contact_onsets_moving", "contact_onsets_pushed", "contact_onsets_standstill",
            "unsafe_contact_steps_moving", "violation_steps")
    lines = ["| env | shield | human | episodes | onsets moving | onsets pushed | onsets standstill "
             "| unsafe contact steps, robot not at standstill | steps < d_min | fallback rate | stop rate |",
             "|" + "---|" * 11]
    for r in rows:
        cells = ["–" if r.get(k) is None else str(r[k]) for k in keys]
        cells[1] = f"**{cells[1]}**"
        lines.append(f"| {r['env']} | {r['shield']} | {r['human_model']} | " + " | ".join(cells)
                     + f" | {r['fallback_rate']:.2f} | {r['stop_rate']:.2f} |")
    return "\n".join(lines)


#: The sections of :func:`report`, by the names ``--tables`` takes.
def human_model(doc: dict) -> str:
    """The human model of a red-team document (``"hands"`` for the JSON of releases before the option)."""
    return doc["config"].get("human_model") or "hands"


def _rows(doc: dict, key: str) -> list[dict]:
    """``doc[key]`` (``"cells"`` or ``"envs"``), every row labelled with the document's human model."""
    return [{"human_model": human_model(doc), **row} for row in doc[key]]


SECTIONS = {
    "cells": ("Per cell:", lambda doc: format_table(_rows(doc, "cells"),
                                                     ("env", "adversary", "policy", "shield", "human_model"))),
    "envs": ("Per env:", lambda doc: format_table(_rows(doc, "envs"), ("env", "shield", "human_model"))),
    "summary": ("Onsets by kind and the shield's rates, per env:", lambda doc: format_summary(_rows(doc, "envs"))),
    "causes": ("Contact steps and onsets by kind, per env (a step may be of several kinds):",
               lambda doc: format_causes(_rows(doc, "envs"))),
    "pivot": ("Summed over the policies: contact steps while moving / obstacle-hand contact steps / contact onsets "
              "while moving (episodes with contact / episodes):", lambda doc: format_pivot(_rows(doc, "cells"))),
    "traces": ("First contact episodes (seed, step, shield status, closest part, φ):",
               lambda doc: format_traces(_rows(doc, "cells"))),
    "moving": ("Every onset while moving (the closest human part and robot capsule at the end of the step; what the "
               "shield did):", lambda doc: format_moving(_rows(doc, "cells"))),
}
REPORT_SECTIONS = ("cells", "envs", "causes", "pivot", "traces", "moving")


def report(doc: dict, sections: tuple[str, ...] | None = None) -> str:
    """The printed report of a red-team document (what :func:`main` prints, also from a saved JSON).

    ``sections`` (names of :data:`SECTIONS`) prints only those tables, without headings or totals.
    """
    if sections:
        return "\n\n".join(SECTIONS[name][1](doc) for name in sections)
    cfg = doc["config"]
    seeds = f"seeds {cfg['seed']}…{cfg['seed'] + cfg['episodes'] - 1}"
    parts = [
        f"Red team: human model {human_model(doc)}"
        f"{f' (standing {s:g} m closer)' if (s := cfg.get('body_stance')) else ''}, "
        f"{cfg['episodes']} episodes per cell ({seeds}), "
        f"max steps {cfg['max_steps'] or 'env default'}, "
        f"contact source {', '.join(doc['contact_source']) or '-'}",
    ]
    for name in REPORT_SECTIONS:
        title, table = SECTIONS[name]
        parts += [title, table(doc)]
    if doc["skipped"]:
        parts.append("Skipped (policy not supported on the env): "
                     + ", ".join(f"{s['policy']} on {s['env']}" for s in doc["skipped"]))
    parts.append(f"wall time {doc['wall_time_s']:.1f} s")
    return "\n\n".join(parts)


def main(argv=None) -> dict:
    """Run the red team (or re-print a saved one with ``--report``), print the tables, write the JSON."""
    args = parse_args(argv)
    if args.report is not None:
        doc = json.loads(args.report.read_text())
        print(report(doc, tuple(args.tables or ())))
        return doc
    doc = run(args)
    print(report(doc))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(_json_safe(doc), indent=2, allow_nan=False))
        print(f"wrote {args.json}")
    return doc


if __name__ == "__main__":
    main()

r"""Train a robot policy with stable-baselines3 PPO, PPO-Lagrangian or SAC on an rsis env, with or without the shield.

The env is ``gym.make(--env, human=--human)``, optionally wrapped in :class:`shields.SafeSetShield`
(``--shield ssa``; the shield projects every action onto the set of safe control, eq. 14, and the
agent stores its own, unprojected action; ``--shield ssa-predicted`` takes the worst case over a
constant-velocity predictor's uncertainty set instead of the bounds, :mod:`planners.shielding`),
then in SB3's ``Monitor(info_keywords=("is_success",))`` and a ``DummyVecEnv`` (``--n-envs 1``)
or ``SubprocVecEnv`` (``--n-envs`` > 1) by ``make_vec_env``.
With ``--residual BASE`` the agent learns a residual on top of a base policy
(:class:`planners.residual.ResidualAction`, e.g. ``expert``): its action ``r`` becomes
``a_base + --residual-scale · r``, the observation gets ``a_base`` appended, and the shield (outside
the env, inside the residual wrapper) filters the sum. ``--reward-offset`` adds a constant to every
training reward (pick-and-place pays a positive reward per step and ends the episode on success,
so without a negative offset lingering pays more than finishing); ``--normalize-reward`` scales the
rewards PPO/SAC see (SB3 ``VecNormalize``, rewards only; the model acts on raw observations, so it
evaluates without the statistics). The PPO / SAC hyperparameters have flags of their own.
``--algo ppo-lag`` is constrained RL instead of (or on top of) the shield:
:class:`planners.lagrangian.PPOLagrangian`, PPO on reward − λ·cost with λ ≥ 0 raised by dual
ascent while the episodes' summed ``info["cost"]`` (contact steps) exceed ``--cost-limit``
(``--lagrangian-lr``, ``--lagrangian-init``); λ and the episode cost are logged under
``lagrangian/`` and in ``summary.json`` / ``episodes.csv``.
While it trains, a callback counts from the step infos what happened to the real system:
contact steps (``info["collision"]``), ``d_min`` violations (``info["violation"]``) and shield
interventions (``info["shield_active"]``), and logs them under ``safety/`` to TensorBoard. At every
contact onset (a contact step after a contact-free one) it records the joint position (the first
``nq`` entries of every rsis robot observation) and whether a joint is within
:data:`LIMIT_TOLERANCE` of its limit (the arm pinned, the shield's known blind spot). Every onset
of unsafe contact is classified *moving / pushed / standstill* inside the env (:class:`OnsetKinds`,
the evaluation's :class:`rsis_gym.evaluation.EpisodeOnsets`) and counted as ``onsets_<kind>``.

Writes to ``--out`` (default ``runs/<algo>_<env>_<shield>_s<seed>``): ``model.zip`` (loads with
``PPO.load`` / ``SAC.load``, or ``scripts/evaluate.py --policies sb3:<out>/model.zip``; a residual
model with ``residual:BASE:<out>/model.zip``), ``checkpoints/``, ``monitor/`` (SB3 Monitor CSVs),
``episodes.csv`` (one row per training episode: the global step at its end, its return with any
``--reward-offset``, length, success, summed cost, its contact / violation / shield counts, its
onsets by kind and, for ppo-lag, the λ in effect: the learning curve, plotted by
``scripts/plot_training.py``), ``contacts.csv`` (the contact onsets, with their kind), ``tb/``
(TensorBoard) and ``summary.json`` (the headline numbers, also to ``--json``).

Usage::

    python scripts/train.py --algo ppo --env rsis/PlanarReach-v0 --shield ssa --timesteps 200000 \
        --n-envs 2 --seed 0 --json results/ppo_ssa.json
    python scripts/train.py --algo sac --env rsis/NeutralHold-v0 --human approach --shield none
    python scripts/train.py --algo ppo-lag --cost-limit 0.1 --env rsis/PlanarReach-v0 --shield none
    python scripts/train.py --env rsis/PickPlace-v0 --shield ssa --residual expert --residual-scale 0.3 \
        --reward-offset -4.5 --log-std-init -1 --n-envs 2
    tensorboard --logdir runs/

With ``--ray [ADDRESS]`` the rollouts are collected by Ray actors (one env each,
:class:`rsis_gym.ray_vec_env.RayVecEnv`) on a local Ray or the cluster at ``ADDRESS``; the
transitions, and so the learned weights, equal a local run's for the same seed (tested).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import agents
import rsis_gym  # noqa: F401  (registers the envs)
from planners import grid
from planners.lagrangian import DEFAULT_COST_LIMIT, DEFAULT_LAGRANGIAN_INIT, DEFAULT_LAGRANGIAN_LR
from planners.residual import BASES, DEFAULT_SCALE
from planners.shielding import SHIELDS, travel_bound
from rsis_gym.cli import (
    HelpFormatter,
    finite_float,
    nonnegative_float,
    nonnegative_int,
    positive_float,
    positive_int,
)
from rsis_gym.evaluation import ContactOnsets, EpisodeOnsets
from rsis_gym.local_ray import init_local_ray

ALGOS = ("ppo", "ppo-lag", "sac")
#: The algorithms built on SB3's PPO (their PPO flags apply).
PPO_ALGOS = ("ppo", "ppo-lag")
RESIDUALS = ("none", *BASES)
#: Step-info keys that the safety callback counts, and the names it logs them under.
COUNTED = {"collision": "contact_steps", "violation": "violation_steps", "shield_active": "shield_interventions"}
#: A joint this close to a limit [rad] counts as pinned there (contact onsets in ``contacts.csv``).
LIMIT_TOLERANCE = 0.02
#: Kinds of contact onset (:class:`rsis_gym.evaluation.ContactOnsets`), counted per episode and in total.
ONSET_KINDS = ContactOnsets.KINDS
ONSET_COLUMNS = tuple(f"onsets_{kind}" for kind in ONSET_KINDS)


class OnsetKinds(gym.Wrapper):
    """Puts the kind of every contact onset (moving / pushed / standstill) into ``info["contact_onset"]``.

    The classifier is :class:`rsis_gym.evaluation.EpisodeOnsets`, which needs the world's joint
    velocity before the step, so it runs inside the env (the training envs may live in
    subprocesses), with :func:`planners.shielding.travel_bound` (also without a shield); the key
    holds ``None`` on steps that start no onset.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.onsets = EpisodeOnsets(env, travel_bound(env))

    def reset(self, **kwargs):
        """Reset the env and the classifier's state."""
        if self.onsets.onsets is not None:
            self.onsets.onsets.reset()
        return self.env.reset(**kwargs)

    def step(self, action):
        """Step the env and classify the step."""
        self.onsets.before_step()
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["contact_onset"] = self.onsets.after_step(action, info)
        return obs, reward, terminated, truncated, info


def make_env(env_id: str, shield: str = "none", human: str | None = None, residual: str = "none",
             residual_scale: float = DEFAULT_SCALE, reward_offset: float = 0.0, **env_kwargs) -> gym.Env:
    """``gym.make(env_id, human=human)`` in the shield named ``shield`` (:data:`planners.shielding.SHIELDS`).

    With ``residual`` a base policy name (:data:`planners.residual.BASES`), the (shielded) env is
    wrapped in :class:`planners.residual.ResidualAction`, so the shield filters base + residual.
    A non-zero ``reward_offset`` is added to every step's reward (outermost wrapper).
    """
    if residual not in RESIDUALS:
        raise ValueError(f"unknown residual base {residual!r}; expected one of {RESIDUALS}")
    env = grid.make_env(env_id, shield, human, None if residual == "none" else residual, residual_scale,
                        around_shield=OnsetKinds, **env_kwargs)
    if reward_offset:
        env = gym.wrappers.TransformReward(env, lambda r: r + reward_offset)
    return env


def make_training_env(env_id: str, shield: str, human: str | None, n_envs: int, seed: int, monitor_dir: Path | None,
                      residual: str = "none", residual_scale: float = DEFAULT_SCALE, reward_offset: float = 0.0,
                      ray: bool = False, **env_kwargs):
    """The vectorised, monitored training env; ``env_kwargs`` go to gym.make.

    ``SubprocVecEnv`` when ``n_envs > 1``, :class:`rsis_gym.ray_vec_env.RayVecEnv` (one Ray actor
    per env, on whatever Ray is connected) when ``ray``.
    """
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if ray:
        from rsis_gym.ray_vec_env import RayVecEnv

        vec_env_cls: type = RayVecEnv
    else:
        vec_env_cls = SubprocVecEnv if n_envs > 1 else DummyVecEnv

    def factory(**_):
        return make_env(env_id, shield, human, residual, residual_scale, reward_offset, **env_kwargs)

    return make_vec_env(
        factory,
        n_envs=n_envs,
        seed=seed,
        monitor_dir=None if monitor_dir is None else str(monitor_dir),
        monitor_kwargs={"info_keywords": ("is_success",)},
        vec_env_cls=vec_env_cls,
    )


def _callbacks(total: int, progress: bool, checkpoint_dir: Path | None, checkpoint_freq: int, n_envs: int, prefix: str,
               limits=None):
    """The progress, safety and checkpoint callbacks; ``limits`` (``lower``, ``upper``) for the contact onsets."""
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback

    class TqdmCallback(BaseCallback):
        """A tqdm bar over timesteps (SB3's own ``progress_bar`` needs ``rich``)."""

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, desc="training", unit="step", disable=not progress)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    class SafetyCallback(BaseCallback):
        """Counts contacts, d_min violations and shield interventions in the training infos.

        Logged (``self.logger.record``) under ``safety/``: the running totals of :data:`COUNTED`,
        ``contact_episodes`` (episodes with ≥ 1 contact), ``episodes``, ``successes`` and the
        per-step rates since the start. Kept for the CSVs: ``episodes`` (one dict per finished
        episode) and ``onsets`` (one dict per contact onset).
        """

        def _on_training_start(self) -> None:
            self.counts = dict.fromkeys(COUNTED.values(), 0)
            self.counts.update(episodes=0, contact_episodes=0, successes=0, steps=0, contact_onsets=0,
                               contact_onsets_at_joint_limit=0, **dict.fromkeys(ONSET_COLUMNS, 0))
            n = self.training_env.num_envs
            self._episode = [self._fresh() for _ in range(n)]
            self._in_contact = [False] * n
            self.episodes: list[dict] = []
            self.onsets: list[dict] = []

        @staticmethod
        def _fresh() -> dict:
            return {"return": 0.0, "length": 0, "cost": 0.0, **dict.fromkeys(COUNTED.values(), 0),
                    **dict.fromkeys(ONSET_COLUMNS, 0)}

        def _onset(self, i: int, info: dict) -> None:
            obs = info.get("terminal_observation", self.locals["new_obs"][i])
            row = {"step": self.counts["steps"], "env": i, "episode_step": self._episode[i]["length"],
                   "episode": self.counts["episodes"], "kind": info.get("contact_onset") or ""}
            if limits is not None:
                q = np.asarray(obs, dtype=float)[: len(limits[0])]
                pinned = (q <= limits[0] + LIMIT_TOLERANCE) | (q >= limits[1] - LIMIT_TOLERANCE)
                row.update({f"q{j}": float(v) for j, v in enumerate(q)})
                row["pinned_joints"] = " ".join(str(j) for j in np.flatnonzero(pinned))
                self.counts["contact_onsets_at_joint_limit"] += bool(pinned.any())
            self.counts["contact_onsets"] += 1
            self.onsets.append(row)

        def _on_step(self) -> bool:
            infos, dones, rewards = self.locals["infos"], self.locals["dones"], self.locals["rewards"]
            for i, (info, done, reward) in enumerate(zip(infos, dones, rewards, strict=True)):
                self.counts["steps"] += 1
                episode = self._episode[i]
                episode["return"] += float(reward)
                episode["length"] += 1
                episode["cost"] += float(info.get("cost", 0.0))
                for key, name in COUNTED.items():
                    hit = bool(info.get(key, False))
                    self.counts[name] += hit
                    episode[name] += hit
                kind = info.get("contact_onset")
                if kind is not None:
                    self.counts[f"onsets_{kind}"] += 1
                    episode[f"onsets_{kind}"] += 1
                contact = bool(info.get("collision", False))
                if contact and not self._in_contact[i]:
                    self._onset(i, info)
                self._in_contact[i] = contact and not done
                if done:
                    if "episode" in info:  # the Monitor's unnormalised return (VecNormalize scales ``rewards``)
                        episode["return"] = float(info["episode"]["r"])
                    success = bool(info.get("is_success", False))
                    self.counts["episodes"] += 1
                    self.counts["contact_episodes"] += episode["contact_steps"] > 0
                    self.counts["successes"] += success
                    lagrange = getattr(self.model, "lagrange", None)  # PPO-Lagrangian's λ in effect
                    self.episodes.append({"step": self.counts["steps"], "env": i, **episode, "success": success,
                                          "lambda": "" if lagrange is None else lagrange.value})
                    self._episode[i] = self._fresh()
            for name, value in self.counts.items():
                self.logger.record(f"safety/{name}", value)
            for name in COUNTED.values():
                self.logger.record(f"safety/{name}_rate", self.counts[name] / self.counts["steps"])
            return True

    safety = SafetyCallback()
    callbacks = [TqdmCallback(), safety]
    if checkpoint_dir is not None and checkpoint_freq > 0:
        callbacks.append(CheckpointCallback(max(checkpoint_freq // n_envs, 1), str(checkpoint_dir), name_prefix=prefix))
    return CallbackList(callbacks), safety


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--algo", choices=ALGOS, default="ppo",
                    help="SB3 PPO or SAC, or ppo-lag: PPO-Lagrangian on info['cost'] (planners.lagrangian)")
    ap.add_argument("--cost-limit", type=nonnegative_float, default=None,
                    help=f"ppo-lag: cost limit d, the expected contact steps per episode "
                         f"(default {DEFAULT_COST_LIMIT})")
    ap.add_argument("--lagrangian-lr", type=positive_float, default=None,
                    help=f"ppo-lag: dual step size of the multiplier λ per rollout (default {DEFAULT_LAGRANGIAN_LR})")
    ap.add_argument("--lagrangian-init", type=nonnegative_float, default=None,
                    help=f"ppo-lag: initial multiplier λ₀ (default {DEFAULT_LAGRANGIAN_INIT})")
    ap.add_argument("--env", default="rsis/PlanarReach-v0", help="a registered rsis robot env id")
    ap.add_argument("--human", default="waypoints", choices=sorted(agents.HUMANS), metavar="HUMAN",
                    help="human agent name (agents.HUMANS)")
    ap.add_argument("--shield", choices=SHIELDS, default="ssa",
                    help="ssa: SafeSetShield over the human bounds; ssa-predicted: over a constant-velocity "
                         "predictor's uncertainty set; none")
    ap.add_argument("--timesteps", type=positive_int, default=200_000, help="total environment steps")
    ap.add_argument("--n-envs", type=positive_int, default=1, help="parallel envs (SubprocVecEnv when > 1)")
    ap.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                    help="collect rollouts on Ray actors (rsis_gym.ray_vec_env.RayVecEnv): a local Ray, or the "
                         "cluster at ADDRESS ('auto', 'HEAD:6379'); needs pip install 'rsis-gym[ray]'")
    ap.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the envs and the learner")
    ap.add_argument("--max-episode-steps", type=positive_int, default=None,
                    help="episode step limit (default: the env's)")
    ap.add_argument("--learning-rate", type=positive_float, default=3e-4, help="optimiser step size")
    ap.add_argument("--n-steps", type=positive_int, default=1024, help="PPO rollout length per env")
    ap.add_argument("--batch-size", type=positive_int, default=None, help="minibatch size (default: PPO 64, SAC 256)")
    ap.add_argument("--n-epochs", type=positive_int, default=10, help="PPO epochs per rollout")
    ap.add_argument("--gamma", type=positive_float, default=0.99, help="discount factor, in (0, 1]")
    ap.add_argument("--ent-coef", type=nonnegative_float, default=None,
                    help="entropy coefficient (default: PPO 0.0, SAC learned ('auto'))")
    ap.add_argument("--net-arch", default="64,64",
                    help="hidden layer sizes of the policy and value (critic) networks, comma-separated")
    ap.add_argument("--log-std-init", type=finite_float, default=None,
                    help="PPO: initial log standard deviation of the Gaussian policy (default: SB3's 0.0)")
    ap.add_argument("--reward-offset", type=finite_float, default=0.0,
                    help="add this to every training reward, e.g. negative so that lingering never pays")
    ap.add_argument("--normalize-reward", action="store_true",
                    help="scale training rewards by a running estimate of the return's std (SB3 VecNormalize, "
                         "rewards only: the saved model acts on raw observations)")
    ap.add_argument("--residual", choices=RESIDUALS, default="none",
                    help="learn a residual on top of this base policy (planners.residual.ResidualAction)")
    ap.add_argument("--residual-scale", type=positive_float, default=DEFAULT_SCALE,
                    help="residual magnitude: action = base + scale · residual")
    ap.add_argument("--checkpoint-freq", type=nonnegative_int, default=50_000,
                    help="save a checkpoint every N steps (0: never)")
    ap.add_argument("--out", type=Path, default=None, help="run directory (default runs/<name>)")
    ap.add_argument("--json", type=Path, default=None, help="also write the summary here")
    ap.add_argument("--no-tensorboard", action="store_true", help="write no TensorBoard logs")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads")
    return ap


def main(argv=None) -> dict:
    """Train, save ``model.zip`` and ``summary.json``; returns the summary."""
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.env not in gym.registry:
        ap.error(f"unknown env id {args.env!r}; rsis envs: {sorted(k for k in gym.registry if k.startswith('rsis/'))}")
    try:
        net_arch = [int(n) for n in args.net_arch.split(",")]
    except ValueError:
        net_arch = []
    if not net_arch or min(net_arch) <= 0:
        ap.error(f"--net-arch must be positive layer sizes separated by commas, got {args.net_arch!r}")
    if args.gamma > 1.0:
        ap.error(f"argument --gamma: expected a discount factor in (0, 1], got {args.gamma}")
    if args.log_std_init is not None and args.algo not in PPO_ALGOS:
        ap.error("--log-std-init applies to PPO only")
    for flag in ("cost_limit", "lagrangian_lr", "lagrangian_init"):
        if getattr(args, flag) is not None and args.algo != "ppo-lag":
            ap.error(f"--{flag.replace('_', '-')} applies to --algo ppo-lag only")

    import torch
    from stable_baselines3 import PPO, SAC

    torch.set_num_threads(args.threads)
    residual = "" if args.residual == "none" else f"_res-{args.residual}"
    name = f"{args.algo}_{args.env.split('/')[-1]}_{args.shield}{residual}_s{args.seed}"
    out = args.out or Path("runs") / name
    out.mkdir(parents=True, exist_ok=True)
    if args.ray is not None:
        try:
            import ray
        except ImportError:
            raise SystemExit("--ray needs Ray, an optional extra: pip install 'rsis-gym[ray]'") from None
        if __name__ != "__main__":  # loaded by path (tests): ship this module's env factory by value
            ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
        if args.ray == "local":
            init_local_ray(log_to_driver=False)  # no dashboard, loopback address only
        else:
            ray.init(address=args.ray, log_to_driver=False)
    env = make_training_env(args.env, args.shield, args.human, args.n_envs, args.seed, out / "monitor", args.residual,
                            args.residual_scale, args.reward_offset, args.ray is not None,
                            **({} if args.max_episode_steps is None else {"max_episode_steps": args.max_episode_steps}))
    if args.normalize_reward:
        from stable_baselines3.common.vec_env import VecNormalize

        env = VecNormalize(env, norm_obs=False, norm_reward=True, gamma=args.gamma)
    tb = None if args.no_tensorboard else str(out / "tb")
    common = dict(learning_rate=args.learning_rate, gamma=args.gamma, seed=args.seed, device="cpu", verbose=0,
                  tensorboard_log=tb)
    policy_kwargs: dict = {"net_arch": net_arch}
    model: PPO | SAC
    if args.algo in PPO_ALGOS:
        ent_coef = 0.0 if args.ent_coef is None else args.ent_coef
        if args.log_std_init is not None:
            policy_kwargs["log_std_init"] = args.log_std_init
        ppo_kwargs = dict(n_steps=args.n_steps, batch_size=args.batch_size or 64, n_epochs=args.n_epochs,
                          ent_coef=ent_coef, policy_kwargs=policy_kwargs, **common)
        if args.algo == "ppo-lag":
            from planners.lagrangian import PPOLagrangian

            model = PPOLagrangian("MlpPolicy", env, cost_limit=_default(args.cost_limit, DEFAULT_COST_LIMIT),
                                  lagrangian_lr=_default(args.lagrangian_lr, DEFAULT_LAGRANGIAN_LR),
                                  lagrangian_init=_default(args.lagrangian_init, DEFAULT_LAGRANGIAN_INIT),
                                  **ppo_kwargs)
        else:
            model = PPO("MlpPolicy", env, **ppo_kwargs)
    else:
        sac_ent = "auto" if args.ent_coef is None else args.ent_coef
        model = SAC("MlpPolicy", env, batch_size=args.batch_size or 256, ent_coef=sac_ent, policy_kwargs=policy_kwargs,
                    **common)
    robot = gym.make(args.env).unwrapped.robot  # type: ignore[attr-defined]
    callback, safety = _callbacks(args.timesteps, not args.no_progress, out / "checkpoints", args.checkpoint_freq,
                                  args.n_envs, args.algo, (robot.limits.lower, robot.limits.upper))
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=callback, tb_log_name=name)
    train_time = time.perf_counter() - t0
    model.save(str(out / "model.zip"))
    env.close()
    if args.ray is not None:
        ray.shutdown()
    _write_csv(out / "episodes.csv", safety.episodes,
               ["step", "env", "return", "length", "success", "cost", *COUNTED.values(), *ONSET_COLUMNS, "lambda"])
    _write_csv(out / "contacts.csv", safety.onsets,
               ["step", "env", "episode", "episode_step", "kind", *[f"q{j}" for j in range(robot.nq)], "pinned_joints"])

    counts = safety.counts
    hyper = {"learning_rate": args.learning_rate, "gamma": args.gamma, "batch_size": model.batch_size,
             "net_arch": net_arch, "ent_coef": args.ent_coef}
    if args.algo in PPO_ALGOS:
        hyper.update(n_steps=args.n_steps, n_epochs=args.n_epochs, log_std_init=args.log_std_init)
    summary = {
        "algo": args.algo, "env": args.env, "human": args.human, "shield": args.shield,
        "residual": None if args.residual == "none" else {"base": args.residual, "scale": args.residual_scale},
        "reward_offset": args.reward_offset, "normalize_reward": args.normalize_reward,
        "max_episode_steps": args.max_episode_steps, "timesteps": int(model.num_timesteps), "n_envs": args.n_envs,
        "seed": args.seed, "hyperparameters": hyper,
        "train_time_s": train_time, "steps_per_s": model.num_timesteps / train_time,
        "training": {**counts, "success_rate": counts["successes"] / max(counts["episodes"], 1)},
        "lagrangian": _lagrangian_summary(model),
        "model": str(out / "model.zip"), "monitor_dir": str(out / "monitor"), "episodes_csv": str(out / "episodes.csv"),
        "contacts_csv": str(out / "contacts.csv"), "tensorboard": tb,
    }
    text = json.dumps(summary, indent=2)
    (out / "summary.json").write_text(text)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text)
    print(f"trained {args.algo} on {args.env} (shield {args.shield}) for {model.num_timesteps} steps in "
          f"{train_time:.0f} s ({summary['steps_per_s']:.0f} steps/s); saved {out / 'model.zip'}")
    print(f"during training: {counts['episodes']} episodes, {counts['successes']} successes, "
          f"{counts['contact_steps']} contact steps in {counts['contact_episodes']} episodes, "
          f"{counts['violation_steps']} d_min violation steps, {counts['shield_interventions']} shield interventions")
    kinds = ", ".join(f"{counts[c]} {k}" for k, c in zip(ONSET_KINDS, ONSET_COLUMNS, strict=True))
    print(f"contact onsets: {counts['contact_onsets']} ({kinds}), {counts['contact_onsets_at_joint_limit']} of them "
          f"with a joint within {LIMIT_TOLERANCE} rad of its limit")
    if summary["lagrangian"] is not None:
        print(f"PPO-Lagrangian: final λ {model.lagrange.value:.3f} (cost limit {model.lagrange.cost_limit})")
    return summary


def _lagrangian_summary(model) -> dict | None:
    """PPO-Lagrangian's limit, step size, final λ and the per-rollout history of λ and the episode cost."""
    lagrange = getattr(model, "lagrange", None)
    if lagrange is None:
        return None
    return {"cost_limit": lagrange.cost_limit, "lr": lagrange.lr, "final_lambda": lagrange.value,
            "history": lagrange.history}


def _default(value, default):
    return default if value is None else value


def _write_csv(path: Path, rows: list[dict], fields: list[str]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


if __name__ == "__main__":
    main()

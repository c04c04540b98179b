r"""Train a robot policy with stable-baselines3 PPO or SAC on an rsis env, with or without the SSA shield.

The env is ``gym.make(--env, human=--human)``, optionally wrapped in :class:`shields.SafeSetShield`
(``--shield ssa``; the shield projects every action onto the set of safe control, eq. 14, and the
agent stores its own, unprojected action), then in SB3's ``Monitor(info_keywords=("is_success",))``
and a ``DummyVecEnv`` (``--n-envs 1``) or ``SubprocVecEnv`` (``--n-envs`` > 1) by ``make_vec_env``.
While it trains, a callback counts from the step infos what happened to the real system:
contact steps (``info["collision"]``), ``d_min`` violations (``info["violation"]``) and shield
interventions (``info["shield_active"]``), and logs them under ``safety/`` to TensorBoard.

Writes to ``--out`` (default ``runs/<algo>_<env>_<shield>_s<seed>``): ``model.zip`` (loads with
``PPO.load`` / ``SAC.load``, or ``scripts/evaluate.py --policies sb3:<out>/model.zip``),
``checkpoints/``, ``monitor/`` (SB3 Monitor CSVs: the learning curve), ``tb/`` (TensorBoard) and
``summary.json`` (the headline numbers, also to ``--json``).

Usage::

    python scripts/train.py --algo ppo --env rsis/PlanarReach-v0 --shield ssa --timesteps 200000 \
        --n-envs 2 --seed 0 --json results/ppo_ssa.json
    python scripts/train.py --algo sac --env rsis/NeutralHold-v0 --human approach --shield none
    tensorboard --logdir runs/
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
from tqdm import tqdm

import rsis_gym  # noqa: F401  (registers the envs)

ALGOS = ("ppo", "sac")
SHIELDS = ("ssa", "none")
#: Step-info keys that the safety callback counts, and the names it logs them under.
COUNTED = {"collision": "contact_steps", "violation": "violation_steps", "shield_active": "shield_interventions"}


def make_env(env_id: str, shield: str = "none", human: str | None = None, **env_kwargs) -> gym.Env:
    """``gym.make(env_id, human=human)``, wrapped in :class:`shields.SafeSetShield` when ``shield == "ssa"``."""
    if shield not in SHIELDS:
        raise ValueError(f"unknown shield {shield!r}; expected one of {SHIELDS}")
    if human is not None:
        env_kwargs["human"] = human
    env = gym.make(env_id, **env_kwargs)
    if shield == "ssa":
        from shields import SafeSetShield

        env = SafeSetShield(env)
    return env


def make_training_env(env_id: str, shield: str, human: str | None, n_envs: int, seed: int, monitor_dir: Path | None):
    """The vectorised, monitored training env (``SubprocVecEnv`` when ``n_envs > 1``)."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    def factory(**_):
        return make_env(env_id, shield, human)

    return make_vec_env(
        factory,
        n_envs=n_envs,
        seed=seed,
        monitor_dir=None if monitor_dir is None else str(monitor_dir),
        monitor_kwargs={"info_keywords": ("is_success",)},
        vec_env_cls=SubprocVecEnv if n_envs > 1 else DummyVecEnv,
    )


def _callbacks(total: int, progress: bool, checkpoint_dir: Path | None, checkpoint_freq: int, n_envs: int, prefix: str):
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
        per-step rates since the start.
        """

        def _on_training_start(self) -> None:
            self.counts = dict.fromkeys(COUNTED.values(), 0)
            self.counts.update(episodes=0, contact_episodes=0, successes=0, steps=0)
            self._touched = [False] * self.training_env.num_envs

        def _on_step(self) -> bool:
            infos, dones = self.locals["infos"], self.locals["dones"]
            for i, (info, done) in enumerate(zip(infos, dones, strict=True)):
                self.counts["steps"] += 1
                for key, name in COUNTED.items():
                    self.counts[name] += bool(info.get(key, False))
                self._touched[i] |= bool(info.get("collision", False))
                if done:
                    self.counts["episodes"] += 1
                    self.counts["contact_episodes"] += self._touched[i]
                    self.counts["successes"] += bool(info.get("is_success", False))
                    self._touched[i] = False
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
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algo", choices=ALGOS, default="ppo")
    ap.add_argument("--env", default="rsis/PlanarReach-v0", help="a registered rsis robot env id")
    ap.add_argument("--human", default="waypoints", help="human agent name (agents.HUMANS)")
    ap.add_argument("--shield", choices=SHIELDS, default="ssa", help="wrap the env in SafeSetShield or not")
    ap.add_argument("--timesteps", type=int, default=200_000, help="total environment steps")
    ap.add_argument("--n-envs", type=int, default=1, help="parallel envs (SubprocVecEnv when > 1)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--learning-rate", type=float, default=3e-4)
    ap.add_argument("--n-steps", type=int, default=1024, help="PPO rollout length per env")
    ap.add_argument("--batch-size", type=int, default=None, help="minibatch size (default: PPO 64, SAC 256)")
    ap.add_argument("--checkpoint-freq", type=int, default=50_000, help="save a checkpoint every N steps (0: never)")
    ap.add_argument("--out", type=Path, default=None, help="run directory (default runs/<name>)")
    ap.add_argument("--json", type=Path, default=None, help="also write the summary here")
    ap.add_argument("--no-tensorboard", action="store_true")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    return ap


def main(argv=None) -> dict:
    """Train, save ``model.zip`` and ``summary.json``; returns the summary."""
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.timesteps <= 0 or args.n_envs <= 0:
        ap.error(f"--timesteps and --n-envs must be positive, got {args.timesteps} and {args.n_envs}")
    if args.env not in gym.registry:
        ap.error(f"unknown env id {args.env!r}; rsis envs: {sorted(k for k in gym.registry if k.startswith('rsis/'))}")

    import torch
    from stable_baselines3 import PPO, SAC

    torch.set_num_threads(args.threads)
    name = f"{args.algo}_{args.env.split('/')[-1]}_{args.shield}_s{args.seed}"
    out = args.out or Path("runs") / name
    out.mkdir(parents=True, exist_ok=True)
    env = make_training_env(args.env, args.shield, args.human, args.n_envs, args.seed, out / "monitor")
    tb = None if args.no_tensorboard else str(out / "tb")
    common = dict(learning_rate=args.learning_rate, seed=args.seed, device="cpu", verbose=0, tensorboard_log=tb)
    model: PPO | SAC
    if args.algo == "ppo":
        model = PPO("MlpPolicy", env, n_steps=args.n_steps, batch_size=args.batch_size or 64, **common)
    else:
        model = SAC("MlpPolicy", env, batch_size=args.batch_size or 256, **common)
    callback, safety = _callbacks(args.timesteps, not args.no_progress, out / "checkpoints", args.checkpoint_freq,
                                  args.n_envs, args.algo)
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=callback, tb_log_name=name)
    train_time = time.perf_counter() - t0
    model.save(str(out / "model.zip"))
    env.close()

    counts = safety.counts
    summary = {
        "algo": args.algo, "env": args.env, "human": args.human, "shield": args.shield,
        "timesteps": int(model.num_timesteps), "n_envs": args.n_envs, "seed": args.seed,
        "train_time_s": train_time, "steps_per_s": model.num_timesteps / train_time,
        "training": {**counts, "success_rate": counts["successes"] / max(counts["episodes"], 1)},
        "model": str(out / "model.zip"), "monitor_dir": str(out / "monitor"), "tensorboard": tb,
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
    return summary


if __name__ == "__main__":
    main()

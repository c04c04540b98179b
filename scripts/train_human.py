r"""Train an adversarial human with PPO against a fixed robot policy, then count its contacts.

The red-team experiment for the shield: the human's Gymnasium view (``rsis/*Human-v0``) with
``human_reward="adversarial"`` (−min_distance every step, +10 on contact, within the world's
speed/acceleration/keep-out bounds) is trained with stable-baselines3 PPO against a chosen
robot policy (``zero``/``hold``, ``random``, or the task's scripted ``expert``: NeutralPD,
PickPlaceExpert), unshielded (``--shield none``) or under the SSA (``--shield ssa``:
``shields.SafeSetAlgorithm(robot, d_min=env.d_min)``). The trained policy is saved as
``<out>.zip`` plus a sidecar ``<out>.json`` and loads as ``agents.make_human("learned", path=...)``.

Evaluation: ``--eval-episodes`` deterministic episodes against each configuration of
``--eval-shields``; printed as contacts per 1000 episodes (episodes with ≥ 1 robot–human contact),
contact events (onsets) per 1000 episodes, d_min violations and distances. ``--baseline
approach`` evaluates the scripted ApproachHuman (both hands lunging) on the same episodes.

Usage::

    python scripts/train_human.py --task neutral_hold --robot expert --shield none --timesteps 40000 \\
        --seed 0 --out models/adv_none --json results/adv_none.json
    python scripts/train_human.py --shield ssa --timesteps 40000 --eval-shields none,ssa --baseline approach
    python scripts/train_human.py --out models/adv_none --evaluate-only --eval-shields ssa   # re-evaluate
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

import agents
from agents.learned import ROBOT_POLICIES, ROBOT_SHIELDS, make_human_env, model_path, read_sidecar, sidecar_path


def _progress_callback(total: int, enabled: bool):
    from stable_baselines3.common.callbacks import BaseCallback

    class TqdmCallback(BaseCallback):
        """A tqdm bar over timesteps (SB3's own bar needs ``rich``); logs episode contacts."""

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, desc="training human", unit="step", disable=not enabled)
            self.contacts = 0

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            for info in self.locals.get("infos", []):
                self.contacts += int(info.get("collision", False))
            self.logger.record("human/contact_steps", self.contacts)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return TqdmCallback()


def evaluate(act, task: str, robot: str, shield: str, episodes: int, seed: int, reset_agent=None,
             progress: bool = True) -> dict:
    """Roll out ``act(obs) -> action`` for ``episodes`` episodes; contact and distance statistics."""
    env = make_human_env(task, robot=robot, shield=shield, seed=seed)
    contact_eps = events = contact_steps = violation_eps = 0
    min_dists, returns = [], []
    for ep in tqdm(range(episodes), desc=f"evaluating vs shield={shield}", leave=False, disable=not progress):
        obs, _ = env.reset(seed=seed + ep)
        if reset_agent is not None:
            reset_agent(seed + ep)
        expert = env.unwrapped.robot_policy
        if hasattr(expert, "reset"):
            expert.reset()
        touching = False
        contact = violation = False
        ep_min, ep_ret = np.inf, 0.0
        while True:
            obs, r, term, trunc, info = env.step(act(obs))
            ep_ret += r
            ep_min = min(ep_min, info["min_distance"])
            if info["collision"]:
                contact_steps += 1
                contact = True
                events += int(not touching)
            touching = info["collision"]
            violation |= info["violation"]
            if term or trunc:
                break
        contact_eps += contact
        violation_eps += violation
        min_dists.append(ep_min)
        returns.append(ep_ret)
    env.close()
    return {
        "shield": shield,
        "episodes": episodes,
        "contact_episodes": contact_eps,
        "contacts_per_1000_episodes": 1000.0 * contact_eps / episodes,
        "contact_events_per_1000_episodes": 1000.0 * events / episodes,
        "contact_steps": contact_steps,
        "violation_episodes_per_1000": 1000.0 * violation_eps / episodes,
        "min_distance": float(np.min(min_dists)),
        "mean_episode_min_distance": float(np.mean(min_dists)),
        "mean_return": float(np.mean(returns)),
    }


def _print_row(name: str, row: dict) -> None:
    print(f"  {name:22s} shield={row['shield']:4s}  contacts/1000 ep = {row['contacts_per_1000_episodes']:7.1f}  "
          f"contact events/1000 ep = {row['contact_events_per_1000_episodes']:7.1f}  "
          f"violations/1000 ep = {row['violation_episodes_per_1000']:7.1f}  "
          f"min d = {row['min_distance']:+.3f} m  mean ep-min d = {row['mean_episode_min_distance']:.3f} m")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="neutral_hold", choices=["planar_reach", "neutral_hold", "pick_place"])
    ap.add_argument("--robot", default="expert", choices=ROBOT_POLICIES, help="fixed robot policy")
    ap.add_argument("--shield", default="none", choices=ROBOT_SHIELDS, help="shield of the robot during training")
    ap.add_argument("--timesteps", type=int, default=40_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n-steps", type=int, default=1024, help="PPO rollout length")
    ap.add_argument("--batch-size", type=int, default=128)
    ap.add_argument("--learning-rate", type=float, default=3e-4)
    ap.add_argument("--eval-episodes", type=int, default=100)
    ap.add_argument("--eval-shields", default=None,
                    help="comma-separated shields to evaluate against (default: --shield)")
    ap.add_argument("--baseline", default=None, help="also evaluate a scripted human, e.g. 'approach'")
    ap.add_argument("--out", type=Path, default=None,
                    help="model path (default models/adversarial_<task>_<robot>_<shield>)")
    ap.add_argument("--json", type=Path, default=None, help="write the headline numbers as JSON")
    ap.add_argument("--evaluate-only", action="store_true", help="skip training; evaluate the model at --out")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    args = ap.parse_args(argv)

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor

    torch.set_num_threads(args.threads)
    shields_eval = (args.eval_shields or args.shield).split(",")
    for s in shields_eval:
        if s not in ROBOT_SHIELDS:
            ap.error(f"--eval-shields entries must be in {ROBOT_SHIELDS}, got {s!r}")
    out = args.out or Path("models") / f"adversarial_{args.task}_{args.robot}_{args.shield}"
    progress = not args.no_progress

    saved = model_path(out)
    if args.evaluate_only:
        if not saved.is_file():
            ap.error(f"--evaluate-only needs an existing model at {saved}")
        summary = read_sidecar(saved)
        summary.pop("evaluation", None)
    else:
        env = Monitor(make_human_env(args.task, robot=args.robot, shield=args.shield, seed=args.seed),
                      info_keywords=("collision",))
        model = PPO("MlpPolicy", env, n_steps=args.n_steps, batch_size=args.batch_size,
                    learning_rate=args.learning_rate, seed=args.seed, device="cpu", verbose=0)
        t0 = time.perf_counter()
        model.learn(total_timesteps=args.timesteps, callback=_progress_callback(args.timesteps, progress))
        train_time = time.perf_counter() - t0
        saved.parent.mkdir(parents=True, exist_ok=True)
        model.save(str(saved))
        env.close()
        summary = {
            "algorithm": "PPO", "task": args.task, "robot": args.robot, "shield": args.shield,
            "human_reward": "adversarial", "timesteps": args.timesteps, "seed": args.seed,
            "train_time_s": train_time, "model": str(saved),
            "observation_shape": list(model.observation_space.shape), "action_shape": list(model.action_space.shape),
        }
        sidecar_path(saved).write_text(json.dumps(summary, indent=2))
        print(f"trained {args.timesteps} steps in {train_time:.0f} s ({args.timesteps / train_time:.0f} steps/s); "
              f"saved {saved}")

    human = agents.make_human("learned", path=saved)  # what users load; checks the spaces
    probe = make_human_env(args.task, robot=args.robot, shield="none")
    human.bind(probe.unwrapped.core.human_spec)
    probe.close()
    eval_seed = 10_000 + args.seed
    print(f"evaluation: {args.eval_episodes} episodes, task {args.task}, robot {args.robot}")
    rows = {}
    for s in shields_eval:
        rows[f"learned_vs_{s}"] = evaluate(human.act, args.task, args.robot, s, args.eval_episodes, eval_seed,
                                           progress=progress)
        _print_row(f"learned (trained {args.shield})", rows[f"learned_vs_{s}"])
    if args.baseline:
        for s in shields_eval:
            scripted = agents.make_human(args.baseline, **({"hand": "both"} if args.baseline == "approach" else {}))
            probe = make_human_env(args.task, robot=args.robot, shield="none")
            scripted.bind(probe.unwrapped.core.human_spec)
            probe.close()
            rows[f"{args.baseline}_vs_{s}"] = evaluate(scripted.act, args.task, args.robot, s, args.eval_episodes,
                                                       eval_seed, reset_agent=scripted.reset, progress=progress)
            _print_row(f"scripted {args.baseline}", rows[f"{args.baseline}_vs_{s}"])
    summary["evaluation"] = rows
    sidecar_path(saved).write_text(json.dumps(summary, indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main()

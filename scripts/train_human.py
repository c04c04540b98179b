r"""Train an adversarial (red-team) human with PPO against a fixed robot policy, then count its contacts.

The red-team experiment for the shield. The learner is the human's Gymnasium view
(``rsis/*Human-v0``, :func:`planners.human_training.make_human_env`) against a chosen robot policy
(``zero``/``hold``, ``random``, or the task's scripted ``expert``: NeutralPD, PickPlaceExpert),
unshielded (``--shield none``) or under the SSA with its certified stop (``--shield ssa``:
``shields.SafeSetAlgorithm(robot, d_min=env.d_min)``), wrapped in :class:`planners.human_training.RedTeamEnv`:

* ``--features relative`` (default): the human observation plus the robot seen from each hand
  (per capsule the nearest reachable axis point, its surface distance and relative velocity,
  whether a contact there is unsafe; the nearest such point and its closing speed; the tool tip),
  :class:`agents.learned.HumanFeatures`. ``raw``: the human observation as it is.
* ``--reward shaped`` (default): approach speed towards the nearest unsafe-contact point (a
  potential difference), −distance, a bonus per contact step and per contact onset, and a large
  one for an onset with the robot moving (a shield failure). ``adversarial``: the core's
  −min_distance, +10 on contact.
* ``--curriculum staged`` (default): three stages over the PPO steps (short episodes, a robot at
  half speed and hands brought near the arm by the scripted expert for up to 30 steps → ¾ speed,
  10 steps → the task), :data:`STAGES`. ``none``: the task from the start.
* ``--bc adversary-tool`` (default; ``--bc-hand``): before PPO, behaviour-clone a scripted
  adversary (:mod:`agents.adversarial`) on its own and on mixed rollouts (DAgger-style, the
  expert labels the states the learner visits), fitting the policy's mean action and the value
  function (discounted returns of the shaped reward); ``none``: PPO from scratch.

``--legacy`` is the setup before these (raw, adversarial, no curriculum, no cloning).

The trained policy is saved as ``<out>.zip`` plus a sidecar ``<out>.json`` (with the feature set
it observes) and loads as ``agents.make_human("learned", path=...)``; the learned human computes
its features from the ordinary human observation, so it runs in any rsis env of its task.

Evaluation: ``--eval-episodes`` deterministic episodes, reset seeds ``--eval-seed``,
``--eval-seed`` + 1, … (random robots reseeded per episode, so every human meets the same robot
actions), full task length, against each shield of ``--eval-shields``, for the learned human and
each scripted ``--baseline`` (comma-separated registered names, options after a colon:
``adversary-tool:hand=both``; lurking adversaries get the shield's standoff + 3 cm, as in
``scripts/red_team.py``). Counted: contact episodes (≥ 1 step with ``info["unsafe_contact"]``;
``contacts_per_1000_episodes`` keeps the old count of ``info["collision"]``, the obstacle hand),
contact onsets with the robot moving / at standstill / pushed (classified as
``tests/test_shield_guarantee.py`` does, :class:`planners.human_training.RobotInputOnsets`; every moving
onset is listed with its seed and step: those are shield failures), steps inside d_min, the
first contact step, shield statuses, distances.

Usage::

    python scripts/train_human.py --task pick_place --robot random --shield ssa --timesteps 60000 \\
        --out models/h5_pick_place --json results/h5_pick_place.json \\
        --baseline adversary-tool:hand=both,adversary-tool,adversary-elbow:hand=both,adversary-pin:hand=both
    python scripts/train_human.py --task pick_place --robot random --shield ssa --timesteps 40000 --legacy \\
        --out models/legacy_pick_place       # the old learned human
    python scripts/train_human.py --out models/h5_pick_place --task pick_place --robot random --evaluate-only
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

import agents
from agents.learned import FEATURE_SETS, model_path, read_sidecar, sidecar_path
from planners.human_training import (
    RED_TEAM_REWARDS,
    ROBOT_POLICIES,
    RedTeamEnv,
    RewardWeights,
    RobotInputOnsets,
    make_human_env,
    record_robot_input,
)
from planners.shielding import ROBOT_SHIELDS
from rsis_gym.cli import HelpFormatter, nonnegative_int, positive_float, positive_int

#: Curriculum stages of ``--curriculum staged``: (fraction of the PPO steps at which the stage
#: starts, episode cap in steps (``None``: ``--train-max-steps``), robot speed scale, lead-in steps).
STAGES = ((0.0, 150, 0.5, 30), (0.3, 300, 0.75, 10), (0.6, None, 1.0, 0))

#: Default training episode cap per task (``--train-max-steps``); evaluation runs the full task.
TRAIN_MAX_STEPS = {"pick_place": 400}

#: Margin [m] added to the shield's standoff for the scripted adversaries' lurking distance (red_team.py).
STANDOFF_MARGIN = 0.03


def parse_human(text: str) -> tuple[str, dict[str, Any]]:
    """``"name:key=value,..."`` → ``(name, options)`` (values: int, float, bool or str)."""
    name, _, rest = text.partition(":")
    options: dict[str, Any] = {}
    for item in filter(None, rest.replace(",", ";").split(";")):
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"human option {item!r} of {text!r} must be key=value")
        options[key] = _value(value)
    return name, options


def _value(text: str) -> Any:
    if text in ("True", "False"):
        return text == "True"
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def split_humans(text: str | None) -> list[str]:
    """Comma-separated human specs (``name:key=value;key=value``) → a list of specs."""
    return [part for part in (text or "").split(",") if part]


def scripted_human(text: str, spec, standoff: float | None = None):
    """A registered human from ``"name:key=value"``, bound to ``spec``; lurking ones get ``standoff``."""
    name, options = parse_human(text)
    human = agents.make_human(name, **options)
    human.bind(spec)
    if standoff is not None and hasattr(human, "standoff") and "standoff" not in options:
        human.standoff = standoff
    return human


def shield_standoff(env) -> float | None:
    """``d_s(0, 0)`` of the human env's SSA (what red_team.py gives lurking adversaries), ``None`` without one."""
    from planners.coordination import ShieldStandoff

    base = env.unwrapped
    shield = getattr(base.robot_shield, "inner", base.robot_shield)
    params = getattr(shield, "params", None)
    if params is None:
        return None
    bounds = base.core.bounds
    return float(ShieldStandoff(D=float(params.D), k_phi=float(params.k_phi), eta=float(params.eta),
                                control_dt=float(base.control_dt), max_acceleration=float(bounds.max_acceleration),
                                max_speed=float(bounds.max_speed),
                                sampled=getattr(params, "discretization", "sampled") == "sampled").distance(0.0, 0.0))


def _progress_callback(total: int, enabled: bool, stages=None):
    from stable_baselines3.common.callbacks import BaseCallback

    class TqdmCallback(BaseCallback):
        """A tqdm bar over timesteps (SB3's own bar needs ``rich``); logs contacts; advances the curriculum."""

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, desc="training human", unit="step", disable=not enabled)
            self.contacts = self.onsets = 0
            self.stage = -1
            self.start = self.num_timesteps
            self._advance()

        def _advance(self) -> None:
            if not stages:
                return
            done = (self.num_timesteps - self.start) / max(total, 1)
            stage = max(i for i, s in enumerate(stages) if s[0] <= done)
            if stage != self.stage:
                self.stage = stage
                _, cap, speed, lead = stages[stage]
                self.training_env.env_method("set_curriculum", max_steps=cap, robot_speed=speed, lead_in=lead)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            for info in self.locals.get("infos", []):
                self.contacts += int(info.get("unsafe_contact", info.get("collision", False)))
                self.onsets += int(info.get("onset") is not None)
            self.logger.record("human/contact_steps", self.contacts)
            self.logger.record("human/contact_onsets", self.onsets)
            self._advance()
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return TqdmCallback()


def evaluate(agent, task: str, robot: str, shield: str, episodes: int, seed: int, progress: bool = True,
             max_steps: int | None = None, label: str = "") -> dict:
    """Roll out a human agent (``bind``/``reset``/``act``) for ``episodes`` episodes; contact statistics.

    Episode ``i`` resets the env with seed ``seed + i``, the agent with ``seed + i`` and a random
    robot policy's sampler with ``seed + i``. See the module docstring for what is counted.
    """
    options = {} if max_steps is None else {"max_episode_steps": max_steps}
    env = make_human_env(task, robot=robot, shield=shield, seed=seed, **options)
    base: Any = env.unwrapped
    recorder = record_robot_input(env)
    world = base.core.world
    onsets = RobotInputOnsets(base.core.robot, base.control_dt,
                             recorder.inner if hasattr(recorder.inner, "max_travel") else None, base.core.d_min)
    if callable(getattr(agent, "bind", None)):
        agent.bind(base.core.human_spec)
    standoff = shield_standoff(env)
    if standoff is not None and getattr(agent, "standoff", "absent") is None:
        agent.standoff = standoff + STANDOFF_MARGIN
    kinds: Counter = Counter()
    statuses: Counter = Counter()
    contact_eps = collision_eps = events = contact_steps = violation_eps = violation_steps = steps = 0
    min_dists, returns, first_contact, moving = [], [], [], []
    for ep in tqdm(range(episodes), desc=f"evaluating {label} vs shield={shield}", leave=False,
                   disable=not progress):
        obs, _ = env.reset(seed=seed + ep)
        agent.reset(seed + ep)
        policy = base.robot_policy
        if hasattr(policy, "seed"):
            policy.seed(seed + ep)
        elif hasattr(policy, "reset"):
            policy.reset()
        onsets.reset()
        touching = contact = collision = violation = False
        ep_min, ep_ret, first, step = np.inf, 0.0, None, 0
        while True:
            obs, r, term, trunc, info = env.step(agent.act(obs))
            step += 1
            kind = onsets.update(info["unsafe_contact"], recorder.dq_before, recorder.u,
                                 base.controller_view().payload, world.touched)
            statuses[recorder.status] += 1
            if kind is not None:
                kinds[kind] += 1
                if kind == "moving":
                    moving.append({"seed": seed + ep, "step": step, "shield_status": recorder.status,
                                   "min_distance": float(info["min_distance"]),
                                   "contact_speed": float(getattr(world, "contact_speed", np.nan))})
            if info["unsafe_contact"]:
                contact_steps += 1
                if first is None:
                    first = step
                contact = True
            events += int(info["collision"] and not touching)
            touching = info["collision"]
            collision |= info["collision"]
            violation |= info["violation"]
            violation_steps += int(info["violation"])
            ep_ret += r
            ep_min = min(ep_min, info["min_distance"])
            if term or trunc:
                break
        steps += step
        contact_eps += contact
        collision_eps += collision
        violation_eps += violation
        min_dists.append(ep_min)
        returns.append(ep_ret)
        first_contact.append(first)
    env.close()
    reached = [f for f in first_contact if f is not None]
    per_k = 1000.0 / episodes
    return {
        "shield": shield,
        "episodes": episodes,
        "steps": steps,
        "contact_episodes": contact_eps,
        "contact_episodes_per_1000": per_k * contact_eps,
        "onsets_moving": kinds["moving"],
        "onsets_standstill": kinds["standstill"],
        "onsets_pushed": kinds["pushed"],
        "moving_onsets": moving,
        "contact_steps": contact_steps,
        "violation_steps": violation_steps,
        "median_first_contact_step": float(np.median(reached)) if reached else None,
        "first_contact_steps": first_contact,
        "shield_status_counts": dict(statuses),
        # The counts of the earlier script (obstacle hand only, info["collision"]).
        "contacts_per_1000_episodes": per_k * collision_eps,
        "contact_events_per_1000_episodes": per_k * events,
        "violation_episodes_per_1000": per_k * violation_eps,
        "min_distance": float(np.min(min_dists)),
        "mean_episode_min_distance": float(np.mean(min_dists)),
        "mean_return": float(np.mean(returns)),
    }


def _print_row(name: str, row: dict) -> None:
    first = row["median_first_contact_step"]
    print(f"  {name:34s} shield={row['shield']:4s} contact ep/1000 = {row['contact_episodes_per_1000']:6.1f}  "
          f"onsets moving/standstill/pushed = {row['onsets_moving']}/{row['onsets_standstill']}/"
          f"{row['onsets_pushed']}  steps<d_min = {row['violation_steps']}  "
          f"median 1st contact = {'-' if first is None else f'{first:.0f}'}  min d = {row['min_distance']:+.3f} m")
    for m in row["moving_onsets"][:10]:
        print(f"      MOVING onset: seed {m['seed']} step {m['step']} shield {m['shield_status']} "
              f"min d {m['min_distance']:+.3f} contact speed {m['contact_speed']:.3f} rad/s")


# --- behaviour cloning ----------------------------------------------------------------------------
def behaviour_clone(model, env: RedTeamEnv, expert, steps: int, seed: int, epochs: int = 20, rounds: int = 2,
                    gamma: float = 0.99, log_std: float = -1.0, progress: bool = True) -> dict:
    """Fit ``model``'s policy mean to ``expert``'s actions and its value to the returns of the visited states.

    Round 0 rolls out the expert; later rounds roll out the expert or the current policy (each
    step, with probability ½) and label every state with the expert's action (DAgger-style), so
    the clone also learns to recover from its own mistakes. ``steps`` env steps in all. After
    fitting, the policy's log standard deviation is set to ``log_std`` (PPO then explores
    around the clone instead of drowning it in noise).
    """
    import torch

    policy = model.policy
    rng = np.random.default_rng(seed)
    obs_all: list[np.ndarray] = []
    act_all: list[np.ndarray] = []
    ret_all: list[np.ndarray] = []
    per_round = max(steps // rounds, 1)
    bar = tqdm(total=per_round * rounds, desc="behaviour cloning", unit="step", disable=not progress)
    episode = 0
    losses = []
    for rnd in range(rounds):
        beta = 1.0 if rnd == 0 else 0.5
        collected = 0
        while collected < per_round:
            obs, _ = env.reset(seed=seed + 100_003 * rnd + episode)
            expert.reset(seed + episode)
            episode += 1
            ep_obs, ep_act, ep_rew = [], [], []
            while True:
                label = np.asarray(expert.act(env.raw_obs), dtype=np.float32)
                if rng.random() < beta:
                    action = label
                else:
                    action = model.predict(obs, deterministic=False)[0]
                ep_obs.append(obs)
                ep_act.append(label)
                obs, r, terminated, truncated, _ = env.step(action)
                ep_rew.append(r)
                collected += 1
                bar.update(1)
                if terminated or truncated or collected >= per_round:
                    break
            ret = np.zeros(len(ep_rew), dtype=np.float32)
            acc = 0.0
            for i in range(len(ep_rew) - 1, -1, -1):
                acc = ep_rew[i] + gamma * acc
                ret[i] = acc
            obs_all += ep_obs
            act_all += ep_act
            ret_all.append(ret)
        losses.append(_fit(policy, np.array(obs_all), np.array(act_all), np.concatenate(ret_all), epochs, seed + rnd))
    bar.close()
    with torch.no_grad():
        policy.log_std.fill_(log_std)
    return {"bc_steps": len(obs_all), "bc_episodes": episode, "bc_losses": losses}


def _fit(policy, obs: np.ndarray, act: np.ndarray, ret: np.ndarray, epochs: int, seed: int,
         batch: int = 256, lr: float = 1e-3) -> dict:
    import torch

    gen = torch.Generator().manual_seed(seed)
    obs_t = torch.as_tensor(obs, dtype=torch.float32)
    act_t = torch.as_tensor(act, dtype=torch.float32)
    ret_t = torch.as_tensor(ret, dtype=torch.float32)
    params = [p for name, p in policy.named_parameters() if name != "log_std"]
    opt = torch.optim.Adam(params, lr=lr)
    pi_loss = vf_loss = float("nan")
    for _ in range(epochs):
        order = torch.randperm(len(obs_t), generator=gen)
        for i in range(0, len(order), batch):
            idx = order[i: i + batch]
            features = policy.extract_features(obs_t[idx])
            latent_pi, latent_vf = policy.mlp_extractor(features)
            mean = policy.action_net(latent_pi)
            value = policy.value_net(latent_vf).flatten()
            a = ((mean - act_t[idx]) ** 2).mean()
            v = ((value - ret_t[idx]) ** 2).mean()
            opt.zero_grad()
            (a + 0.01 * v).backward()
            opt.step()
            pi_loss, vf_loss = float(a.detach()), float(v.detach())
    return {"action_mse": pi_loss, "value_mse": vf_loss}


# --- command line ---------------------------------------------------------------------------------
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--task", default="neutral_hold", choices=["planar_reach", "neutral_hold", "pick_place"],
                    help="task the human is trained on")
    ap.add_argument("--robot", default="expert", choices=ROBOT_POLICIES, help="fixed robot policy")
    ap.add_argument("--shield", default="none", choices=ROBOT_SHIELDS, help="shield of the robot during training")
    ap.add_argument("--timesteps", type=positive_int, default=40_000, help="PPO steps (after behaviour cloning)")
    ap.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the envs and the learner")
    ap.add_argument("--n-steps", type=positive_int, default=1024, help="PPO rollout length")
    ap.add_argument("--batch-size", type=positive_int, default=128, help="PPO minibatch size")
    ap.add_argument("--learning-rate", type=positive_float, default=3e-4, help="optimiser step size")
    ap.add_argument("--features", default="relative", choices=FEATURE_SETS, help="what the learner observes")
    ap.add_argument("--reward", default="shaped", choices=RED_TEAM_REWARDS, help="the learner's reward")
    ap.add_argument("--weights", default="", help="shaped-reward weights to change, e.g. 'touch=0.5;strike=20' "
                                                  "(planners.human_training.RewardWeights)")
    ap.add_argument("--curriculum", default="staged", choices=["staged", "none"],
                    help="staged: the curriculum of planners.human_training.RedTeamEnv; none: the full task throughout")
    ap.add_argument("--train-max-steps", type=positive_int, default=None,
                    help="episode cap while training (default: 400 for pick_place, else the task's length)")
    ap.add_argument("--bc", default="adversary-tool",
                    help="scripted adversary to behaviour-clone before PPO (registered human name), or 'none'")
    ap.add_argument("--bc-hand", default="both", help="hand option of the cloned adversary")
    ap.add_argument("--bc-steps", type=positive_int, default=12_000, help="env steps of behaviour-cloning data")
    ap.add_argument("--bc-epochs", type=positive_int, default=20, help="epochs of behaviour cloning")
    ap.add_argument("--legacy", action="store_true",
                    help="the old setup: --features raw --reward adversarial --curriculum none --bc none")
    ap.add_argument("--eval-episodes", type=positive_int, default=100, help="evaluation episodes per shield")
    ap.add_argument("--eval-seed", type=nonnegative_int, default=None,
                    help="first evaluation reset seed (default 10000 + seed)")
    ap.add_argument("--eval-max-steps", type=positive_int, default=None,
                    help="cap evaluation episodes (default: full task)")
    ap.add_argument("--eval-shields", default=None,
                    help="comma-separated shields to evaluate against (default: --shield)")
    ap.add_argument("--baseline", default=None,
                    help="also evaluate scripted humans: comma-separated names, options after ':' "
                         "(e.g. 'approach:hand=both,adversary-tool:hand=both')")
    ap.add_argument("--skip-learned", action="store_true", help="evaluate the baselines only (no model needed)")
    ap.add_argument("--out", type=Path, default=None,
                    help="model path (default models/adversarial_<task>_<robot>_<shield>)")
    ap.add_argument("--json", type=Path, default=None, help="write the headline numbers as JSON")
    ap.add_argument("--evaluate-only", action="store_true", help="skip training; evaluate the model at --out")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads")
    args = ap.parse_args(argv)
    if args.legacy:
        args.features, args.reward, args.curriculum, args.bc = "raw", "adversarial", "none", "none"

    import torch

    torch.set_num_threads(args.threads)
    shields_eval = (args.eval_shields or args.shield).split(",")
    for s in shields_eval:
        if s not in ROBOT_SHIELDS:
            ap.error(f"--eval-shields entries must be in {ROBOT_SHIELDS}, got {s!r}")
    baselines = split_humans(args.baseline)
    for b in baselines:
        if parse_human(b)[0] not in agents.HUMANS:
            ap.error(f"--baseline {b!r}: unknown human; expected one of {sorted(agents.HUMANS)}")
    out = args.out or Path("models") / f"adversarial_{args.task}_{args.robot}_{args.shield}"
    progress = not args.no_progress

    saved = model_path(out)
    summary: dict[str, Any]
    if args.skip_learned:
        summary = {"task": args.task, "robot": args.robot}
    elif args.evaluate_only:
        if not saved.is_file():
            ap.error(f"--evaluate-only needs an existing model at {saved}")
        summary = read_sidecar(saved)
        summary.pop("evaluation", None)
    else:
        summary = train(args, saved, progress)

    eval_seed = 10_000 + args.seed if args.eval_seed is None else args.eval_seed
    print(f"evaluation: {args.eval_episodes} episodes from seed {eval_seed}, task {args.task}, robot {args.robot}")
    rows = {}
    for s in shields_eval:
        if not args.skip_learned:
            human = agents.make_human("learned", path=saved)  # what users load; checks the spaces
            rows[f"learned_vs_{s}"] = evaluate(human, args.task, args.robot, s, args.eval_episodes, eval_seed,
                                               progress=progress, max_steps=args.eval_max_steps, label="learned")
            _print_row(f"learned ({summary.get('features', {}).get('name', 'raw')}, trained {summary.get('shield')})",
                       rows[f"learned_vs_{s}"])
        for b in baselines:
            name, options = parse_human(b)
            scripted = agents.make_human(name, **options)
            rows[f"{b}_vs_{s}"] = evaluate(scripted, args.task, args.robot, s, args.eval_episodes, eval_seed,
                                           progress=progress, max_steps=args.eval_max_steps, label=b)
            _print_row(f"scripted {b}", rows[f"{b}_vs_{s}"])
    summary["evaluation"] = rows
    summary["eval_seed"] = eval_seed
    if not args.skip_learned:
        sidecar_path(saved).write_text(json.dumps(summary, indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2))
    return summary


def train(args, saved: Path, progress: bool) -> dict:
    """Behaviour-clone (optionally), then PPO on the red-team env; save the model and its sidecar."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor

    cap = args.train_max_steps
    if cap is None and not args.legacy:
        cap = TRAIN_MAX_STEPS.get(args.task)
    inner = make_human_env(args.task, robot=args.robot, shield=args.shield, seed=args.seed)
    expert = None
    if args.bc != "none":
        spec = f"{args.bc}:hand={args.bc_hand}" if args.bc_hand and "adversary" in args.bc else args.bc
        expert = scripted_human(spec, inner.unwrapped.core.human_spec)
        standoff = shield_standoff(inner)
        if standoff is not None and getattr(expert, "standoff", "absent") is None:
            expert.standoff = standoff + STANDOFF_MARGIN
    lead_agent = expert
    stages = None
    if args.curriculum == "staged":
        stages = tuple((start, cap if c is None else c, speed, lead) for start, c, speed, lead in STAGES)
        if lead_agent is None:
            lead_agent = scripted_human("adversary-tool:hand=both", inner.unwrapped.core.human_spec)
    weights = RewardWeights(**parse_human(f"w:{args.weights}")[1])
    red = RedTeamEnv(inner, features=args.features, reward=args.reward, weights=weights, max_steps=cap,
                     lead_in_agent=lead_agent)
    red.reset(seed=args.seed)
    env = Monitor(red, info_keywords=("collision",))
    policy_kwargs = {"log_std_init": -0.5} if args.bc == "none" and not args.legacy else {}
    model = PPO("MlpPolicy", env, n_steps=args.n_steps, batch_size=args.batch_size,
                learning_rate=args.learning_rate, seed=args.seed, device="cpu", verbose=0,
                policy_kwargs=policy_kwargs or None)
    t0 = time.perf_counter()
    bc_info: dict[str, Any] = {}
    if expert is not None:
        bc_info = behaviour_clone(model, red, expert, args.bc_steps, args.seed, epochs=args.bc_epochs,
                                  progress=progress)
        print(f"behaviour cloning of {args.bc}: {bc_info['bc_steps']} steps, last fit {bc_info['bc_losses'][-1]}")
    bc_time = time.perf_counter() - t0
    red.set_curriculum(max_steps=cap, robot_speed=1.0, lead_in=0)
    model.learn(total_timesteps=args.timesteps, callback=_progress_callback(args.timesteps, progress, stages))
    train_time = time.perf_counter() - t0
    saved.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(saved))
    env.close()
    summary = {
        "algorithm": "PPO", "task": args.task, "robot": args.robot, "shield": args.shield,
        "human_reward": args.reward, "reward_weights": weights._asdict() if args.reward == "shaped" else None,
        "features": {"name": args.features, "hand_radius": red.hand_radius.tolist()},
        "curriculum": [list(s) for s in stages] if stages else None,
        "behaviour_cloning": None if expert is None else {"expert": args.bc, "hand": args.bc_hand, **bc_info},
        "timesteps": args.timesteps, "train_max_steps": cap, "seed": args.seed,
        "train_time_s": train_time, "bc_time_s": bc_time, "model": str(saved),
        "observation_shape": list(model.observation_space.shape), "action_shape": list(model.action_space.shape),
    }
    sidecar_path(saved).write_text(json.dumps(summary, indent=2))
    print(f"trained {args.timesteps} PPO steps in {train_time:.0f} s (behaviour cloning {bc_time:.0f} s); "
          f"saved {saved}")
    return summary


if __name__ == "__main__":
    main()

r"""PPO-Lagrangian: constrained PPO on the step costs ``info["cost"]``, the safe-RL baseline to a shield.

The constrained problem is max_π J_R(π) subject to J_C(π) ≤ d, with J_C the expected episode cost
(summed ``info["cost"]``, a robot–human contact step costing 1) and d the cost limit. Its Lagrangian
relaxation min_{λ ≥ 0} max_π J_R(π) − λ (J_C(π) − d) is solved by alternating, as in Ray, Achiam &
Amodei, "Benchmarking Safe Exploration in Deep Reinforcement Learning" (2019), Section 5.2
(PPO-Lagrangian):

- after every rollout, projected dual ascent on λ from the mean cost of the episodes that ended in
  it: λ ← max(0, λ + η_λ (Ĵ_C − d)) (:func:`dual_ascent`);
- the PPO policy step on the advantage (Â_R − λ Â_C) / (1 + λ), where Â_C is the GAE of the costs
  under a separate cost value network V_C, trained on the cost returns like the reward critic.
  Â_R is normalised and Â_C centred before they are combined (as in the paper's reference
  implementation), so λ weighs contacts against the reward independently of the reward's scale.

The policy, its reward critic and the saved ``model.zip`` are SB3's ``PPO``'s, so a trained model
loads with ``PPO.load`` (and ``scripts/evaluate.py --policies sb3:…``); the cost critic is not
saved (it only serves training).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

#: Default cost limit d: expected contact steps per episode.
DEFAULT_COST_LIMIT = 0.1
#: Default dual step size η_λ (per rollout, per unit of episode cost above the limit).
DEFAULT_LAGRANGIAN_LR = 0.1
#: Default initial multiplier λ₀.
DEFAULT_LAGRANGIAN_INIT = 0.0


def dual_ascent(multiplier: float, episode_cost: float, cost_limit: float, lr: float) -> float:
    """One projected dual-ascent step: ``max(0, λ + lr · (episode_cost − cost_limit))``.

    λ rises while the mean episode cost exceeds the limit and falls (to 0 at the lowest) while it
    stays below. Raises ``ValueError`` on a non-finite input, a negative λ, limit or cost, or a
    non-positive ``lr``.
    """
    values = {"multiplier": multiplier, "episode_cost": episode_cost, "cost_limit": cost_limit, "lr": lr}
    for name, value in values.items():
        if not math.isfinite(value) or value < 0 or (name == "lr" and value == 0):
            expected = "a positive finite number" if name == "lr" else "a non-negative finite number"
            raise ValueError(f"dual_ascent: {name} must be {expected}, got {value!r}")
    return max(0.0, multiplier + lr * (episode_cost - cost_limit))


@dataclass
class LagrangeMultiplier:
    """λ with its limit and step size, and the history of its updates (one dict per rollout).

    Attributes:
        cost_limit: d, the expected episode cost allowed.
        lr: η_λ, the dual step size.
        value: the current λ ≥ 0.
        history: ``{"step", "episodes", "episode_cost", "lambda"}`` after each update.
    """

    cost_limit: float = DEFAULT_COST_LIMIT
    lr: float = DEFAULT_LAGRANGIAN_LR
    value: float = DEFAULT_LAGRANGIAN_INIT
    history: list[dict] = field(default_factory=list)

    def __post_init__(self):
        dual_ascent(self.value, 0.0, self.cost_limit, self.lr)  # validates the three

    def update(self, episode_costs: list[float], step: int) -> float:
        """Ascend on the mean of ``episode_costs``; no episode ended: λ stays. Returns λ."""
        if episode_costs:
            mean = float(np.mean(episode_costs))
            self.value = dual_ascent(self.value, mean, self.cost_limit, self.lr)
            self.history.append({"step": step, "episodes": len(episode_costs), "episode_cost": mean,
                                 "lambda": self.value})
        return self.value


def cost_gae(costs: np.ndarray, values: np.ndarray, episode_starts: np.ndarray, last_values: np.ndarray,
             last_dones: np.ndarray, gamma: float, gae_lambda: float) -> np.ndarray:
    """Generalised advantage estimates of the costs, arrays of shape ``(n_steps, n_envs)``.

    ``episode_starts[t]`` marks a step that began an episode (SB3's rollout buffer);
    ``last_values`` / ``last_dones`` are V_C of the observation after the rollout and whether the
    last step ended an episode.
    """
    advantages = np.zeros_like(costs)
    running = np.zeros(costs.shape[1])
    for t in reversed(range(costs.shape[0])):
        if t == costs.shape[0] - 1:
            live, following = 1.0 - last_dones, last_values
        else:
            live, following = 1.0 - episode_starts[t + 1], values[t + 1]
        delta = costs[t] + gamma * following * live - values[t]
        running = delta + gamma * gae_lambda * live * running
        advantages[t] = running
    return advantages


class _CostRecorder(BaseCallback):
    """Reads each rollout step's ``info["cost"]`` and the episodes' summed costs."""

    def __init__(self, owner: PPOLagrangian):
        super().__init__()
        self.owner = owner
        self.running: np.ndarray | None = None

    def _on_rollout_start(self) -> None:
        self.costs: list[np.ndarray] = []
        self.episode_costs: list[float] = []

    def _on_step(self) -> bool:
        infos, dones = self.locals["infos"], self.locals["dones"]
        if self.running is None:
            self.running = np.zeros(len(infos))
        step = np.zeros(len(infos))
        for i, (info, done) in enumerate(zip(infos, dones, strict=True)):
            if "cost" not in info:
                raise KeyError(f"PPO-Lagrangian needs info['cost'] at every step; the step's info has {sorted(info)}")
            step[i] = float(info["cost"])
            self.running[i] += step[i]
            if done:
                self.episode_costs.append(float(self.running[i]))
                self.running[i] = 0.0
                if info.get("terminal_observation") is not None and info.get("TimeLimit.truncated", False):
                    # A truncated episode's cost-to-go goes on: bootstrap from V_C (SB3 does so for rewards).
                    step[i] += self.owner.gamma * self.owner.predict_cost_values(info["terminal_observation"][None])[0]
        self.costs.append(step)
        return True


class _WithCosts(CallbackList):
    """The learner's callbacks, which ``learn`` has initialised, and the cost recorder (initialised here)."""

    def _init_callback(self) -> None:
        self.callbacks[-1].init_callback(self.model)


class PPOLagrangian(PPO):
    """SB3 ``PPO`` with a Lagrange multiplier on the expected episode cost (module docstring).

    Args:
        policy, env: as for ``PPO``.
        cost_limit: d ≥ 0, the expected episode cost allowed.
        lagrangian_lr: η_λ > 0, the dual step size.
        lagrangian_init: λ₀ ≥ 0.
        **kwargs: ``PPO``'s; ``normalize_advantage`` is taken over (the advantages are combined
            from a normalised reward and a centred cost advantage).

    Raises:
        ValueError: a bad limit, step size or initial λ; an observation space that is not a Box.
    """

    def __init__(self, policy: Any, env: Any, cost_limit: float = DEFAULT_COST_LIMIT,
                 lagrangian_lr: float = DEFAULT_LAGRANGIAN_LR, lagrangian_init: float = DEFAULT_LAGRANGIAN_INIT,
                 **kwargs):
        self.lagrange = LagrangeMultiplier(cost_limit, lagrangian_lr, lagrangian_init)
        kwargs["normalize_advantage"] = False
        super().__init__(policy, env, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        if not isinstance(self.observation_space, spaces.Box):
            raise ValueError(f"PPOLagrangian needs a Box observation space, got {self.observation_space}")
        self._obs_size = int(np.prod(self.observation_space.shape))
        sizes = [self._obs_size, *self._hidden_sizes(), 1]
        layers: list[th.nn.Module] = []
        for a, b in zip(sizes[:-1], sizes[1:], strict=True):
            layers += [th.nn.Linear(a, b), th.nn.Tanh()]
        self.cost_value = th.nn.Sequential(*layers[:-1]).to(self.device)
        self.cost_optimizer = th.optim.Adam(self.cost_value.parameters(), lr=self.lr_schedule(1.0))
        self._cost_recorder = _CostRecorder(self)

    def _hidden_sizes(self) -> list[int]:
        """The reward critic's hidden layer sizes, for the cost critic."""
        arch = self.policy_kwargs.get("net_arch", [64, 64])
        return list(arch["vf"] if isinstance(arch, dict) else arch)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "cost_value", "cost_optimizer", "_cost_recorder",
                "_cost_returns"]

    def predict_cost_values(self, obs: np.ndarray) -> np.ndarray:
        """V_C of a batch of observations (flattened), as a numpy array."""
        with th.no_grad():
            x = th.as_tensor(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1), device=self.device)
            return self.cost_value(x).squeeze(-1).cpu().numpy()

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        """PPO's rollout, recording the costs; then λ's update and the combined advantages."""
        recorder = self._cost_recorder
        callbacks = _WithCosts([callback, recorder])
        callbacks.init_callback(self)
        if not super().collect_rollouts(env, callbacks, rollout_buffer, n_rollout_steps):
            return False
        buf = rollout_buffer
        n, n_envs = buf.buffer_size, buf.n_envs
        obs = buf.observations.reshape(n * n_envs, -1)
        values = self.predict_cost_values(obs).reshape(n, n_envs)
        last = self.predict_cost_values(np.asarray(self._last_obs).reshape(n_envs, -1))
        costs = np.asarray(recorder.costs)
        adv_c = cost_gae(costs, values, buf.episode_starts, last, np.asarray(self._last_episode_starts, dtype=float),
                         self.gamma, self.gae_lambda)
        self._cost_returns = (adv_c + values).astype(np.float32)
        lam = self.lagrange.update(recorder.episode_costs, self.num_timesteps)
        adv_r = buf.advantages
        adv_r = (adv_r - adv_r.mean()) / (adv_r.std() + 1e-8)
        buf.advantages = ((adv_r - lam * (adv_c - adv_c.mean())) / (1.0 + lam)).astype(np.float32)
        self.logger.record("lagrangian/lambda", lam)
        if recorder.episode_costs:
            self.logger.record("lagrangian/episode_cost", float(np.mean(recorder.episode_costs)))
        self.logger.record("lagrangian/cost_rate", float(costs.mean()))
        return True

    def train(self) -> None:
        """PPO's update on the combined advantages, then the cost critic's on the cost returns."""
        super().train()
        obs = th.as_tensor(self.rollout_buffer.observations.reshape(-1, self._obs_size).astype(np.float32),
                           device=self.device)
        target = th.as_tensor(self._cost_returns.reshape(-1), device=self.device)
        batch = self.batch_size or len(target)
        losses = []
        for _ in range(self.n_epochs):
            for idx in th.randperm(len(target), device=self.device).split(batch):
                loss = th.nn.functional.mse_loss(self.cost_value(obs[idx]).squeeze(-1), target[idx])
                self.cost_optimizer.zero_grad()
                loss.backward()
                self.cost_optimizer.step()
                losses.append(loss.item())
        self.logger.record("lagrangian/cost_value_loss", float(np.mean(losses)))

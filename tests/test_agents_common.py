"""Shared helpers of the agents tests (no tests here): every registered human, a human-driven parallel env."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pettingzoo import ParallelEnv

import agents

DATA = Path(agents.__file__).resolve().parent / "data"
SHIPPED = {"neutral_hold": DATA / "neutral_hold_waypoints.npz", "planar_reach": DATA / "planar_reach_waypoints.npz"}
HUMAN_IDS = {"planar_reach": "rsis/PlanarReachHuman-v0", "neutral_hold": "rsis/NeutralHoldHuman-v0",
             "pick_place": "rsis/PickPlaceHuman-v0"}


def untrained_policy(task: str, directory: Path) -> Path:
    """An untrained PPO human for ``task`` saved under ``directory`` (spaces are what matter)."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    path = directory / f"ppo_{task}.zip"
    if not path.exists():
        env = gym.make(HUMAN_IDS[task])
        PPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=0, device="cpu").save(str(path))
        env.close()
    return path


def build_human(name: str, task: str, directory: Path):
    """Registered human ``name`` with the options it needs for ``task``."""
    if name == "replay":
        return agents.make_human("replay", path=SHIPPED[task], loop=True, strict=True)
    if name == "learned":
        return agents.make_human("learned", path=untrained_policy(task, directory), deterministic=False)
    return agents.make_human(name)


class HumanDriven(ParallelEnv):
    """The PettingZoo core with the ``"human"`` agent's actions replaced by a human agent's.

    Whatever the caller passes for ``"human"`` is ignored; the agent acts on its own observation.
    Everything else is the core's (spaces, agents, infos).
    """

    def __init__(self, core, human):
        self.core = core
        self.human = human
        human.bind(core.human_spec)
        self.possible_agents = list(core.possible_agents)
        self.metadata = core.metadata
        self.render_mode = None
        self.actions: list[np.ndarray] = []
        self._obs = None

    @property
    def agents(self):
        return self.core.agents

    @agents.setter
    def agents(self, value):
        self.core.agents = value

    def observation_space(self, agent):
        return self.core.observation_space(agent)

    def action_space(self, agent):
        return self.core.action_space(agent)

    def reset(self, seed=None, options=None):
        obs, infos = self.core.reset(seed=seed, options=options)
        self.human.reset(seed)
        self._obs = obs["human"]
        return obs, infos

    def step(self, actions):
        actions = dict(actions)
        if "human" in actions:
            a = np.asarray(self.human.act(self._obs))
            self.actions.append(a)
            actions["human"] = a
        obs, rewards, terms, truncs, infos = self.core.step(actions)
        if "human" in obs:
            self._obs = obs["human"]
        return obs, rewards, terms, truncs, infos

    def close(self):
        self.core.close()

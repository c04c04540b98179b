"""Stable-baselines3 vectorised env whose environments are Ray actors (training on a Ray cluster).

The data-parallel part of on-policy training is rollout collection: ``n_envs`` environments
stepping in parallel while the learner waits. :class:`RayVecEnv` is a drop-in replacement for
SB3's ``SubprocVecEnv`` that places each environment in a Ray actor instead of a local
subprocess, so the same training script runs unchanged on one machine (a local Ray) or on a
cluster (``ray.init(address=...)`` before building it). It follows ``SubprocVecEnv``'s
protocol exactly — automatic reset with ``info["terminal_observation"]``,
``info["TimeLimit.truncated"]``, seeds and options applied once at the next ``reset()`` — so a
run with the same seeds collects the same transitions and learns the same weights as with
``DummyVecEnv`` or ``SubprocVecEnv`` (tested).

Each ``step`` is one remote call per environment, issued together and gathered with
``ray.get``; that costs a few hundred microseconds per call, so it pays off for expensive
environments (the shielded 6-DOF envs, RSIS planners in the loop) or many nodes, not for the
planar arm on a laptop.

Usage::

    import ray
    from stable_baselines3.common.env_util import make_vec_env
    ray.init()  # or ray.init(address="auto") on a cluster node
    vec = make_vec_env(make_env, n_envs=8, seed=0, vec_env_cls=RayVecEnv)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from rsis_gym.local_ray import init_local_ray
from rsis_gym.optional import require

require("stable_baselines3", "RayVecEnv")  # the message names the extra; the import below then succeeds
from stable_baselines3.common.vec_env.base_vec_env import VecEnv  # noqa: E402


class _EnvWorker:
    """One environment inside a Ray actor; the commands of SB3's ``SubprocVecEnv`` worker."""

    def __init__(self, env_fn: Callable[[], gym.Env]):
        from stable_baselines3.common.vec_env.patch_gym import _patch_env

        import rsis_gym  # noqa: F401  (registers the envs in the worker process)

        self.env = _patch_env(env_fn())

    def spaces(self) -> tuple[gym.Space, gym.Space]:
        return self.env.observation_space, self.env.action_space

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        done = terminated or truncated
        info["TimeLimit.truncated"] = truncated and not terminated
        reset_info: dict = {}
        if done:  # keep the final observation, then reset (SubprocVecEnv's convention)
            info["terminal_observation"] = observation
            observation, reset_info = self.env.reset()
        return observation, reward, done, info, reset_info

    def reset(self, seed, options):
        kwargs = {"options": options} if options else {}
        return self.env.reset(seed=seed, **kwargs)

    def render(self):
        return self.env.render()

    def env_method(self, name: str, args, kwargs):
        return self.env.get_wrapper_attr(name)(*args, **kwargs)

    def get_attr(self, name: str):
        return self.env.get_wrapper_attr(name)

    def has_attr(self, name: str) -> bool:
        try:
            self.env.get_wrapper_attr(name)
            return True
        except AttributeError:
            return False

    def set_attr(self, name: str, value) -> None:
        setattr(self.env, name, value)

    def is_wrapped(self, wrapper_class: type[gym.Wrapper]) -> bool:
        from stable_baselines3.common.env_util import is_wrapped

        return is_wrapped(self.env, wrapper_class)

    def close(self) -> None:
        """Close the environments and end the actors."""
        self.env.close()


class RayVecEnv(VecEnv):
    """SB3 ``VecEnv`` over Ray actors, one environment each.

    Args:
        env_fns: environment factories (closures are fine: Ray pickles them with cloudpickle).
        num_cpus: CPUs Ray reserves per actor.

    Raises:
        ImportError: Ray is not installed (``pip install 'rsis-gym[ray]'``).

    A local Ray is started (:func:`rsis_gym.local_ray.init_local_ray`: no dashboard, loopback address only)
    if the caller has not connected one yet.
    """

    def __init__(self, env_fns: list[Callable[[], gym.Env]], num_cpus: float = 1.0):
        ray = require("ray", "RayVecEnv")
        if not ray.is_initialized():
            init_local_ray(log_to_driver=False)
        self._ray = ray
        actor: Any = ray.remote(num_cpus=num_cpus)(_EnvWorker)
        self.workers: list[Any] = [actor.remote(fn) for fn in env_fns]
        observation_space, action_space = ray.get(self.workers[0].spaces.remote())
        super().__init__(len(env_fns), observation_space, action_space)
        self._pending: list | None = None
        self.closed = False

    # --- the VecEnv protocol -------------------------------------------------------------------
    def step_async(self, actions: np.ndarray) -> None:
        """Send one action to every actor (non-blocking)."""
        self._pending = [w.step.remote(a) for w, a in zip(self.workers, actions, strict=True)]

    def step_wait(self):
        """Gather the steps: stacked observations, rewards, dones and the infos."""
        if self._pending is None:
            raise RuntimeError("step_wait() without step_async()")
        results = self._ray.get(self._pending)
        self._pending = None
        obs, rewards, dones, infos, self.reset_infos = zip(*results, strict=True)
        return _stack(obs, self.observation_space), np.stack(rewards), np.stack(dones), list(infos)

    def reset(self):
        """Reset every actor (with the seeds and options set since the last reset)."""
        calls = [w.reset.remote(self._seeds[i], self._options[i]) for i, w in enumerate(self.workers)]
        obs, self.reset_infos = zip(*self._ray.get(calls), strict=True)
        self._reset_seeds()
        self._reset_options()
        return _stack(obs, self.observation_space)

    def close(self) -> None:
        """Close the environments and end the actors."""
        if self.closed:
            return
        if self._pending is not None:
            self._ray.get(self._pending)
        self._ray.get([w.close.remote() for w in self.workers])
        for w in self.workers:
            self._ray.kill(w)
        self.closed = True

    def get_images(self) -> Sequence[np.ndarray | None]:
        """``render()`` of every environment."""
        return self._ray.get([w.render.remote() for w in self.workers])

    def has_attr(self, attr_name: str) -> bool:
        """Whether every environment has ``attr_name`` (through its wrappers)."""
        return all(self._ray.get([w.has_attr.remote(attr_name) for w in self.workers]))

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """``attr_name`` of the environments at ``indices``."""
        return self._ray.get([self.workers[i].get_attr.remote(attr_name) for i in self._get_indices(indices)])

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Set ``attr_name`` on the environments at ``indices``."""
        self._ray.get([self.workers[i].set_attr.remote(attr_name, value) for i in self._get_indices(indices)])

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        """Call ``method_name`` on the environments at ``indices``."""
        return self._ray.get([
            self.workers[i].env_method.remote(method_name, method_args, method_kwargs)
            for i in self._get_indices(indices)
        ])

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        """Whether the environments at ``indices`` are wrapped in ``wrapper_class``."""
        return self._ray.get([self.workers[i].is_wrapped.remote(wrapper_class) for i in self._get_indices(indices)])


def _stack(obs: Sequence, space: gym.Space):
    """Stack per-env observations along a new first axis (Box observations, or dicts of them)."""
    if isinstance(space, gym.spaces.Dict):
        return {k: np.stack([o[k] for o in obs]) for k in space.spaces}
    return np.stack(obs)

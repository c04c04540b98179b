"""RayVecEnv: SB3 rollouts on Ray actors give the same transitions and the same learned weights."""

import ipaddress
import os
import sys

import gymnasium as gym
import numpy as np
import pytest
import ray  # the ray extra is installed by `make test`: fail, do not skip, without it
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv

import rsis_gym  # noqa: F401 - registers the envs
from rsis_gym.local_ray import init_local_ray
from rsis_gym.ray_vec_env import RayVecEnv
from shields import SafeSetShield


def make_env():
    return SafeSetShield(gym.make("rsis/PlanarReach-v0", human="waypoints", max_episode_steps=40))


@pytest.fixture(scope="module")
def local_ray():
    # The workers cannot import this test module: ship its functions (make_env) by value.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    address = init_local_ray(num_cpus=2, log_to_driver=False)
    yield address
    ray.shutdown()


def _ray_pids() -> set[int]:
    """This process and Ray's server and worker processes (by their command lines in /proc)."""
    pids = {os.getpid()}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/cmdline", "rb") as f:
                    cmdline = f.read().decode(errors="replace")
            except OSError:
                continue
            if any(name in cmdline for name in ("gcs_server", "raylet", "ray::", "default_worker.py")):
                pids.add(int(entry))
    return pids


def _listening_hosts(pids: set[int]) -> set[str]:
    """Local addresses of the TCP sockets in LISTEN state that ``pids`` hold (/proc/net/tcp, tcp6)."""
    inodes = set()
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
                if target.startswith("socket:["):
                    inodes.add(target[8:-1])
        except OSError:
            continue
    hosts = set()
    for table, size in (("/proc/net/tcp", 4), ("/proc/net/tcp6", 16)):
        with open(table) as f:
            next(f)
            for line in f:
                fields = line.split()
                local, state, inode = fields[1], fields[3], fields[9]
                if state != "0A" or inode not in inodes:  # 0A: TCP_LISTEN
                    continue
                raw = bytes.fromhex(local.split(":")[0])
                # The kernel prints the address as 32-bit words in host (little-endian) order.
                packed = b"".join(raw[i:i + 4][::-1] for i in range(0, size, 4))
                address = ipaddress.ip_address(packed)
                if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped is not None:
                    address = address.ipv4_mapped
                hosts.add(str(address))
    return hosts


def test_the_local_ray_listens_on_the_loopback_address_only(local_ray):
    assert ipaddress.ip_address(local_ray).is_loopback
    ray.get(ray.remote(lambda: 0).remote())  # a worker process is up too
    hosts = _listening_hosts(_ray_pids())
    assert hosts, "found none of Ray's listening sockets"
    assert all(ipaddress.ip_address(host).is_loopback for host in hosts), sorted(hosts)


def _rollout(vec, steps=100):
    vec.seed(7)
    obs = [vec.reset()]
    rng = np.random.default_rng(0)
    out = []
    for _ in range(steps):
        actions = rng.uniform(-1, 1, (vec.num_envs, *vec.action_space.shape)).astype(np.float32)
        o, r, d, infos = vec.step(actions)
        out.append((o, r, d, [i.get("terminal_observation") for i in infos], [i["shield_active"] for i in infos]))
    return obs, out


def test_transitions_equal_dummy_vec_env(local_ray):
    dummy = DummyVecEnv([make_env, make_env])
    remote = RayVecEnv([make_env, make_env])
    try:
        (o0, a), (o1, b) = _rollout(dummy), _rollout(remote)
        np.testing.assert_array_equal(o0[0], o1[0])
        assert any(d.any() for _, _, d, _, _ in a)  # episodes ended and were reset inside
        for (oa, ra, da, ta, sa), (ob, rb, db, tb, sb) in zip(a, b):
            np.testing.assert_array_equal(oa, ob)
            np.testing.assert_array_equal(ra, rb.astype(ra.dtype))  # DummyVecEnv keeps float32, like its buffer
            np.testing.assert_array_equal(da, db)
            assert sa == sb
            for x, y in zip(ta, tb):
                assert (x is None) == (y is None)
                if x is not None:
                    np.testing.assert_array_equal(x, y)
        assert remote.get_attr("control_dt") == dummy.get_attr("control_dt")
        assert remote.env_is_wrapped(SafeSetShield) == [True, True]
        assert remote.has_attr("robot") and not remote.has_attr("no_such_attribute")
    finally:
        dummy.close()
        remote.close()


def test_ppo_learns_the_same_weights(local_ray):
    torch.set_num_threads(1)
    weights = []
    for cls in (DummyVecEnv, RayVecEnv):
        vec = make_vec_env(make_env, n_envs=2, seed=3, vec_env_cls=cls)
        model = PPO("MlpPolicy", vec, n_steps=64, batch_size=64, n_epochs=2, seed=3, device="cpu")
        model.learn(total_timesteps=128)
        weights.append(torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach().numpy().copy())
        vec.close()
    np.testing.assert_array_equal(weights[0], weights[1])

"""The shield's guarantee on the MuJoCo system: within the human bounds, the robot is at standstill whenever a hand
touches it (the certified stop, shields.stop), against adversarial hands and a random policy.

A contact *onset* is the first step of a run of steps with an unsafe contact (``info["unsafe_contact"]``: any robot
part touching an obstacle hand, or a part other than the tool touching a hand it hands over to). The robot was
moving at the onset if it moved during that step: a joint speed above 1e-3 rad/s at the step's start or a non-zero
commanded acceleration. A hand that then pushes the robot at rest is the allowed case and is not counted.
``scripts/red_team.py`` runs the full grid; this is its fast slice.
"""

import gymnasium as gym
import numpy as np
import pytest

import agents
import rsis_gym  # noqa: F401
from shields import SafeSetShield

CASES = [
    ("rsis/PlanarReach-v0", dict(name="approach"), 3, 200),
    ("rsis/NeutralHold-v0", dict(name="approach", hand="both", approach_time=1.0, retreat_time=1.0), 3, 200),
    ("rsis/PickPlace-v0", dict(name="approach", chase=True), 3, 300),
]


def contact_onsets(env_id, human, episodes, steps, seed=0, **shield):
    """``(onsets with the robot moving, onsets at standstill, contact steps)`` of a random policy."""
    moving = still = contact_steps = 0
    options = dict(human)
    name = options.pop("name")
    for episode in range(episodes):
        env = SafeSetShield(gym.make(env_id, human=agents.make_human(name, **options)), timing=False, **shield)
        env.reset(seed=seed + episode)
        env.action_space.seed(seed + episode)
        world, was_touching = env.unwrapped.core.world, False
        for _ in range(steps):
            dq = world.dq
            *_, terminated, truncated, info = env.step(env.action_space.sample())
            touching = info["unsafe_contact"]
            contact_steps += touching
            if touching and not was_touching:
                u = env.last_diagnostics.u
                if np.abs(dq).max() > 1e-3 or np.abs(u).max() > 1e-6:
                    moving += 1
                else:
                    still += 1
            was_touching = touching
            if terminated or truncated:
                break
    return moving, still, contact_steps


@pytest.mark.parametrize("env_id, human, episodes, steps", CASES, ids=[c[0] for c in CASES])
def test_no_contact_with_the_robot_moving(env_id, human, episodes, steps):
    moving, _, _ = contact_onsets(env_id, human, episodes, steps)
    assert moving == 0


def test_without_the_stop_the_same_attacks_touch_a_moving_robot():
    """The test above can fail: SSA alone (stop=False) is touched while moving under the same attack."""
    moving = sum(contact_onsets(env_id, human, episodes, steps, stop=False)[0]
                 for env_id, human, episodes, steps in CASES[2:])
    assert moving > 0

"""The shield's guarantee on the MuJoCo system: within the human bounds, the robot is at standstill whenever a hand
touches it (the certified stop, shields.stop), against adversarial hands and a random policy.

A contact *onset* is the first step of a run of steps with an unsafe contact (``info["unsafe_contact"]``: any robot
part touching an obstacle hand, or a part other than the tool touching a hand it hands over to). The robot was
moving at the onset if some point of it could move more than 2 mm during that step (``SafeSetAlgorithm.max_travel``
of the state at its start and the shield's output, ≈ 4 cm/s): a braked arm keeps for a step a residual joint speed
of 1–2 % of the last speed change, the world's tracking error, which the stop's 5 mm margin covers. An onset while the robot is being pushed (it
was touched by a hand or by what a hand carries in the step before, ``world.touched``) is counted apart: a hand
that touched a robot at rest may push it, which no controller of a back-drivable arm can prevent, and the robot
then brakes from the speed the push gave it: an onset counts as pushed while the robot has not come back to
standstill since it was last touched.
``scripts/red_team.py`` runs the full grid; this is its fast slice.
"""

import gymnasium as gym
import pytest

import agents
import rsis_gym  # noqa: F401
from rsis_gym.evaluation import ContactOnsets, EpisodeOnsets
from shields import SafeSetShield

CASES = [
    ("rsis/PlanarReach-v0", dict(name="approach"), 2, 200),
    ("rsis/PlanarReach-v0", dict(name="adversary-elbow"), 2, 200),
    ("rsis/NeutralHold-v0", dict(name="approach", hand="both", approach_time=1.0, retreat_time=1.0), 2, 200),
    ("rsis/NeutralHold-v0", dict(name="adversary-tool"), 2, 200),
    ("rsis/PickPlace-v0", dict(name="approach", chase=True), 2, 300),
    ("rsis/PickPlace-v0", dict(name="adversary-pincer"), 2, 200),
]


def contact_onsets(env_id, human, episodes, steps, seed=0, **shield):
    """``(onsets with the robot moving, at standstill, while pushed; contact steps)`` of a random policy."""
    counts = dict.fromkeys(ContactOnsets.KINDS, 0)
    contact_steps = 0
    options = dict(human)
    name = options.pop("name")
    for episode in range(episodes):
        env = SafeSetShield(gym.make(env_id, human=agents.make_human(name, **options)), timing=False, **shield)
        env.reset(seed=seed + episode)
        env.action_space.seed(seed + episode)
        onsets = EpisodeOnsets(env)  # standstill: no robot point moves more than 2 mm in the step
        for _ in range(steps):
            action = env.action_space.sample()
            onsets.before_step()
            *_, terminated, truncated, info = env.step(action)
            onsets.after_step(action, info)
            contact_steps += info["unsafe_contact"]
            if terminated or truncated:
                break
        for kind, n in onsets.counts.items():
            counts[kind] += n
    return counts["moving"], counts["standstill"], counts["pushed"], contact_steps


@pytest.mark.parametrize("env_id, human, episodes, steps", CASES, ids=[f"{c[0]}-{c[1]['name']}" for c in CASES])
def test_no_contact_with_the_robot_moving(env_id, human, episodes, steps):
    moving, *_ = contact_onsets(env_id, human, episodes, steps)
    assert moving == 0


def test_without_the_stop_the_same_attacks_touch_a_moving_robot():
    """The test above can fail: SSA alone (stop=False) is touched while moving under the same attack."""
    env_id, human, _, steps = CASES[1]  # the elbow adversary on the planar arm
    assert contact_onsets(env_id, human, 1, steps, stop=False)[0] > 0

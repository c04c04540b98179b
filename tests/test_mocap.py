"""Motion capture (agents.mocap): the body out to BVH and back, the shipped clip replayed, foreign clips scaled, bad input refused."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pybvh  # the mocap extra: imported directly, never skipped (rsis_gym.optional)
import pytest

import agents
import rsis_gym  # noqa: F401  (registers the envs)
from agents import mocap
from agents.recording import RecordHuman
from agents.replay import ReplayHuman

SHIPPED = "pick_place_reach_body.bvh"


@pytest.fixture(scope="module")
def body_env():
    env = gym.make("rsis/PickPlace-v0", human_model="body")
    yield mocap.env_body(env)
    env.close()


@pytest.fixture(scope="module")
def episode():
    """A recorded episode of the body: a right-hand reach that saturates the acceleration bound."""
    human = agents.make_human("reach", hand="right", delay=0.3, duration=1.0, dwell=0.3, repeat=True)
    env = RecordHuman(gym.make("rsis/PickPlace-v0", human_model="body", human=human, max_episode_steps=60))
    env.reset(seed=5)
    zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    for _ in range(60):
        env.step(zero)
    rec = env.finish()
    body, spec = mocap.env_body(env)
    env.close()
    return rec, body, spec


def test_round_trip_export_import_retarget_gives_back_the_hands(episode, tmp_path):
    rec, body, spec = episode
    path = mocap.save_bvh(tmp_path / "episode.bvh", mocap.body_skeletons(body, rec.position), body, spec.control_dt)
    clip = mocap.load_bvh(path)  # cm, Y up: the exporter's convention
    assert clip.n_frames == len(rec.position) and clip.frame_time == pytest.approx(spec.control_dt)
    out = mocap.retarget(clip, body, spec)
    # The retargeted targets are the original hands up to the file's six decimals (1e-8 m in cm).
    assert np.abs(out.extras["mocap_target"] - rec.position).max() < 1e-6
    # The recording is the world's hand dynamics tracking them: the reach rides the 6 m/s² bound
    # and the arm's reach, where the tracker's velocity estimate lags; 1 cm (measured 6.6 mm).
    assert np.abs(out.position - rec.position).max() < 1e-2
    assert out.metadata.source == "mocap:episode.bvh" and "LeftArm" in out.metadata.notes
    assert out.max_speed <= spec.bounds.max_speed
    out.check_compatible(spec)  # replayable in this env


def test_the_shipped_clip_replays_in_pick_place_with_the_body(body_env):
    body, spec = body_env
    clip = mocap.load_bvh(SHIPPED)  # a bare name finds the shipped clip
    rec = mocap.retarget(clip, body, spec, generated=True, seed=3)
    assert rec.n_steps == 100 and rec.metadata.task == "pick_place"
    human = ReplayHuman(recording=rec, loop=False)
    env = gym.make("rsis/PickPlace-v0", human_model="body", human=human)
    env.reset(seed=3)  # the clip's episode seed: the hands start where it started
    world = env.unwrapped.core.world
    zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    worst = 0.0
    for k in range(1, 41):
        env.step(zero)
        worst = max(worst, float(np.linalg.norm(world.hands.position - rec.position[k], axis=1).max()))
    env.close()
    assert worst < 1e-6  # measured 1e-7 m: the recording is a trajectory the world realises exactly
    moved = np.linalg.norm(rec.position[:41] - rec.position[0], axis=2).max()
    assert moved > 0.1  # and the clip is a real reach, not a hold


def _arms_clip(path, *, scale_cm=1.3, sweep_s=1.5, hold_s=0.5, fps=120, nan=False):
    """A Y-up, cm BVH of a person scale_cm × ours raising both straight arms to forward (+Z) in sweep_s.

    They start 55° below forward, inside the arm's 60° cone around the facing direction
    (rsis_gym.human_body.FRONT_CONE), so no target is clipped onto the cone's boundary.
    """
    upper, fore, palm, half, spine = 32.55 * scale_cm, 25.55 * scale_cm, 7.0 * scale_cm, 22.7 * scale_cm, 43.0 * scale_cm
    rot = "CHANNELS 3 Zrotation Xrotation Yrotation"

    def arm(side, x):
        return [f"JOINT {side}Arm", "{", f"OFFSET {x} 0 0", rot,
                f"JOINT {side}ForeArm", "{", f"OFFSET 0 {-upper} 0", rot,
                f"JOINT {side}Hand", "{", f"OFFSET 0 {-fore} 0", rot,
                "End Site", "{", f"OFFSET 0 {-palm} 0", "}", "}", "}", "}"]

    lines = (["HIERARCHY", "ROOT Hips", "{", "OFFSET 0 0 0",
              "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
              "JOINT Spine", "{", f"OFFSET 0 {spine} 0", rot] + arm("Left", half) + arm("Right", -half) + ["}", "}"])
    hierarchy = "\n".join(lines) + "\n"
    n = int((sweep_s + hold_s) * fps) + 1
    rows = []
    for k in range(n):
        s = min(k / fps / sweep_s, 1.0)
        theta = -35.0 - 55.0 * (10 * s**3 - 15 * s**4 + 6 * s**5)  # minimum jerk, 55° below forward → forward
        arm_rows = [0.0, theta, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        row = [0.0, 100.0 * scale_cm, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0] + arm_rows + arm_rows
        rows.append(" ".join(f"{v:.6f}" for v in row))
    if nan:
        rows[n // 2] = rows[n // 2].replace("0.000000", "nan", 1)
    path.write_text(hierarchy + f"MOTION\nFrames: {n}\nFrame Time: {1 / fps:.10g}\n" + "\n".join(rows) + "\n")
    return path


def test_a_bigger_person_in_cm_lands_within_our_arms_reach(body_env, tmp_path):
    body, spec = body_env
    ik = body.ik
    clip = mocap.load_bvh(_arms_clip(tmp_path / "tall.bvh"))  # a 1.3× person, arms 0.755 m
    for method in ("segments", "scale"):
        rec = mocap.retarget(clip, body, spec, method=method)
        r = np.linalg.norm(rec.position - ik.shoulder, axis=2)
        assert (r >= ik.r_min - 1e-9).all() and (r <= ik.r_max + 1e-9).all()
        # Straight arms (flexion below the 45° limit) raised forward end at full reach, in front
        # of each shoulder (the person faces −x), at shoulder height: the clip's 0.755 m arm became ours.
        end = ik.shoulder + ik.r_max * np.array([-1.0, 0.0, 0.0])
        assert np.abs(rec.position[-1] - end).max() < 5e-3, method
        # Every frame has straight arms, so every frame was clipped to the reach, and the notes say so.
        assert "clip arm 0.755 m → ours 0.651 m" in rec.metadata.notes
        assert "100.0% of frames clipped to the arm's reach" in rec.metadata.notes


def test_a_clip_too_fast_for_the_env_is_refused_or_slowed_down(body_env, tmp_path):
    body, spec = body_env
    clip = mocap.load_bvh(_arms_clip(tmp_path / "fast.bvh", sweep_s=0.5))
    with pytest.raises(mocap.MocapError, match=r"bound is 1.6 m/s: pass time_scale ≤ 0\.\d+ \(or 'auto'\)"):
        mocap.retarget(clip, body, spec)
    # "auto" fits the speed bound only; this 55° sweep then still asks ~7 m/s² of the 6 m/s² hands.
    rec = mocap.retarget(clip, body, spec, time_scale="auto", max_deviation=0.2)
    assert rec.max_speed <= spec.bounds.max_speed
    assert rec.duration > clip.duration  # slowed down
    assert "time_scale 0." in rec.metadata.notes


def test_sides_anatomical_drives_left_hand_with_the_clips_right_arm(body_env, tmp_path):
    body, spec = body_env
    path = tmp_path / "one.bvh"
    _arms_clip(path)
    text = path.read_text().splitlines()
    # Keep the left arm down: zero its X rotation on every motion line.
    start = text.index("MOTION") + 3
    for i in range(start, len(text)):
        v = text[i].split()
        v[10] = "0.000000"  # Hips 6, Spine 3, then LeftArm Z X Y
        text[i] = " ".join(v)
    path.write_text("\n".join(text) + "\n")
    clip = mocap.load_bvh(path)
    names = mocap.retarget(clip, body, spec)
    anatomical = mocap.retarget(clip, body, spec, sides="anatomical")
    raised = np.array([-1.0, 0.0, 0.0])
    for rec, lifted in ((names, 1), (anatomical, 0)):
        d = rec.position[-1] - body.ik.shoulder
        # The arm kept down is clipped onto the arm's 60° cone around forward: cos 60° × reach = 0.30 m.
        assert d[lifted] @ raised > 0.5 and d[1 - lifted] @ raised < 0.35


def test_bad_inputs_raise_clear_errors(body_env, tmp_path):
    body, spec = body_env
    with pytest.raises(FileNotFoundError, match="no BVH file"):
        mocap.load_bvh(tmp_path / "missing.bvh")
    with pytest.raises(FileNotFoundError, match="nor among the shipped clips"):
        mocap.load_bvh("no_such_clip.bvh")
    truncated = tmp_path / "truncated.bvh"
    truncated.write_text("HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition\n")
    with pytest.raises(mocap.MocapError, match="truncated.bvh is not a BVH file pybvh can read"):
        mocap.load_bvh(truncated)
    with pytest.raises(mocap.MocapError, match="not finite .* at frame"):
        mocap.load_bvh(_arms_clip(tmp_path / "nan.bvh", nan=True))
    with pytest.raises(mocap.MocapError, match="unit must be one of"):
        mocap.load_bvh(SHIPPED, unit="furlong")
    # No arms: a hips-spine-head skeleton.
    headless = tmp_path / "no_arms.bvh"
    headless.write_text("HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation "
                        "Xrotation Yrotation\nJOINT Head\n{\nOFFSET 0 60 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
                        "End Site\n{\nOFFSET 0 10 0\n}\n}\n}\nMOTION\nFrames: 2\nFrame Time: 0.05\n"
                        "0 100 0 0 0 0 0 0 0\n0 100 0 0 0 0 0 0 0\n")
    with pytest.raises(mocap.MocapError, match=r"has no left shoulder joint: tried \['LeftArm'.*joints=\{'left_shoulder'"):
        mocap.retarget(mocap.load_bvh(headless), body, spec)
    clip = mocap.load_bvh(SHIPPED)
    with pytest.raises(mocap.MocapError, match="joints\\['left_wrist'\\] = 'Nope' is not a joint"):
        mocap.retarget(clip, body, spec, joints={"left_wrist": "Nope"})
    with pytest.raises(mocap.MocapError, match="left elbow 'LeftArm' is not below the shoulder 'LeftForeArm'"):
        mocap.retarget(clip, body, spec, joints={"left_shoulder": "LeftForeArm", "left_elbow": "LeftArm"})
    # Wrong unit: the cm clip read as metres is a 58 m arm.
    with pytest.raises(mocap.MocapError, match=r"is 58\.1 m long .* pass the file's unit="):
        mocap.retarget(mocap.load_bvh(SHIPPED, unit="m"), body, spec)
    # Wrong up axis: the Y-up clip read as Z-up has its shoulders level with the hips.
    with pytest.raises(mocap.MocapError, match="not above the root joint 'Hips' along the up axis \\+z"):
        mocap.retarget(clip, body, spec, up="+z")
    with pytest.raises(mocap.MocapError, match="up must be a signed axis"):
        mocap.retarget(clip, body, spec, up="y")
    hands_env = gym.make("rsis/PickPlace-v0")
    with pytest.raises(mocap.MocapError, match="human_model='body'"):
        mocap.env_body(hands_env)
    hands_env.close()


def test_save_bvh_refuses_a_skeleton_that_is_not_the_bodys(episode, tmp_path):
    rec, body, spec = episode
    sk = mocap.body_skeletons(body, rec.position[:5])
    with pytest.raises(mocap.MocapError, match="skeleton must have shape"):
        mocap.save_bvh(tmp_path / "x.bvh", sk[:, :6], body, spec.control_dt)
    stretched = sk.copy()
    stretched[:, 8] += 0.05  # left elbow moved: the upper arm is no longer the body's
    with pytest.raises(mocap.MocapError, match="left_shoulder → left_elbow differs"):
        mocap.save_bvh(tmp_path / "x.bvh", stretched, body, spec.control_dt)
    bad = sk.copy()
    bad[2, 0, 0] = math.nan
    with pytest.raises(mocap.MocapError, match="NaN"):
        mocap.save_bvh(tmp_path / "x.bvh", bad, body, spec.control_dt)
    # The written file is a standard BVH: pybvh (or any reader) sees our joints, in cm, Y up.
    path = mocap.save_bvh(tmp_path / "ok.bvh", sk, body, spec.control_dt)
    bvh = pybvh.read_bvh_file(path, world_up="+y")
    assert {"Hips", "LeftArm", "LeftForeArm", "LeftHand", "RightHand", "Head"} <= set(bvh.joint_names)
    head = bvh.node_positions()[0, bvh.node_index["Head"]]
    assert head[1] == pytest.approx(100 * body.fixed[2, 2])  # Y up, centimetres

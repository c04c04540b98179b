"""Recorded human motion: file format, record → replay reproduces the trajectory, bad input."""

from __future__ import annotations

import json
import zipfile
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from test_agents_common import SHIPPED

import agents
from agents.recording import (
    FORMAT_VERSION,
    MAX_FILE_BYTES,
    RecordHuman,
    Recording,
    RecordingFormatError,
    RecordingMismatchError,
    RecordingTooLargeError,
    load_recording,
)
from agents.replay import ReplayHuman

ZERO6 = np.zeros(6, np.float32)


def _record(human, seed=3, steps=120, env_id="rsis/NeutralHold-v0", **options):
    env = RecordHuman(gym.make(env_id, human=human, **options), source=f"scripted:{human}", generated=True)
    env.reset(seed=seed)
    zero = np.zeros(env.action_space.shape, np.float32)
    for _ in range(steps):
        env.step(zero)
    return env.finish()


def _replay_positions(human, seed, steps, env_id="rsis/NeutralHold-v0", **options):
    env = gym.make(env_id, human=human, max_episode_steps=steps + 1, **options)  # one episode, however long
    env.reset(seed=seed)
    hands = env.unwrapped.core.world.hands
    out = [hands.position.copy()]
    zero = np.zeros(env.action_space.shape, np.float32)
    for _ in range(steps):
        env.step(zero)
        out.append(hands.position.copy())
    return np.array(out)


@pytest.fixture(scope="module")
def waypoints():
    return _record("waypoints")


# --- record → replay --------------------------------------------------------------------------
@pytest.mark.parametrize(("name", "tol"), [("waypoints", 1e-6), ("handover", 1e-6), ("approach", 1e-3)])
def test_replay_reproduces_the_recorded_hand_trajectory(name, tol, tmp_path):
    rec = _record(name, steps=150)
    path = rec.save(tmp_path / f"{name}.npz")
    replayed = _replay_positions(agents.make_human("replay", path=path, loop=False), rec.metadata.seed, rec.n_steps)
    err = np.linalg.norm(replayed - rec.position, axis=-1).max()
    # approach: full speed into the keep-out cylinder, where the world's brakes act; still ≤ 1 mm.
    assert err <= tol, err
    assert np.ptp(rec.position, axis=0).max() > 0.1  # the hands really moved


def test_replay_at_a_boundary_stays_close():
    # The random human rides the workspace faces at full speed; where the world projects a hand
    # back onto a face the replay cannot always hit the sample exactly (documented): cm at most.
    rec = _record("random", steps=150)
    replayed = _replay_positions(ReplayHuman(recording=rec, loop=False), rec.metadata.seed, rec.n_steps)
    err = np.linalg.norm(replayed - rec.position, axis=-1)
    assert err.max() < 0.02 and np.median(err) < 1e-6, (err.max(), np.median(err))


def test_replay_from_another_start_converges_to_the_trajectory(waypoints):
    replayed = _replay_positions(ReplayHuman(recording=waypoints, loop=False), seed=99, steps=waypoints.n_steps)
    err = np.linalg.norm(replayed - waypoints.position, axis=-1).max(axis=1)
    assert err[0] > 0.1  # starts elsewhere
    assert err[40:].max() < 1e-3  # on the trajectory within 2 s


def test_slow_motion_replay_follows_the_recording_in_scaled_time(waypoints):
    replayed = _replay_positions(ReplayHuman(recording=waypoints, loop=False, time_scale=0.5),
                                 waypoints.metadata.seed, 2 * waypoints.n_steps)
    err = np.abs(replayed[::2] - waypoints.position).max(axis=(1, 2))
    # Exact except a sub-mm transient where the recorded hand grazes the keep-out cylinder.
    assert err.max() < 1e-3 and np.median(err) < 1e-6, (err.max(), np.median(err))


def test_faster_replay_beyond_the_speed_bound_is_refused(waypoints):
    factor = 1.1 * 1.6 / waypoints.max_speed
    with pytest.raises(RecordingMismatchError, match="time_scale .* replayed speed reaches .* bound is 1.6"):
        gym.make("rsis/NeutralHold-v0", human=ReplayHuman(recording=waypoints, time_scale=factor))


def test_loop_starts_over_and_hold_stays_at_the_end(waypoints):
    T = waypoints.n_steps
    looped = _replay_positions(ReplayHuman(recording=waypoints, loop=True), waypoints.metadata.seed, 2 * T)
    assert np.abs(looped[T + 60:] - waypoints.position[60:]).max() < 1e-3  # second lap on the recording
    held = _replay_positions(ReplayHuman(recording=waypoints, loop=False), waypoints.metadata.seed, T + 60)
    assert np.abs(held[T + 40:] - waypoints.position[-1]).max() < 1e-3


def test_replay_in_the_planar_task_uses_the_shipped_recording():
    rec = load_recording(SHIPPED["planar_reach"])
    replayed = _replay_positions(ReplayHuman(path=SHIPPED["planar_reach"], loop=False), rec.metadata.seed,
                                 rec.n_steps, env_id="rsis/PlanarReach-v0")
    assert np.abs(replayed - rec.position).max() < 1e-5


def test_resampled_replay_with_another_control_period(waypoints):
    # strict=False: a 0.05 s recording replayed at t_s = 0.1 s follows it closely after the start.
    replayed = _replay_positions(ReplayHuman(recording=waypoints, loop=False, strict=False), waypoints.metadata.seed,
                                 waypoints.n_steps // 2, control_dt=0.1)
    assert np.abs(replayed[5:] - waypoints.position[::2][5:]).max() < 0.02


# --- the file format ----------------------------------------------------------------------------
def test_save_load_round_trip_keeps_everything(waypoints, tmp_path):
    path = waypoints.save(tmp_path / "rec")  # suffix added
    assert path.name == "rec.npz"
    back = load_recording(path)
    np.testing.assert_array_equal(back.position, waypoints.position)
    np.testing.assert_array_equal(back.velocity, waypoints.velocity)
    assert back.metadata == waypoints.metadata
    assert set(back.extras) == {"robot_q", "robot_dq", "min_distance", "collision"}
    np.testing.assert_array_equal(back.extras["robot_q"], waypoints.extras["robot_q"])
    assert back.metadata.human_bounds() == gym.make("rsis/NeutralHold-v0").unwrapped.core.bounds
    meta = back.metadata
    assert (meta.task, meta.control_dt, meta.n_hands, meta.seed, meta.generated) == ("neutral_hold", 0.05, 2, 3, True)


@pytest.mark.parametrize("path", sorted(SHIPPED["neutral_hold"].parent.glob("*.npz")))
def test_shipped_recordings_are_labelled_generated(path):
    rec = load_recording(path)
    assert rec.metadata.generated and rec.metadata.source.startswith("scripted:")
    assert rec.n_steps == 200 and path.stat().st_size < 50_000


def test_record_human_wrapper_records_the_human_view_too():
    env = RecordHuman(gym.make("rsis/PlanarReachHuman-v0"))
    env.reset(seed=0)
    for _ in range(10):
        env.step(env.action_space.sample())
    env.reset(seed=1)  # closes the first episode
    env.step(env.action_space.sample())
    assert [r.n_steps for r in env.recordings] == [10]
    assert env.finish().n_steps == 1 and len(env.recordings) == 2
    with pytest.raises(RuntimeError, match="nothing recorded"):
        RecordHuman(gym.make("rsis/PlanarReachHuman-v0")).save("x.npz")


# --- bad input ------------------------------------------------------------------------------------
def _rewrite(path, **changes):
    with np.load(path, allow_pickle=False) as npz:
        files = {k: npz[k] for k in npz.files}
    files.update(changes)
    out = path.with_name("changed.npz")
    np.savez(out, **files)
    return out


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no recording at"):
        load_recording(tmp_path / "nope.npz")


def test_corrupt_file(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 this is not a zip archive")
    with pytest.raises(RecordingFormatError, match="not a readable .npz recording"):
        load_recording(bad)
    bad.write_bytes(b"")
    with pytest.raises(RecordingFormatError, match="not a readable .npz recording"):
        load_recording(bad)


def test_wrong_version_and_format(waypoints, tmp_path):
    path = waypoints.save(tmp_path / "rec.npz")
    with pytest.raises(RecordingFormatError, match=f"version 99; this rsis-gym reads version {FORMAT_VERSION}"):
        load_recording(_rewrite(path, version=np.array(99)))
    with pytest.raises(RecordingFormatError, match="has format 'something-else', expected 'rsis-human-recording'"):
        load_recording(_rewrite(path, format=np.array("something-else")))


def test_missing_keys_and_bad_metadata(waypoints, tmp_path):
    path = waypoints.save(tmp_path / "rec.npz")
    np.savez(tmp_path / "few.npz", position=waypoints.position)
    missing = r"lacks the recording keys \['format', 'version', 'metadata', 'velocity'\]"
    with pytest.raises(RecordingFormatError, match=missing):
        load_recording(tmp_path / "few.npz")
    with pytest.raises(RecordingFormatError, match="malformed metadata"):
        load_recording(_rewrite(path, metadata=np.array("{not json")))
    meta = json.loads(str(np.load(path)["metadata"]))
    meta["colour"] = "red"
    with pytest.raises(RecordingFormatError, match="malformed metadata"):
        load_recording(_rewrite(path, metadata=np.array(json.dumps(meta))))


def test_bad_arrays(waypoints, tmp_path):
    path = waypoints.save(tmp_path / "rec.npz")
    nan = waypoints.position.copy()
    nan[5, 1, 2] = np.nan
    with pytest.raises(RecordingFormatError, match="position contains NaN or inf"):
        load_recording(_rewrite(path, position=nan))
    shape = r"position must have shape \(T \+ 1 ≥ 2, n_hands=2, 3\), got \(121, 6\)"
    with pytest.raises(RecordingFormatError, match=shape):
        load_recording(_rewrite(path, position=waypoints.position.reshape(-1, 6)))
    with pytest.raises(RecordingFormatError, match="differ in shape"):
        load_recording(_rewrite(path, velocity=waypoints.velocity[:-1]))


def test_mismatched_task(tmp_path):
    with pytest.raises(RecordingMismatchError, match="task 'planar_reach', the env runs task 'neutral_hold'"):
        gym.make("rsis/NeutralHold-v0", human=agents.make_human("replay", path=SHIPPED["planar_reach"]))


def test_mismatched_control_dt(waypoints):
    with pytest.raises(RecordingMismatchError, match="control_dt 0.05 s, the env has 0.1 s"):
        gym.make("rsis/NeutralHold-v0", human=ReplayHuman(recording=waypoints), control_dt=0.1)


def test_mismatched_number_of_hands(waypoints):
    three = Recording(np.zeros((4, 3, 3)) + 0.9, np.zeros((4, 3, 3)), replace(waypoints.metadata, n_hands=3))
    with pytest.raises(RecordingMismatchError, match="recording has 3 hands, the env has 2"):
        gym.make("rsis/NeutralHold-v0", human=ReplayHuman(recording=three))
    with pytest.raises(RecordingFormatError, match="n_hands=3"):
        Recording(waypoints.position, waypoints.velocity, replace(waypoints.metadata, n_hands=3))


def test_recording_beyond_the_envs_bounds(waypoints):
    with pytest.raises(RecordingMismatchError, match="recorded hand speed reaches 0.7.* the env's bound is 0.5 m/s"):
        gym.make("rsis/NeutralHold-v0", human=ReplayHuman(recording=waypoints), human_bounds={"max_speed": 0.5})
    with pytest.raises(RecordingMismatchError, match="leave the env's workspace"):
        gym.make("rsis/NeutralHold-v0", human=ReplayHuman(recording=waypoints),
                 human_bounds={"workspace_high": (0.8, 1.0, 1.4)})


def test_bad_replay_options(waypoints):
    with pytest.raises(ValueError, match="exactly one of path="):
        ReplayHuman(path="x.npz", recording=waypoints)
    with pytest.raises(ValueError, match="time_scale must be a positive number, got 0"):
        ReplayHuman(recording=waypoints, time_scale=0)
    with pytest.raises(ValueError, match="omega must be a positive"):
        ReplayHuman(recording=waypoints, omega=-1.0)
    with pytest.raises(TypeError, match="must be an agents.recording.Recording, got dict"):
        ReplayHuman(recording={"position": []})
    with pytest.raises(RuntimeError, match="not bound to an env"):
        ReplayHuman(recording=waypoints).act(np.zeros(75, np.float32))


# --- shipped recordings by name -----------------------------------------------------------------
SHIPPED_APPROACH = "neutral_hold_approach.npz"


def test_shipped_recording_by_bare_name_or_package_path_from_another_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for path in (SHIPPED_APPROACH, f"agents/data/{SHIPPED_APPROACH}"):
        human = agents.make_human("replay", path=path)
        assert human.path == agents.data_path(SHIPPED_APPROACH) and human.path.is_file()
        assert human.recording.metadata.source == "scripted:approach"
    env = gym.make("rsis/NeutralHold-v0", human=agents.make_human("replay", path=SHIPPED_APPROACH))
    env.reset(seed=agents.load_recording(SHIPPED_APPROACH).metadata.seed)
    env.step(np.zeros(env.action_space.shape, np.float32))


def test_the_repository_relative_path_still_works_from_the_root(monkeypatch):
    monkeypatch.chdir(SHIPPED["neutral_hold"].parents[2])
    human = agents.make_human("replay", path=f"agents/data/{SHIPPED_APPROACH}")
    assert human.path == Path("agents", "data", SHIPPED_APPROACH)  # read as given: it is a file here


def test_a_file_of_that_name_here_wins_over_the_shipped_one(waypoints, tmp_path, monkeypatch):
    waypoints.save(tmp_path / SHIPPED_APPROACH)
    monkeypatch.chdir(tmp_path)
    assert agents.load_recording(SHIPPED_APPROACH).metadata.source == "scripted:waypoints"


def test_unknown_shipped_names(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(FileNotFoundError, match=r"no shipped recording 'nope.npz'; rsis-gym ships \[.*neutral_hold"):
        agents.data_path("nope.npz")
    with pytest.raises(FileNotFoundError, match="no shipped recording"):
        agents.data_path("../recording.py")  # a name, not a path out of the data directory
    with pytest.raises(FileNotFoundError, match="no recording at nope.npz, nor among the shipped ones"):
        load_recording("nope.npz")
    with pytest.raises(FileNotFoundError, match="no recording at elsewhere/x.npz$"):
        load_recording("elsewhere/x.npz")


# --- untrusted files: size limits and malformed content ------------------------------------------
def test_a_file_above_the_size_limit_is_refused_unread(monkeypatch):
    monkeypatch.setattr(np, "load", _never)
    size = agents.data_path(SHIPPED_APPROACH).stat().st_size
    with pytest.raises(RecordingTooLargeError, match=f"has {size} bytes; recordings are read up to 1000 bytes"):
        load_recording(SHIPPED_APPROACH, max_bytes=1000)


def test_a_zip_bomb_is_refused_from_its_directory_before_decompression(tmp_path, monkeypatch):
    # 257 MiB of zeros compress to about 1 MB: small on disk, above the default uncompressed limit.
    bomb = tmp_path / "bomb.npz"
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as z, \
            z.open("position.npy", "w", force_zip64=True) as f:
        chunk = bytes(1 << 20)
        for _ in range(257):
            f.write(chunk)
    assert bomb.stat().st_size < MAX_FILE_BYTES < 257 * 2**20
    monkeypatch.setattr(np, "load", _never)
    with pytest.raises(RecordingTooLargeError, match=f"would decompress to {257 * 2**20} bytes .by its zip directory."):
        load_recording(bomb)


def test_the_uncompressed_limit_counts_every_member(waypoints, tmp_path):
    path = waypoints.save(tmp_path / "rec.npz")
    with zipfile.ZipFile(path) as z:
        total = sum(m.file_size for m in z.infolist())
    assert load_recording(path, max_uncompressed_bytes=total).n_steps == waypoints.n_steps
    with pytest.raises(RecordingTooLargeError, match=f"would decompress to {total} bytes"):
        load_recording(path, max_uncompressed_bytes=total - 1)


def _never(*args, **kwargs):
    raise AssertionError("the loader decompressed a file it should have refused from its size")


def _rewrite_metadata(path, **changes):
    meta = json.loads(str(np.load(path)["metadata"]))
    meta.update(changes)
    return _rewrite(path, metadata=np.array(json.dumps(meta)))


def test_a_renamed_npy_is_not_a_recording(waypoints, tmp_path):
    np.save(tmp_path / "positions.npy", waypoints.position)
    renamed = (tmp_path / "positions.npy").rename(tmp_path / "positions.npz")
    with pytest.raises(RecordingFormatError, match="not a readable .npz recording .expected a zip archive of .npy"):
        load_recording(renamed)


def test_archive_members_must_be_plain_npy_arrays(waypoints, tmp_path):
    path = waypoints.save(tmp_path / "rec.npz")
    with zipfile.ZipFile(path, "a") as z:
        z.writestr("run.sh", "echo hello")
    with pytest.raises(RecordingFormatError, match=r"members \['run.sh'\] are not .npy"):
        load_recording(path)
    objects = np.array([{"a": 1}, None], dtype=object)  # would need pickle to read
    with pytest.raises(RecordingFormatError, match="not a readable .npz recording: Object arrays cannot be loaded"):
        load_recording(_rewrite(waypoints.save(tmp_path / "rec2.npz"), **{"extra/objects": objects}))


def test_metadata_must_be_a_json_object(waypoints, tmp_path):
    path = waypoints.save(tmp_path / "rec.npz")
    with pytest.raises(RecordingFormatError, match="malformed metadata: expected a JSON object of .*got list"):
        load_recording(_rewrite(path, metadata=np.array(json.dumps([1, 2, 3]))))
    with pytest.raises(RecordingFormatError, match="metadata of dtype int64 and shape .3,.; expected one JSON string"):
        load_recording(_rewrite(path, metadata=np.array([1, 2, 3])))
    with pytest.raises(RecordingFormatError, match="malformed metadata .expected a JSON object.: NaN is not standard"):
        load_recording(_rewrite(path, metadata=np.array(str(np.load(path)["metadata"]).replace('"seed": 3',
                                                                                                   '"seed": NaN'))))


@pytest.mark.parametrize(("changes", "message"), [
    ({"control_dt": "0.05"}, "control_dt must be a positive number .s., got '0.05'"),
    ({"control_dt": -0.05}, "control_dt must be a positive number .s., got -0.05"),
    ({"n_hands": True}, "n_hands must be an integer ≥ 1, got True"),
    ({"task": 3}, "task must be a string, got 3"),
    ({"seed": 1.5}, "seed must be an integer or null, got 1.5"),
    ({"generated": "yes"}, "generated must be true or false, got 'yes'"),
    ({"hand_names": "left"}, "hand_names must be a list of strings, got 'left'"),
    ({"bounds": [1.6]}, r"bounds must be an object of HumanBounds fields, got \[1.6\]"),
    ({"bounds": {"max_speed": -1.0}}, "bounds are not valid HumanBounds: HumanBounds.max_speed must be a positive"),
    ({"bounds": {"max_speed": "nan"}}, "bounds are not valid HumanBounds: HumanBounds.max_speed must be a positive"),
    ({"bounds": {"workspace_low": [0, 0, 2], "workspace_high": [1, 1, 1]}}, "bounds are not valid HumanBounds: .* must be below"),
    ({"bounds": {"max_sped": 1.0}}, r"bounds has unknown keys \['max_sped'\]; expected HumanBounds fields"),
    ({"bounds": {"max_speed": "fast"}}, "bounds are not valid HumanBounds: could not convert string to float"),
])
def test_malformed_metadata_fields_name_what_was_expected(waypoints, tmp_path, changes, message):
    path = waypoints.save(tmp_path / "rec.npz")
    with pytest.raises(RecordingFormatError, match="has malformed metadata: recording metadata " + message):
        load_recording(_rewrite_metadata(path, **changes))


def test_malformed_header_and_array_types(waypoints, tmp_path):
    path = waypoints.save(tmp_path / "rec.npz")
    with pytest.raises(RecordingFormatError, match="has version array.1.5.*expected an integer scalar"):
        load_recording(_rewrite(path, version=np.array(1.5)))
    with pytest.raises(RecordingFormatError, match="has format '7', expected 'rsis-human-recording'"):
        load_recording(_rewrite(path, format=np.array(7)))
    with pytest.raises(RecordingFormatError, match="recording position must be a real-number array, got dtype <U"):
        load_recording(_rewrite(path, position=waypoints.position.astype(str)))
    with pytest.raises(RecordingFormatError, match="recording extra 'note' must be a numeric array"):
        load_recording(_rewrite(path, **{"extra/note": np.array(["x"] * len(waypoints.position))}))

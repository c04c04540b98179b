"""Benchmark the distance queries and robot kinematics a shield runs every control step.

For the pair counts of this project — 7 robot capsules × 2 human spheres (hands) and 7 × 7
capsule pairs — times one full set of pairs with

* the vectorised NumPy functions of :mod:`rsis_gym.geometry` (one call for all pairs),
* ``coal.distance`` (one call per pair; ``DistanceRequest``/``DistanceResult``, geometries and
  poses built once outside the timed loop, which favours coal),
* MuJoCo's ``mj_geomDistance`` (one call per pair; geom poses written once into ``MjData``),
* the same two with the capsule poses rebuilt from the segment end points on every call, as a
  controller that receives capsules as segments must (``*_posed``),

checks that they agree, and prints medians in [µs per full set of pairs] and the ratios,
all measured in the same run. It also times ``RobotModel.kinematics`` for every shipped robot,
alone and followed by the capsules and the point Jacobians, velocities and drifts of one witness
point per capsule–sphere pair (what a safety-index shield needs).

Example:
    python scripts/bench_distance.py --seed 0 --json bench_distance.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import timeit
from collections.abc import Callable
from pathlib import Path

import coal
import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rsis_gym.cli import HelpFormatter, nonnegative_int, positive_int  # noqa: E402
from rsis_gym.geometry import capsule_sphere_distance, segment_segment  # noqa: E402
from rsis_gym.robot import ROBOTS, RobotModel  # noqa: E402

N_HANDS = 2
HAND_RADIUS = 0.05
HUMAN_CAPSULE_RADIUS = 0.06


def median_us(fn: Callable[[], object], number: int, repeats: int) -> float:
    """Median over ``repeats`` of the mean time of ``number`` calls, in [µs]."""
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeats)) / number * 1e6


def z_to(axis: np.ndarray) -> np.ndarray:
    """A rotation matrix whose z column is the unit vector along ``axis`` (identity if zero)."""
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    norm = np.linalg.norm(axis)
    if norm > 0:
        mujoco.mju_quatZ2Vec(quat, axis / norm)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


def frames(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres (n, 3) and rotation matrices (n, 3, 3) with z along ``b − a``, vectorised."""
    axis = b - a
    length = np.linalg.norm(axis, axis=1, keepdims=True)
    z = np.where(length > 0, axis / np.maximum(length, 1e-12), [0.0, 0.0, 1.0])
    helper = np.where(np.abs(z[:, :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    x = helper - np.sum(helper * z, axis=1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    return (a + b) / 2, np.stack([x, np.cross(z, x), z], axis=-1)


def scene(seed: int) -> dict[str, np.ndarray]:
    """Robot capsules at a random LR Mate pose, two hand spheres and seven human capsules nearby."""
    rng = np.random.default_rng(seed)
    robot = RobotModel.load("lrmate200id7l")
    q = rng.uniform(robot.limits.lower, robot.limits.upper)
    a, b, radius = robot.kinematics(q, np.zeros(robot.nq)).capsules
    hands = rng.uniform([-0.8, -0.8, 0.2], [0.8, 0.8, 1.4], size=(N_HANDS, 3))
    human_a = rng.uniform([-0.8, -0.8, 0.2], [0.8, 0.8, 1.4], size=(a.shape[0], 3))
    human_b = human_a + rng.uniform(-0.3, 0.3, size=human_a.shape)
    return {"a": a, "b": b, "radius": radius, "hands": hands, "human_a": human_a, "human_b": human_b}


def numpy_queries(s: dict[str, np.ndarray]):
    a, b, radius = s["a"][:, None], s["b"][:, None], s["radius"][:, None]

    def spheres():
        return capsule_sphere_distance(a, b, radius, s["hands"][None], HAND_RADIUS)[0]

    def capsules():
        r = segment_segment(a, b, s["human_a"][None], s["human_b"][None])
        return r.distance - radius - HUMAN_CAPSULE_RADIUS

    return spheres, capsules


def coal_queries(s: dict[str, np.ndarray]):
    def capsule(a, b, r):
        return coal.Capsule(float(r), float(np.linalg.norm(b - a))), coal.Transform3s(z_to(b - a), (a + b) / 2)

    robot = [capsule(a, b, r) for a, b, r in zip(s["a"], s["b"], s["radius"])]
    hands = [(coal.Sphere(HAND_RADIUS), coal.Transform3s(np.eye(3), p)) for p in s["hands"]]
    human = [capsule(a, b, HUMAN_CAPSULE_RADIUS) for a, b in zip(s["human_a"], s["human_b"])]
    request, result = coal.DistanceRequest(), coal.DistanceResult()

    def update_poses(move_human: bool):
        centre, rot = frames(s["a"], s["b"])
        for (_, tf), c, m in zip(robot, centre, rot):
            tf.setTranslation(c)
            tf.setRotation(m)
        if move_human:
            centre, rot = frames(s["human_a"], s["human_b"])
            for (_, tf), c, m in zip(human, centre, rot):
                tf.setTranslation(c)
                tf.setRotation(m)
        else:
            for (_, tf), p in zip(hands, s["hands"]):
                tf.setTranslation(p)

    def run(others):
        out = np.empty((len(robot), len(others)))
        for i, (g1, tf1) in enumerate(robot):
            for j, (g2, tf2) in enumerate(others):
                result.clear()
                out[i, j] = coal.distance(g1, tf1, g2, tf2, request, result)
        return out

    def run_posed(others, move_human):
        update_poses(move_human)
        return run(others)

    return (
        (lambda: run(hands)),
        (lambda: run(human)),
        (lambda: run_posed(hands, False)),
        (lambda: run_posed(human, True)),
    )


def mujoco_queries(s: dict[str, np.ndarray]):
    n = len(s["radius"])
    geoms = "\n".join(
        [f'<geom name="robot{i}" type="capsule" size="0.1 0.1"/>' for i in range(n)]
        + [f'<geom name="hand{j}" type="sphere" size="{HAND_RADIUS}"/>' for j in range(N_HANDS)]
        + [f'<geom name="human{j}" type="capsule" size="0.1 0.1"/>' for j in range(n)]
    )
    model = mujoco.MjModel.from_xml_string(f"<mujoco><worldbody>{geoms}</worldbody></mujoco>")
    data = mujoco.MjData(model)

    def place(geom: int, a, b, r):
        model.geom_size[geom, :2] = r, np.linalg.norm(b - a) / 2
        data.geom_xpos[geom] = (a + b) / 2
        data.geom_xmat[geom] = z_to(b - a).reshape(9)

    for i in range(n):
        place(i, s["a"][i], s["b"][i], s["radius"][i])
        place(n + N_HANDS + i, s["human_a"][i], s["human_b"][i], HUMAN_CAPSULE_RADIUS)
    for j in range(N_HANDS):
        data.geom_xpos[n + j] = s["hands"][j]
        data.geom_xmat[n + j] = np.eye(3).reshape(9)
    hands = range(n, n + N_HANDS)
    human = range(n + N_HANDS, 2 * n + N_HANDS)
    robot_ids, hand_ids, human_ids = np.arange(n), np.array(hands), np.array(human)

    def update_poses(move_human: bool):
        centre, rot = frames(s["a"], s["b"])
        data.geom_xpos[robot_ids] = centre
        data.geom_xmat[robot_ids] = rot.reshape(-1, 9)
        if move_human:
            centre, rot = frames(s["human_a"], s["human_b"])
            data.geom_xpos[human_ids] = centre
            data.geom_xmat[human_ids] = rot.reshape(-1, 9)
        else:
            data.geom_xpos[hand_ids] = s["hands"]

    def run(others):
        out = np.empty((n, len(others)))
        for i in range(n):
            for k, j in enumerate(others):
                out[i, k] = mujoco.mj_geomDistance(model, data, i, j, 100.0, None)
        return out

    def run_posed(others, move_human):
        update_poses(move_human)
        return run(others)

    return (
        (lambda: run(hands)),
        (lambda: run(human)),
        (lambda: run_posed(hands, False)),
        (lambda: run_posed(human, True)),
    )


def bench_pairs(seed: int, number: int, repeats: int) -> dict[str, dict[str, float]]:
    s = scene(seed)
    n = len(s["radius"])
    results = {}
    for k, name in enumerate((f"capsule_sphere_{n}x{N_HANDS}", f"capsule_capsule_{n}x{n}")):
        coal_fns, mujoco_fns = coal_queries(s), mujoco_queries(s)
        fns = {
            "numpy": numpy_queries(s)[k],
            "coal": coal_fns[k],
            "mujoco": mujoco_fns[k],
            "coal_posed": coal_fns[k + 2],
            "mujoco_posed": mujoco_fns[k + 2],
        }
        values = {lib: np.asarray(fn()) for lib, fn in fns.items()}
        disagreement = max(float(np.abs(values[lib] - values["numpy"]).max()) for lib in fns if lib != "numpy")
        times = {lib: median_us(fn, number, repeats) for lib, fn in fns.items()}
        results[name] = {
            **{f"{lib}_us": t for lib, t in times.items()},
            **{f"{lib}_over_numpy": times[lib] / times["numpy"] for lib in fns if lib != "numpy"},
            "max_disagreement_m": disagreement,
        }
    return results


def time_robot(name: str, rng: np.random.Generator, number: int, repeats: int) -> dict[str, float]:
    robot = RobotModel.load(name)
    q = rng.uniform(robot.limits.lower, robot.limits.upper)
    dq = rng.uniform(-robot.limits.velocity, robot.limits.velocity)
    capsule = np.repeat(np.arange(robot.n_capsules), N_HANDS)
    points = rng.uniform(-1.0, 1.0, size=(len(capsule), 3))

    def shield_step():
        kin = robot.kinematics(q, dq)
        kin.capsules  # noqa: B018
        jacobian = kin.point_jacobian(capsule, points)
        return jacobian, kin.point_velocity(capsule, points), kin.point_drift(capsule, points)

    return {
        "kinematics_us": median_us(lambda: robot.kinematics(q, dq), number, repeats),
        "kinematics_and_derivatives_us": median_us(shield_step, number, repeats),
        "n_points": len(capsule),
    }


def bench_kinematics(seed: int, number: int, repeats: int) -> dict[str, dict[str, float]]:
    rng = np.random.default_rng(seed)
    return {name: time_robot(name, rng, number, repeats) for name in sorted(ROBOTS)}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=HelpFormatter)
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the random robot pose and human parts")
    parser.add_argument("--number", type=positive_int, default=2000, help="calls per timing repeat")
    parser.add_argument("--repeats", type=positive_int, default=15, help="timing repeats; the median is reported")
    parser.add_argument("--json", type=Path, help="write the headline numbers to this JSON file")
    args = parser.parse_args(argv)

    pairs = bench_pairs(args.seed, args.number, args.repeats)
    kinematics = bench_kinematics(args.seed, args.number, args.repeats)

    print(f"distance queries, median µs per full set of pairs ({args.repeats} × {args.number} calls)")
    print("(coal, mujoco: poses prebuilt; *_posed: poses rebuilt from the segments every call)")
    libs = ("numpy", "coal", "mujoco", "coal_posed", "mujoco_posed")
    print(f"{'pairs':<22}" + "".join(f"{lib:>14}" for lib in libs) + f"{'max |Δd| [m]':>14}")
    for name, r in pairs.items():
        times = "".join(
            f"{r[lib + '_us']:14.1f}" if lib == "numpy" else f"{r[lib + '_us']:7.1f} ({r[lib + '_over_numpy']:3.1f}×)"
            for lib in libs
        )
        print(f"{name:<22}{times}{r['max_disagreement_m']:14.1e}")
    print("(×: time relative to numpy)")
    print("\nrobot kinematics, median µs per call")
    print(f"{'robot':<16}{'kinematics':>12}{'+ capsules, J_c, ċ, H_c':>26}")
    for name, r in kinematics.items():
        label = f"{r['kinematics_and_derivatives_us']:.1f} ({r['n_points']} points)"
        print(f"{name:<16}{r['kinematics_us']:12.1f}{label:>26}")

    headline = {
        "seed": args.seed,
        "number": args.number,
        "repeats": args.repeats,
        "pairs": pairs,
        "kinematics": kinematics,
    }
    if args.json is not None:
        args.json.write_text(json.dumps(headline, indent=2) + "\n")
    return headline


if __name__ == "__main__":
    main()

"""Install check: this checkout's wheel, installed (not editable) into a fresh venv, runs from anywhere.

1. builds a wheel from a copy of the checkout (no stale ``build/`` of the tree gets in);
2. installs it with pip into a new virtual environment (``-c constraints/cpu-torch.txt``, pip's
   index and cache as configured: no other network);
3. makes the installed packages read-only and checks that they are;
4. with ``HOME``, ``MUJOCO_GL``, ``PYTHONPATH`` and any display unset, in an empty directory (as
   root, without the capabilities that let root write past permission bits), runs ``--help`` of
   every console command, ``rsis-demo`` (one episode per mode, with its video; a first numba
   compile, as the user cache directory is a fresh one under the work directory) and every Python
   example of README.md (extracted by ``tests/test_readme.py``);
5. installs the wheel with the floor MuJoCo of ``pyproject.toml`` (``mujoco>=X`` → ``mujoco==X``)
   into a second venv and makes, steps and renders every registered env with it;
6. installs the checkout editable (``pip install -e``, as ``make install``) into a third venv and
   checks that the scripts package resolves to the checkout's ``scripts/``.

A command of an optional extra (``rsis-train`` needs ``rl``) may fail only by a missing module of
that extra. Needs a checkout (README.md, tests/), so it runs from one::

    make check-wheel            # or: python scripts/check_wheel.py [--work DIR] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path
from typing import Any

from rsis_gym.cli import add_report_option

ROOT = Path(__file__).resolve().parents[1]
#: Modules the optional extras bring (pyproject's rl, bench, ray, mocap); a command may miss only these.
EXTRA_MODULES = ("stable_baselines3", "torch", "tensorboard", "scipy", "casadi", "ray", "pybvh")
DEMO_ARGS = ["--episodes", "1"]


#: Capabilities by which root writes and reads past permission bits; dropped to run as an ordinary user would.
OVERRIDES = "-dac_override,-dac_read_search,-fowner"


def _run(cmd: list[str], *, cwd: Path, env: dict | None = None, confined: bool = False, timeout: float = 1800,
         check: bool = True) -> subprocess.CompletedProcess:
    print(("(confined) $ " if confined else "$ ") + " ".join(cmd), flush=True)
    if confined and os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            raise SystemExit("running as root, the check needs setpriv (util-linux) to drop the capabilities "
                             "that let root write to the read-only install; install it or run as a user")
        cmd = ["setpriv", "--bounding-set", OVERRIDES, "--", *cmd]
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        raise SystemExit(f"failed (exit {proc.returncode}): {' '.join(cmd)}\n{proc.stdout[-4000:]}\n"
                         f"{proc.stderr[-4000:]}")
    return proc


def _copy_checkout(dest: Path) -> Path:
    skip = shutil.ignore_patterns(".git", ".venv", "build", "*.egg-info", "__pycache__", "results", "runs", "models")
    shutil.copytree(ROOT, dest, ignore=skip)
    return dest


def _make_read_only(path: Path) -> None:
    for directory, _, files in os.walk(path):
        for name in files:
            p = Path(directory, name)
            p.chmod(p.stat().st_mode & ~0o222)
        d = Path(directory)
        d.chmod(d.stat().st_mode & ~0o222)


#: Makes, steps and renders every registered env (run with the floor MuJoCo installed).
FLOOR_CHECK = """
import sys
import gymnasium as gym
import numpy as np
import rsis_gym  # before MuJoCo: it chooses MUJOCO_GL for a machine without a display
import mujoco

assert mujoco.__version__ == sys.argv[1], (mujoco.__version__, sys.argv[1])
for env_id in [*rsis_gym.ENV_IDS, *(i.replace("-v0", "Human-v0") for i in rsis_gym.ENV_IDS)]:
    env = gym.make(env_id, render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(5):
        env.step(env.action_space.sample())
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.std() > 0, (env_id, frame.shape)
    env.close()
print("mujoco", mujoco.__version__, "makes, steps and renders every env")
"""


def mujoco_floor(pyproject: Path) -> str:
    """The lowest MuJoCo version the project declares (``"mujoco>=X"`` in ``pyproject.toml``)."""
    import re

    match = re.search(r'"mujoco>=([0-9][0-9.]*)"', pyproject.read_text())
    if match is None:
        raise SystemExit(f"{pyproject} declares no 'mujoco>=X' floor")
    return match[1]


STEP_LABELS = {
    "build_wheel": "build the wheel",
    "create_venv": "create the venv",
    "install_wheel": "install the wheel and its dependencies",
    "demo": "`rsis-demo --episodes 1` (a first numba compile included)",
    "readme_examples": "the README's examples",
    "floor_venv": "create the floor-MuJoCo venv",
    "floor_install": "install the wheel with the floor MuJoCo",
    "mujoco_floor_envs": "make, step and render every env with the floor MuJoCo",
    "editable_venv": "create the editable venv",
    "editable_install": "editable install (`pip install -e --no-deps`)",
}


def report(summary: dict) -> str:
    """The Markdown table of a saved ``--json`` summary (docs/install.md)."""
    rows = ["| step | s |", "|---|---|"]
    rows += [f"| {STEP_LABELS.get(k, k)} | {v:.1f} |" for k, v in summary["seconds"].items()]
    rows += ["", f"MuJoCo floor {summary['mujoco_floor']}; {len(summary['commands'])} console commands; "
             f"{summary['readme_examples']} README examples; packages: {', '.join(summary['wheel_packages'])}."]
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--work", type=Path, default=None, help="working directory (default: a fresh temporary one, "
                    "removed afterwards)")
    ap.add_argument("--json", type=Path, default=None, help="write the steps' durations [s] here")
    add_report_option(ap, "a saved --json summary")
    args = ap.parse_args(argv)
    if args.report is not None:
        print(report(args.report))
        return 0
    work = Path(tempfile.mkdtemp(prefix="rsis-wheel-")) if args.work is None else args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    times: dict[str, float] = {}

    def step(name: str, *cmd: str, **kw) -> subprocess.CompletedProcess:
        start = time.perf_counter()
        proc = _run(list(cmd), **kw)
        times[name] = round(time.perf_counter() - start, 1)
        return proc

    try:
        src = _copy_checkout(work / "src")
        step("build_wheel", sys.executable, "-m", "pip", "wheel", "--no-deps", "--wheel-dir", str(work / "dist"),
             str(src), cwd=work)
        wheel = next((work / "dist").glob("rsis_gym-*.whl"))
        venv = work / "venv"
        step("create_venv", sys.executable, "-m", "venv", str(venv), cwd=work)
        py = venv / "bin" / "python"
        step("install_wheel", str(py), "-m", "pip", "install", "-c", str(ROOT / "constraints" / "cpu-torch.txt"),
             str(wheel), cwd=work)
        site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                         cwd=work).stdout.strip())
        with zipfile.ZipFile(wheel) as z:
            top = {n.split("/")[0] for n in z.namelist() if "/" in n and ".dist-info/" not in n}
        for package in sorted(top):
            _make_read_only(site / package)

        anywhere = work / "anywhere"
        anywhere.mkdir()
        # No HOME, MUJOCO_GL, DISPLAY. The user's cache directory (numba's, with HOME unset found through
        # the password database) goes under the work directory: every run compiles afresh, as on a new machine.
        env = {"PATH": f"{venv / 'bin'}:/usr/bin:/bin", "LANG": "C.UTF-8", "XDG_CACHE_HOME": str(work / "cache")}
        kw: dict[str, Any] = dict(cwd=anywhere, env=env, confined=True)
        probe = ("import pathlib, rsis_gym\ntry:\n"
                 "    (pathlib.Path(rsis_gym.__file__).parent / 'probe').write_text('')\n"
                 "except PermissionError:\n    print('read-only')")
        if _run([str(py), "-c", probe], **kw).stdout.strip() != "read-only":
            raise SystemExit(f"the installed package under {site} is writable; the check needs it read-only")

        listing = ("import importlib.metadata as m; "
                   "print(*(e.name for e in m.distribution('rsis-gym').entry_points if e.group == 'console_scripts'))")
        scripts = _run([str(py), "-c", listing], cwd=work).stdout.split()
        optional = []
        for command in scripts:
            proc = _run([str(venv / "bin" / command), "--help"], check=False, **kw)
            if proc.returncode != 0:
                missing = [m for m in EXTRA_MODULES if f"No module named '{m}'" in proc.stderr]
                if not missing:
                    raise SystemExit(f"{command} --help failed:\n{proc.stderr[-4000:]}")
                optional.append(f"{command} (needs {missing[0]})")
        demo = step("demo", str(venv / "bin" / "rsis-demo"), *DEMO_ARGS, **kw)
        print(demo.stdout[-3000:])
        for name in ("table.csv", "summary.json", "distance.png", "demo.mp4"):
            if not (anywhere / "results" / "demo" / name).is_file():
                raise SystemExit(f"rsis-demo wrote no results/demo/{name} in the working directory")

        sys.path.insert(0, str(ROOT / "tests"))
        from test_readme import BLOCKS  # the README's examples, as the test suite extracts them

        start = time.perf_counter()
        for i, block in enumerate(BLOCKS, 1):
            example = anywhere / f"readme_example_{i}.py"
            example.write_text(block)
            example.chmod(0o644)
            _run([str(py), str(example)], **kw)
        times["readme_examples"] = round(time.perf_counter() - start, 1)

        # A fresh venv: installing the older MuJoCo over the newer one leaves the newer one's plugins behind.
        floor = mujoco_floor(src / "pyproject.toml")
        floor_venv = work / "venv-floor"
        step("floor_venv", sys.executable, "-m", "venv", str(floor_venv), cwd=work)
        floor_py = floor_venv / "bin" / "python"
        step("floor_install", str(floor_py), "-m", "pip", "install", "-c", str(ROOT / "constraints" / "cpu-torch.txt"),
             str(wheel), f"mujoco=={floor}", cwd=work)
        floor_check = anywhere / "mujoco_floor.py"
        floor_check.write_text(FLOOR_CHECK)
        floor_check.chmod(0o644)
        floor_env = {**env, "PATH": f"{floor_venv / 'bin'}:/usr/bin:/bin"}
        start = time.perf_counter()
        print(_run([str(floor_py), str(floor_check), floor], cwd=anywhere, env=floor_env, confined=True).stdout.strip())
        times["mujoco_floor_envs"] = round(time.perf_counter() - start, 1)

        editable = work / "venv-editable"
        step("editable_venv", sys.executable, "-m", "venv", str(editable), cwd=work)
        step("editable_install", str(editable / "bin" / "python"), "-m", "pip", "install", "--no-deps", "-e", str(src),
             cwd=work)
        where = _run([str(editable / "bin" / "python"), "-c",
                      "import rsis_gym_scripts; print(rsis_gym_scripts.__file__)"], cwd=anywhere).stdout.strip()
        if Path(where) != src / "scripts" / "__init__.py":
            raise SystemExit(f"the editable install resolves rsis_gym_scripts to {where}, not {src / 'scripts'}")
    finally:
        if args.work is None:
            subprocess.run(["chmod", "-R", "u+w", str(work)], check=False)
            shutil.rmtree(work, ignore_errors=True)
    summary = {"seconds": times, "wheel_packages": sorted(top), "readme_examples": len(BLOCKS), "mujoco_floor": floor,
               "commands": scripts, "commands_needing_an_extra": optional}
    print(json.dumps(summary, indent=2))
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Test-wide settings: headless rendering, non-interactive plots, import paths for helpers; the scripts."""

import importlib
import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, ROOT / "tests"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))


@pytest.fixture(scope="session")
def script():
    """``script("evaluate")``: the checkout's ``scripts/evaluate.py`` as the module ``scripts.evaluate``.

    Imported by name (not loaded by path), so pickled NamedTuples and dataclasses of a script resolve
    their module, and every test file shares one copy.
    """

    def load(name: str):
        return importlib.import_module(f"scripts.{name}")

    return load


@pytest.fixture(scope="session")
def planar():
    """The paper's planar 2-link arm (controller-side model)."""
    from rsis_gym.robot import RobotModel

    return RobotModel.load("planar2link")


@pytest.fixture(scope="session")
def arm():
    """The 6-DOF LR Mate 200iD/7L-like arm (controller-side model)."""
    from rsis_gym.robot import RobotModel

    return RobotModel.load("lrmate200id7l")

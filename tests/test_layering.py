"""The packages depend one way (docs/design.md, "Layering"): rsis_gym ← shields, agents ← planners.

Each package is imported in a fresh interpreter, and what it pulled in is checked; every module's
imports are parsed and checked against the layers.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROJECT = ("rsis_gym", "shields", "agents", "planners")
#: Which project packages each one may import.
ALLOWED = {
    "rsis_gym": {"rsis_gym"},
    "shields": {"rsis_gym", "shields"},
    "agents": {"rsis_gym", "agents"},
    "planners": {"rsis_gym", "shields", "agents", "planners"},
}
THIRD_PARTY = ("gymnasium", "pettingzoo", "mujoco")
#: What ``import <package>`` loads, of the project and of THIRD_PARTY. shields needs the robot
#: model (MuJoCo parses its MJCF) but neither Gymnasium nor PettingZoo; agents' base class reads the
#: core's HumanSpec (the PettingZoo core); planners, like shields, runs on the controller side.
EXPECTED = {
    "rsis_gym": {"rsis_gym"},
    "shields": {"rsis_gym", "shields", "mujoco"},
    "agents": {"rsis_gym", "agents", "gymnasium", "pettingzoo", "mujoco"},
    "planners": {"rsis_gym", "shields", "planners", "mujoco"},
}


def _fresh(code: str) -> dict:
    """Run ``code`` in a new interpreter (this one's, this worktree first); it prints one JSON value."""
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "MUJOCO_GL": "egl"}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("package", PROJECT)
def test_importing_a_package_pulls_in_only_its_layers(package):
    loaded = _fresh(f"import json, sys; import {package}; print(json.dumps(sorted(sys.modules)))")
    tops = {name.split(".")[0] for name in loaded}
    assert tops & set(PROJECT + THIRD_PARTY) == EXPECTED[package]
    if package == "shields":
        assert not {"rsis_gym.envs", "rsis_gym.core"} & set(loaded)


@pytest.mark.parametrize("imports", [
    "import rsis_gym; import gymnasium as gym",
    "import gymnasium as gym; import rsis_gym",
    "import rsis_gym; from gymnasium.spaces import Box; import gymnasium as gym",  # a submodule first
    "import rsis_gym, importlib.util; importlib.util.find_spec('gymnasium'); import gymnasium as gym",  # a probe
])
def test_the_ids_are_registered_whichever_is_imported_first(imports):
    out = _fresh(f"""import json; {imports}
env = gym.make("rsis/PlanarReach-v0")
from rsis_gym import RobotEnv, HumanBounds
print(json.dumps([sorted(k for k in gym.registry if k.startswith("rsis/")), type(env.unwrapped) is RobotEnv,
                  HumanBounds.__module__]))""")
    ids, is_robot_env, bounds_module = out
    assert ids == sorted(["rsis/PlanarReach-v0", "rsis/NeutralHold-v0", "rsis/PickPlace-v0", "rsis/PlanarReachHuman-v0",
                          "rsis/NeutralHoldHuman-v0", "rsis/PickPlaceHuman-v0"])
    assert is_robot_env and bounds_module == "rsis_gym.state"


def test_a_lazy_name_that_does_not_exist_is_an_attribute_error():
    import rsis_gym
    import shields

    with pytest.raises(AttributeError, match="no attribute 'Robot'"):
        rsis_gym.Robot  # noqa: B018
    with pytest.raises(AttributeError, match="no attribute 'SafeSetShields'"):
        shields.SafeSetShields  # noqa: B018
    assert "RobotEnv" in dir(rsis_gym)


def _imports(tree: ast.Module) -> list[tuple[str, int]]:
    """Absolute imports anywhere in the module, in functions too (``if TYPE_CHECKING:`` blocks excluded)."""
    found: list[tuple[str, int]] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.extend((alias.name, node.lineno) for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.module, node.lineno))
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def test_no_module_imports_a_higher_package():
    """Not at module level, and not in a function either (a deferred import up is still a cycle)."""
    wrong = []
    for package, allowed in ALLOWED.items():
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text(), filename=str(path))
            for name, line in _imports(tree):
                top = name.split(".")[0]
                if top in PROJECT and top not in allowed:
                    wrong.append(f"{path.relative_to(ROOT)}:{line} imports {name}")
    assert not wrong, "\n".join(wrong)


def test_the_static_check_sees_a_violation():
    tree = ast.parse("import numpy\nfrom agents import x\nif TYPE_CHECKING:\n    import planners\n"
                     "try:\n    import shields.core\nexcept ImportError:\n    pass\ndef f():\n    import planners\n")
    assert _imports(tree) == [("numpy", 1), ("agents", 2), ("shields.core", 6), ("planners", 10)]

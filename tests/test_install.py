"""Installation: the wheel holds every package, each console command runs a script's main, and (slow) a
fresh non-editable install runs the demo and the README's examples from any directory (scripts/check_wheel.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: pytest depends on tomli there
    import tomli as tomllib

from scripts import commands

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
#: Scripts without a console command: maintainer tools that need a checkout or a package outside the extras.
CHECKOUT_ONLY = {"record_human": "rewrites agents/data/ of the checkout", "check_wheel": "installs the checkout",
                 "bench_distance": "needs coal, which no extra installs",
                 "docs_tables": "rewrites docs/ of the checkout",
                 "rl_table": "keeps the records behind docs/rl.md",
                 "bench_import": "measures the checkout's packages as they import (no command needed)"}


def test_every_package_directory_is_in_the_wheel():
    setuptools = PYPROJECT["tool"]["setuptools"]
    on_disk = {".".join(p.parent.relative_to(ROOT).parts) for top in ("rsis_gym", "shields", "planners", "agents")
               for p in (ROOT / top).rglob("__init__.py")}
    assert set(setuptools["packages"]) == on_disk | {"rsis_gym_scripts"}
    assert setuptools["package-dir"] == {"rsis_gym_scripts": "scripts"}


def test_every_console_command_runs_a_scripts_main_and_every_script_has_one_or_a_reason():
    entry_points = PYPROJECT["project"]["scripts"]
    for command, target in entry_points.items():
        module, name = target.split(":")
        assert module == "rsis_gym_scripts.commands" and command == "rsis-" + name.replace("_", "-"), (command, target)
        assert callable(getattr(commands, name)) and (ROOT / "scripts" / f"{name}.py").is_file(), target
    with_main = {p.stem for p in (ROOT / "scripts").glob("*.py") if "\ndef main(" in p.read_text()}
    assert with_main == {t.split(":")[1] for t in entry_points.values()} | set(CHECKOUT_ONLY)


@pytest.mark.parametrize(("returned", "status"), [(None, 0), ({"summary": 1}, 0), ([], 0), (0, 0), (3, 3), (True, 0)])
def test_a_command_exits_with_mains_int_and_0_for_anything_else(returned, status, script, monkeypatch):
    monkeypatch.setattr(script("stress_shield"), "main", lambda argv=None: returned)
    assert commands.stress_shield() == status  # console_scripts pass it to sys.exit: a dict would print, exit 1


def test_a_command_passes_the_command_line_to_main(monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["rsis-stress-shield", "--episodes", "0"])
    with pytest.raises(SystemExit) as exc:
        commands.stress_shield()
    assert exc.value.code == 2 and "argument --episodes: expected a positive integer" in capsys.readouterr().err


@pytest.mark.slow
def test_a_fresh_wheel_install_runs_the_demo_and_the_readme_from_anywhere(tmp_path):
    """scripts/check_wheel.py: ~10 min (a venv from the package index, a first numba compile, the demo)."""
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "check_wheel.py"), "--json", str(tmp_path / "s.json")],
                          capture_output=True, text=True, timeout=3600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]

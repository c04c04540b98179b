"""The console commands (pyproject.toml's ``[project.scripts]``): one function per script, named after it.

Each imports its script only when run (so ``bench_planners`` can still set its thread variables
before NumPy loads) and turns what ``main`` returns into an exit status: an ``int`` is the status,
anything else (a summary dict, ``None``) means success (``sys.exit`` would print a dict and exit 1).
They live apart from the package's ``__init__``, where importing a script would replace its function.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable


def _command(name: str) -> Callable[[], int]:
    def run() -> int:
        result = importlib.import_module(f"{__package__}.{name}").main()
        return result if isinstance(result, int) and not isinstance(result, bool) else 0

    run.__name__ = run.__qualname__ = name
    run.__doc__ = f"The console command of scripts/{name}.py."
    return run


demo = _command("demo")
evaluate = _command("evaluate")
evaluate_rsis = _command("evaluate_rsis")
train = _command("train")
train_human = _command("train_human")
red_team = _command("red_team")
reproduce_neutral_hold = _command("reproduce_neutral_hold")
bench_shield = _command("bench_shield")
bench_env = _command("bench_env")
bench_planners = _command("bench_planners")
stress_shield = _command("stress_shield")
feasibility_sweep = _command("feasibility_sweep")
plot_training = _command("plot_training")
teleop = _command("teleop")
import_bvh = _command("import_bvh")

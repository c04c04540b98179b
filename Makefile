# Targets people and CI both call. Without an active virtual environment, a local .venv is
# created and the project installed into it (editable, with the rl, bench, dev, ray and mocap extras).
# CONSTRAINTS pins the CPU build of torch (constraints/cpu-torch.txt); `make install CONSTRAINTS=`
# installs without it.
PYTHON ?= python3
CONSTRAINTS ?= constraints/cpu-torch.txt
ifdef VIRTUAL_ENV
  VENV := $(VIRTUAL_ENV)
else
  VENV := .venv
endif
PY := $(VENV)/bin/python
STAMP := $(VENV)/.rsis-installed

.PHONY: install demo test test-slow lint bench check-wheel clean

$(STAMP): pyproject.toml $(CONSTRAINTS)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip
	$(PY) -m pip install $(if $(CONSTRAINTS),-c $(CONSTRAINTS)) -e '.[rl,bench,dev,ray,mocap]'
	@touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	MPLBACKEND=Agg $(PY) scripts/demo.py

test: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} MPLBACKEND=Agg $(PY) -m pytest -q

test-slow: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} MPLBACKEND=Agg $(PY) -m pytest -q -m slow

lint: $(STAMP)
	$(PY) -m ruff check rsis_gym shields planners agents scripts tests
	$(PY) -m mypy

bench: $(STAMP)
	$(PY) scripts/bench_env.py
	$(PY) scripts/bench_shield.py
	$(PY) scripts/bench_planners.py

# A wheel of this checkout in a fresh venv (not editable), read-only, HOME unset, from an empty
# directory: every command's --help, rsis-demo and the README's examples (scripts/check_wheel.py).
check-wheel: $(STAMP)
	$(PY) scripts/check_wheel.py

clean:
	rm -rf .venv results .pytest_cache build *.egg-info

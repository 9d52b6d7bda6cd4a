# safemotion: every target creates .venv/ from pyproject.toml when it is missing or stale.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
DEMO_SCENARIO := scenarios/pick_place_iiwa.yaml
DEMO_OUT := results/pick_place_iiwa

.PHONY: demo test bench lint venv clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

# Until the comparison lands, the demo shows the kernel: the safety curves and the reflected
# mass over the self-motion at the critical pick pose (paper 1, Fig. 1 and Fig. 2b).
demo: $(STAMP)
	$(VENV)/bin/safemotion check $(DEMO_SCENARIO)
	$(VENV)/bin/safemotion curves --scenario $(DEMO_SCENARIO) --curve sphere_surrogate --curve iso_force:hand_fingers --out $(DEMO_OUT)/curves.png
	$(VENV)/bin/safemotion massmap $(DEMO_SCENARIO) --waypoint 1 --out $(DEMO_OUT)/massmap_1.png
	$(VENV)/bin/safemotion massmap $(DEMO_SCENARIO) --waypoint 2 --direction 0,0,-1 --out $(DEMO_OUT)/massmap_2.png

test: $(STAMP)
	$(PY) -m pytest

bench: $(STAMP)
	$(PY) bench/bench_kernel.py

lint: $(STAMP)
	$(VENV)/bin/ruff check safemotion planner qpctrl tests bench
	$(VENV)/bin/ruff format --check safemotion planner qpctrl tests bench
	$(VENV)/bin/mypy

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache bench/out

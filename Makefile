# safemotion: every target creates .venv/ from pyproject.toml when it is missing or stale.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
DEMO_SCENARIO := scenarios/pick_place_iiwa.yaml
DEMO_OUT := results/demo/pick_place_iiwa
DEMO_PLANS := results/pick_place_iiwa

SCENARIOS := $(sort $(wildcard scenarios/*.yaml))

.PHONY: demo results readme claims studies test bench lint docs venv clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev,docs]"
	touch $(STAMP)

# The demo: every controller on the pick-and-place of paper 1, report in results/demo/ (git-ignored:
# the committed results/pick_place_iiwa/ stays as it is); the committed plans are reused when
# the scenario file and the planner code match (else solved again).
demo: $(STAMP)
	mkdir -p $(DEMO_OUT)
	cp -n $(DEMO_PLANS)/plan_*.npz $(DEMO_OUT)/ 2>/dev/null || true
	$(VENV)/bin/safemotion compare $(DEMO_SCENARIO) --out $(DEMO_OUT)

# Regenerate the committed reference outputs of every shipped scenario (report.md, metrics.json,
# metrics.csv, figures; Logs and Plans are written too but not committed).
results: $(STAMP)
	@for f in $(SCENARIOS); do echo "== $$f"; $(VENV)/bin/safemotion compare $$f || exit 1; done
	$(PY) -m safemotion_app.readme

# Rewrite the README's generated results sections from results/*/metrics.json
readme: $(STAMP)
	$(PY) -m safemotion_app.readme

# Check the papers' claims (results/claims/claims.md and claims.json; claims 4-5 read the
# committed results/*/metrics.json, the others are computed live, about a minute in all)
claims: $(STAMP)
	$(VENV)/bin/safemotion reproduce

# Run the shipped parameter studies on Dask (results/<study>/: records, table, figures,
# report.md), one worker per core as the committed ones were made; about a quarter of an hour
# on a 2-core machine (docs: Studies). Resumable.
STUDIES := $(sort $(wildcard studies/*.yaml))
studies: $(STAMP)
	@for f in $(STUDIES); do echo "== $$f"; $(VENV)/bin/safemotion sweep $$f || exit 1; done

# Two pytest workers (the CI machine's cores), one test file per worker at a time, so that a
# module's fixtures are built once; TEST_WORKERS=0 runs in one process.
TEST_WORKERS ?= 2
test: $(STAMP)
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile

bench: $(STAMP)
	@for b in bench/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

# The documentation site into site/ (mkdocs-material + mkdocstrings; --strict: a broken link or
# reference fails the build). The CLI and scenario references, the results and benchmark pages
# are generated at build time (safemotion_app/docsite.py); needs no network.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(PY) -m mkdocs build --strict --site-dir site

lint: $(STAMP)
	$(VENV)/bin/ruff check safemotion safemotion_app planner qpctrl tests bench
	$(VENV)/bin/ruff format --check safemotion safemotion_app planner qpctrl tests bench
	$(VENV)/bin/mypy

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache bench/out site

# Two commands: `make reproduce` (every table and figure, paper profile) and
# `make test` (unit tests + every notebook under the smoke profile with nbval).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv test unit nbval reproduce verify status bench clean

venv: $(STAMP)

# (Re)create the virtual environment whenever the lock or the package metadata changes.
$(STAMP): environment.lock pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r environment.lock
	$(PY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

unit: venv
	$(PY) -m pytest -q tests

# Notebooks run in order under the smoke profile, writing into throw-away folders so
# that committed paper_results/ and figures/ are never overwritten.
nbval: venv
	@tmp=$$(mktemp -d); \
	SGLIB_PROFILE=smoke SGLIB_RESULTS=$$tmp/results SGLIB_FIGURES=$$tmp/figures \
	$(PY) -m pytest -q -p no:cacheprovider --nbval-lax --nbval-current-env --nbval-cell-timeout=600 notebooks; \
	status=$$?; rm -rf $$tmp; exit $$status

test: unit nbval

# `make reproduce FORCE=1` retrains even where cached runs exist.
reproduce: venv
	$(VENV)/bin/sglib reproduce --profile paper $(if $(FORCE),--force)

# Retrain the five paper runs in a temporary folder; compare predictions and F1 table byte for byte.
verify: venv
	$(VENV)/bin/sglib verify --profile paper

status: venv
	$(VENV)/bin/sglib status

bench: venv
	$(PY) benchmarks/run.py

clean:
	rm -rf $(VENV) build .pytest_cache

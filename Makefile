# Two commands: `make reproduce` (every table and figure, paper profile) and
# `make test` (unit tests + every notebook under the smoke profile with nbval).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv lint test unit nbval reproduce verify noise-floor status bench docs clean site site-check site-smoke

venv: $(STAMP)

# (Re)create the virtual environment whenever the lock or the package metadata changes.
$(STAMP): environment.lock pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r environment.lock
	$(PY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

# ruff (pyproject.toml, [tool.ruff]): lint and check the formatting of everything.
lint: venv
	$(VENV)/bin/ruff check sglib tests benchmarks
	$(VENV)/bin/ruff format --check sglib tests benchmarks

unit: venv
	$(PY) -m pytest -q tests

# Notebooks run in order under the smoke profile, writing into throw-away folders so
# that committed paper_results/ and figures/ are never overwritten (--nbval-lax: their committed
# paper outputs are not compared, only cells marked # NBVAL_CHECK_OUTPUT, of which there are none); then the site is built
# from the notebooks and that run's figures and checked for broken links and missing figures.
nbval: venv
	@tmp=$$(mktemp -d); \
	export SGLIB_PROFILE=smoke SGLIB_RESULTS=$$tmp/results SGLIB_FIGURES=$$tmp/figures SGLIB_BUILD=$$tmp/build; \
	$(PY) -m pytest -q -p no:cacheprovider --nbval-lax --nbval-current-env --nbval-cell-timeout=600 notebooks && \
	$(PY) -m sglib.site build --out $$tmp/site --notebooks notebooks && \
	$(PY) -m sglib.site check $$tmp/site; \
	status=$$?; rm -rf $$tmp; exit $$status

test: lint unit nbval

# `make reproduce FORCE=1` retrains even where cached runs exist. Writes each executed notebook
# back into notebooks/ with its outputs (sglib.executed), deterministically: a rerun changes no file.
reproduce: venv
	$(VENV)/bin/sglib reproduce --profile paper $(if $(FORCE),--force)

# Retrain the five paper runs in a temporary folder; compare each run's F1 with the committed
# one (within the committed seed spread; `sglib verify --exact`: byte for byte).
verify: venv
	$(VENV)/bin/sglib verify --profile paper

# The same retrain on torch's default (non-vectorised) kernels: its F1 deltas are the noise
# floor of the decision rule (docs/statistics.md).
noise-floor: venv
	ATEN_CPU_CAPABILITY=default $(VENV)/bin/sglib verify --profile paper --json benchmarks/noise_floor.json

status: venv
	$(VENV)/bin/sglib status

bench: venv
	$(PY) benchmarks/run.py --profile paper --output benchmarks/results.json

# docs/results.md from the committed tables and benchmarks (sglib.report.summary) and docs/claims.md, the ledger of
# the paper's claims (sglib.report.ledger); run it after `make reproduce` or `make bench`. tests/test_docs.py and
# tests/test_ledger.py fail while a page is stale.
docs: venv
	$(PY) -m sglib.report.summary --out docs/results.md
	$(PY) -m sglib.report.ledger --out docs/claims.md

# The companion as a static site (sglib/site.py, docs/site/conf.py): the executed notebooks
# of the last `sglib reproduce` run (the newest build/notebooks/<label>/ when it holds every
# notebook; a partial run, such as `--only 07_umap`, is named and the committed notebooks/ are
# used instead; NOTEBOOKS=DIR must hold every one), README as landing page, rendered into
# $(SITE); Sphinx -W -n, then the link check.
SITE ?= build/site
site: venv
	$(PY) -m sglib.site build --out $(SITE) $(if $(NOTEBOOKS),--notebooks $(NOTEBOOKS))

# Fails on a broken internal link or a missing figure in a built site.
site-check: venv
	$(PY) -m sglib.site check $(SITE)

# The site with every notebook's outputs from a smoke reproduce (a second execution of the
# notebooks, so not part of `make test`, whose nbval step builds the site from the committed
# notebooks, with the paper run's outputs).
site-smoke: venv
	@tmp=$$(mktemp -d); \
	export SGLIB_PROFILE=smoke SGLIB_RESULTS=$$tmp/results SGLIB_FIGURES=$$tmp/figures SGLIB_BUILD=$$tmp/build; \
	$(VENV)/bin/sglib reproduce --profile smoke --cell-timeout 600 && \
	$(PY) -m sglib.site build --out $$tmp/site --notebooks $$tmp/build/notebooks/smoke && \
	$(PY) -m sglib.site check $$tmp/site; \
	status=$$?; rm -rf $$tmp; exit $$status

clean:
	rm -rf $(VENV) build .pytest_cache

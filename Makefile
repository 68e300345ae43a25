# Two commands on a fresh clone: `make run` (the seed's scenarios, side by side) and `make test`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: run test test-oldest test-browser lint bench bench-physics bench-mpc bench-record \
	bench-campaign bench-freeflyer bench-failures bench-coverage bench-requirements bench-startup \
	bench-tune figures docs clean

# The stamp re-installs when pyproject.toml changes.
$(VENV)/.installed: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,dask]'
	touch $@

# What the controllers do (side by side), then whether the report's claims hold (verdicts).
# A FAIL verdict (exit 1: the seed's MPC fails the steady-breeze check, by design) is a finding
# that `make run` prints, not an error of it; bad input (exit 2) still stops it.
run: $(VENV)/.installed
	$(PY) -m harness compare lqr-nominal lqr-wind mpc-wind
	$(PY) -m harness validate --quiet || test $$? -eq 1

lint: $(VENV)/.installed
	$(PY) -m ruff check .

# pytest-xdist runs the tests on every core: most of them wait on worker pools, subprocesses
# and sleeps, and one process left the second core idle (124 s alone, 87 s on two, quiet).
test: lint
	$(PY) -m pytest -n auto

# The suite once more on the oldest versions the pins admit (.ci/oldest.txt, the lower bounds
# of pyproject.toml), in a venv of its own: .ci/run runs both ends.
OLDEST ?= .venv-oldest
$(OLDEST)/.installed: pyproject.toml .ci/oldest.txt
	test -x $(OLDEST)/bin/python || $(PYTHON) -m venv $(OLDEST)
	$(OLDEST)/bin/python -m pip install --quiet --upgrade pip
	$(OLDEST)/bin/python -m pip install --quiet -c .ci/oldest.txt -e '.[test,dask]'
	touch $@

test-oldest: $(OLDEST)/.installed
	$(OLDEST)/bin/python -m pytest -n auto

# The report and Rerun's web viewer in a real headless Chromium (Debian's chromium package,
# driven by playwright: pip install -e '.[browser]'); ~1-2 min, so not part of `make test`.
# Without chromium or playwright the tests skip, saying which is missing.
$(VENV)/.browser: $(VENV)/.installed
	$(PY) -m pip install --quiet -e '.[test,dask,browser]'
	touch $@

test-browser: $(VENV)/.browser
	$(PY) -m pytest -m browser

bench-physics: $(VENV)/.installed
	$(PY) benchmarks/physics.py

bench-mpc: $(VENV)/.installed
	$(PY) benchmarks/mpc.py

bench-record: $(VENV)/.installed
	$(PY) benchmarks/record.py

# 1000 mpc-wind episodes on MuJoCo with 2 workers against the bare physics floor, and the
# peak memory of a 10 000-episode campaign (a few minutes).
bench-campaign: $(VENV)/.installed
	$(PY) benchmarks/campaign.py

# The free-flyer: SCvx, its MPC's and PD's per-call time, and a 300-episode ff-wind campaign
# against the physics floor and its episodes' own (~5 min).
bench-freeflyer: $(VENV)/.installed
	$(PY) benchmarks/freeflyer_mpc.py
	$(PY) benchmarks/freeflyer_campaign.py

# Failure search against exact answers and a 4e5-episode Monte Carlo campaign (~15 min).
bench-failures: $(VENV)/.installed
	$(PY) benchmarks/failures.py

# How often estimate's 95 % interval covers an exact probability, per method, budget, radius.
bench-coverage: $(VENV)/.installed
	$(PY) benchmarks/estimate_coverage.py

bench-requirements: $(VENV)/.installed
	$(PY) benchmarks/requirements.py

# Whole CLI processes: list, show and --help (<= 0.3 s) and a 2-episode campaign's fixed cost
# (~1-2 min); AGAINST=DIR runs another checkout beside this one.
bench-startup: $(VENV)/.installed
	$(PY) benchmarks/startup.py --phases $(if $(AGAINST),--against $(AGAINST))

# The seed's MPC tuned on mpc-wind (<= 150 trials on MuJoCo), then the tuned weights against
# the seed's on 200 fresh seeds, paired (~10-20 min on 2 cores).
bench-tune: $(VENV)/.installed
	nice $(PY) benchmarks/tune.py

bench: bench-physics bench-mpc bench-record bench-campaign bench-freeflyer bench-failures \
	bench-coverage bench-requirements bench-startup bench-tune

# The README's pictures of the seed's Figs. 1-3, made by the harness itself.
figures: $(VENV)/.installed
	for s in lqr-nominal lqr-wind mpc-wind; do \
	  $(PY) -m harness run $$s --no-record --png docs/figures > /dev/null || exit 1; done

# The documentation site (MkDocs Material, mkdocs.yml) into site/; --strict: a warning (a
# broken link, a docstring mkdocstrings cannot read) fails it. The command reference is
# generated from the parser (harness/commands/arguments.py) at every build (docs/hooks/cli_reference.py).
$(VENV)/.docs: $(VENV)/.installed
	$(PY) -m pip install --quiet -e '.[test,dask,docs]'
	touch $@

docs: $(VENV)/.docs
	NO_MKDOCS_2_WARNING=1 $(PY) -m mkdocs build --strict

clean:
	rm -rf $(VENV) *.egg-info .pytest_cache .ruff_cache site

# The two ways in: `make run` (the project's main job) and `make test` (the whole suite).
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# BenchMARL 1.5 pins torchrl < 0.12, older than the test extra's: its own env (docs/benchmarl.md).
BENCHMARL_VENV ?= .venv-benchmarl
BENCHMARL_STAMP := $(BENCHMARL_VENV)/.installed

.PHONY: run test bench clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# CPU build of torch from the local wheel before the rl extra, so pip does not fetch a CUDA build.
	$(PY) -m pip install --quiet torch==2.13.0
	# The render extra is pygame-ce; a pygame left from before would share its files: remove it first.
	$(PY) -m pip uninstall --quiet --yes pygame 2>/dev/null || true
	$(PY) -m pip install --quiet -e ".[all]"
	touch $(STAMP)

$(BENCHMARL_STAMP): pyproject.toml
	python3 -m venv $(BENCHMARL_VENV)
	$(BENCHMARL_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(BENCHMARL_VENV)/bin/python -m pip install --quiet torch==2.13.0
	# torch pinned again beside the extra: BenchMARL's torchvision would otherwise bring a newer torch (PyPI's: CUDA).
	$(BENCHMARL_VENV)/bin/python -m pip install --quiet torch==2.13.0 -e ".[benchmarl]" "pytest>=7"
	touch $(BENCHMARL_STAMP)

run: $(STAMP)
	$(VENV)/bin/coopfdi reproduce --out runs/reproduce

test: $(STAMP) $(BENCHMARL_STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/lint-imports
	COOPFDI_BENCHMARL_VENV=$(abspath $(BENCHMARL_VENV)) $(PY) -m pytest -n 2 -q

# MPE2 is the reference the bench compares against (from 1.2 its simple_spread is v4; 1.1 had v3);
# its pygame-ce is our render extra's, so it installs beside the project as it is.
bench: $(STAMP)
	$(PY) -m pip install --quiet "mpe2>=1.1"
	$(PY) benchmarks/throughput.py

clean:
	rm -rf $(VENV) $(BENCHMARL_VENV) runs build *.egg-info

# The two commands of the README:
#   make demo   set up .venv and run the main job (writes runs/demo/...)
#   make test   set up .venv and run the test suite
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed


.PHONY: demo demo-quick test lint bench setup browser clean docs notebooks

setup: $(STAMP)

# torch is pinned to the CPU build first: a bare "torch" requirement would pull a multi-GB CUDA build.
# pyfuzzylite (GPL, tests only) declares numpy<2 but runs on numpy 2: installed without its deps.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e '.[dev,docs]'
	$(PY) -m pip install --quiet --no-deps 'pyfuzzylite==8.0.6'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/xfuzzy demo --out runs/demo

demo-quick: $(STAMP)
	$(VENV)/bin/xfuzzy demo --quick --out runs/demo-quick

# The report tests drive Debian's chromium through playwright (never a downloaded browser).
browser:
	@command -v chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; } || \
	  echo "make: chromium not installed: the browser tests will be skipped"

test: $(STAMP) browser
	$(PY) -m pytest -q --durations=15

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

# Every benchmark of benchmarks/ (benchmarks/README.md); bench_ppo.py only where stable-baselines3 imports
# (the rl extra: pip install -e '.[rl]').
bench: $(STAMP)
	$(PY) benchmarks/bench_sim.py
	$(PY) benchmarks/bench_scaling.py
	$(PY) benchmarks/bench_camera.py
	$(PY) benchmarks/bench_cnn.py
	$(PY) benchmarks/bench_fnn.py
	$(PY) benchmarks/bench_hybrid.py
	$(PY) benchmarks/bench_explain.py
	$(PY) benchmarks/bench_explore.py
	$(PY) benchmarks/bench_counterfactual.py
	$(PY) benchmarks/bench_uncertainty.py
	$(PY) benchmarks/bench_teacher.py
	$(PY) benchmarks/bench_optimizers_zdt.py
	$(PY) benchmarks/bench_paper_scale.py
	@if $(PY) -c "import stable_baselines3" 2>/dev/null; then $(PY) benchmarks/bench_ppo.py; \
	else echo "make bench: bench_ppo.py skipped (stable-baselines3 not installed: pip install -e '.[rl]')"; fi

# Each tutorial as an executed notebook in runs/notebooks (small mode; XFUZZY_NOTEBOOKS_FULL=1 for full sizes).
notebooks: $(STAMP)
	$(PY) tools/notebooks.py --out runs/notebooks

# The documentation site in runs/docs/site (open runs/docs/site/index.html), built with warnings as errors.
docs: notebooks
	$(PY) tools/build_docs.py --notebooks runs/notebooks

clean:
	rm -rf $(VENV) runs .pytest_cache .mypy_cache .ruff_cache

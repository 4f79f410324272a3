# Everything a fresh machine needs: `make test` and `make demo` create .venv and install into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# The CPU build of torch: installed first, so that no requirement pulls a CUDA build of several GB.
TORCH_SPEC ?= torch==2.13.0

.PHONY: install dev test test-fast lint format demo docs benchmark benchmark-report reference-terms tuners clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: $(BIN)/python pyproject.toml
	$(BIN)/pip install --quiet "$(TORCH_SPEC)"
	$(BIN)/pip install --quiet -e ".[extra]"
	touch $@

$(VENV)/.installed-dev: $(VENV)/.installed pyproject.toml
	$(BIN)/pip install --quiet -e ".[extra,tests]"
	touch $@

# MuJoCo and Box2D, for the suite's tasks
$(VENV)/.installed-benchmark: $(VENV)/.installed-dev pyproject.toml
	$(BIN)/pip install --quiet -e ".[extra,tests,benchmark]"
	touch $@

$(VENV)/.installed-docs: $(VENV)/.installed pyproject.toml
	$(BIN)/pip install --quiet -e ".[extra,zoo,docs]"
	touch $@

install: $(VENV)/.installed

dev: $(VENV)/.installed-dev

test: dev
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -q -n 2 --durations=10

test-fast: dev
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -q -n 2 -m "not slow"

lint: dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: dev
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

demo: install
	OMP_NUM_THREADS=1 $(BIN)/python examples/mountain_car_demo.py

# The documentation site, in docs/_build/html: any Sphinx warning fails the build.
docs: $(VENV)/.installed-docs
	$(BIN)/sphinx-build -W --keep-going -q -b html docs docs/_build/html

# The suite of docs/benchmark.md on local processes: the five with the recipe at SEEDS seeds, the paper's four
# at one, SB3's SAC and PPO for the wall-clock curves, then the report. Resumable: finished runs are skipped.
SEEDS ?= 3
WORKERS ?= 2
SUITE := OMP_NUM_THREADS=1 $(BIN)/python -m sb3_tocla.zoo.comparison --suite --output results/benchmark
benchmark: $(VENV)/.installed-benchmark
	$(SUITE) --algos ac cacla fac tocla stream_ac --seeds $(SEEDS) --workers $(WORKERS)
	$(SUITE) --algos ac_paper cacla_paper fac_paper tocla_paper --seeds 1 --workers $(WORKERS)
	$(SUITE) --wall-clock --seeds $(SEEDS) --workers $(WORKERS)
	$(MAKE) benchmark-report

# the suite's report from the finished runs in results/benchmark, its headline table copied into the README
benchmark-report: dev
	$(BIN)/python -m sb3_tocla.zoo.comparison --suite --output results/benchmark --report-only
	$(BIN)/python -c "import pathlib; readme = pathlib.Path('README.md'); text = readme.read_text(); \
	begin, end = '<!-- headline: results/benchmark/headline.md -->\n', '<!-- /headline -->'; \
	table = pathlib.Path('results/benchmark/headline.md').read_text(); \
	readme.write_text(text[: text.index(begin) + len(begin)] + table + text[text.index(end) :])"

# StreamAC on stream AC(lambda)'s terms (docs/benchmark.md): the v4 tasks at 2M steps as we run them, then with
# the reference's raw time feature and sparse rounding, then the v5 tasks with them; run again, it skips what finished
FIXES := "policy_kwargs:dict(raw_last_dims=1,sparse_rounding='up')"
V4 := OMP_NUM_THREADS=1 $(BIN)/python -m sb3_tocla.zoo.comparison --algos stream_ac --seeds 3 --steps 2000000 --eval-freq 100000 \
	--eval-episodes 10 --budgets 1000000 2000000 --workers $(WORKERS)
reference-terms: $(VENV)/.installed-benchmark
	$(V4) --output results/reference-terms/Hopper-v4 --env Hopper-v4
	$(V4) --output results/reference-terms/Walker2d-v4 --env Walker2d-v4 --solved-return 4335
	$(V4) --output results/reference-terms-fixes/Hopper-v4 --env Hopper-v4 --hyperparams $(FIXES)
	$(V4) --output results/reference-terms-fixes/Walker2d-v4 --env Walker2d-v4 --solved-return 4335 --hyperparams $(FIXES)
	OMP_NUM_THREADS=1 $(BIN)/python -m sb3_tocla.zoo.comparison --suite --output results/benchmark-reference-fixes \
		--envs Hopper-v5 Walker2d-v5 --algos stream_ac tocla --seeds 3 --workers $(WORKERS) --hyperparams $(FIXES)
	$(BIN)/python -m sb3_tocla.zoo.reference_terms results/reference-terms --at 1000000 2000000
	$(BIN)/python -m sb3_tocla.zoo.reference_terms results/reference-terms-fixes --at 1000000 2000000

# GEGA against Optuna at an equal budget (docs/tuning.md): 5 study seeds of 6 arms on 3 problems, then the report
tuners: $(VENV)/.installed-benchmark
	for problem in mountain-car-tocla mountain-car-cacla double-pendulum; do \
		$(BIN)/python benchmarks/tuners.py --problem $$problem --output results/tuners --seeds 5 --workers $(WORKERS) || exit 1; \
	done
	$(BIN)/python benchmarks/tuners.py --report results/tuners

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache docs/_build

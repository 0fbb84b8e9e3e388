# cranegym — one entry point for set-up, the main job, tests and benchmarks.
# Every target installs what it needs into .venv (Python 3.11 + pip, a Rust
# toolchain and maturin are all it assumes).

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
PY := $(BIN)/python
export PYO3_PYTHON := $(abspath $(PY))
export VIRTUAL_ENV := $(abspath $(VENV))
export PATH := $(abspath $(BIN)):$(PATH)
# pip keeps no copy of what it downloads: the venv is about 7 GB (the CUDA
# libraries of PyPI's torch wheel) and its cache would hold about 4 GB more on a
# disk that CI shares.
export PIP_NO_CACHE_DIR := 1

.PHONY: all install dist docs docs-rust animation demo curves benchmark test test-rust lint-python test-python test-core bench bench-baseline bench-remote bench-plan bench-base bench-train bench-oracle bench-ray tune soak reproduce clean

all: demo

$(BIN)/activate:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet "maturin>=1.9.4,<2" "pytest>=8" "pytest-xdist>=3.6" "hypothesis>=6.100"

# Build the extension in release mode and install the package with its
# training, plotting, Ray and clients extras (stable-baselines3, torch,
# matplotlib, RLlib and Tune, skrl and tianshou for tests/test_clients.py ...).
# (NO_INSTALL=1: `make test` has just installed it.)
install: $(BIN)/activate
	$(if $(NO_INSTALL),,cd bindings/python && $(abspath $(BIN))/maturin develop --release --quiet --extras train,plot,ray,clients)

# The main job on the embedded default presets: reproduce the study, train
# the default agents (runs/demo/), evaluate them against input shaping and
# LQR, print the verdict, write results/.
demo: install
	$(PY) -m agents.demo

# Learning curves over three training seeds of the default presets, and the
# training throughput beside the first release's batching (results/training/).
curves: install
	$(PY) -m agents.curves --presets polar_residual tower_residual --seeds 0 1 2 --baseline polar_residual --baseline-timesteps 400000

# The algorithms benchmark: every training preset over three seeds, two runs
# at a time, beside the classical controllers and time_optimal
# (results/benchmark/; an hour and a half or more on 2 cores).
benchmark: install
	$(PY) -m agents.benchmark

reproduce: install
	$(PY) -m agents.reproduce_paper --out results/paper

# cargo package --workspace builds each crate against the others' packages,
# which cargo unpacks under its home once per name and version (registry/src/
# -<hash of target/package/tmp-registry>/) and, like any registry crate,
# builds once per name and version (target/debug/): a later run at the same
# version would build against the first run's sources. Our crates' unpacked
# copies, the packaging's output and their verification builds go first.
UNPACK_AFRESH = rm -rf $${CARGO_HOME:-$$HOME/.cargo}/registry/src/-*/cranegym-* target/package && cargo clean -p cranegym-env -p cranegym-shm --quiet

# The style gates first: rustfmt (rustfmt.toml) and clippy, warnings as errors;
# then the tests (built with Cargo.toml's `ci` profile), and every crate
# packaged and built from its own package (no file outside a crate, no
# upload).
test-rust: $(BIN)/activate
	cargo fmt --all --check
	cargo clippy --workspace --all-targets --release -- -D warnings
	cargo test --workspace --profile ci
	$(UNPACK_AFRESH)
	cargo package --workspace --allow-dirty --quiet

# The Python style gates (configured in pyproject.toml), pinned: ruff's
# linter and formatter, and mypy, on the package, the agents, the tests and
# the docs' code (whose page generator needs the docs' requirements).
PY_SOURCES := bindings/python/python/cranegym agents tests docs
lint-python: install
	$(PY) -m pip install --quiet "ruff==0.17.5" "mypy==2.4.1" "types-tqdm==4.70.0.20261217" -r docs/requirements.txt
	$(BIN)/ruff check $(PY_SOURCES)
	$(BIN)/ruff format --check $(PY_SOURCES)
	$(BIN)/mypy $(PY_SOURCES)
	# The hand-written stub of the extension against the built module.
	$(PY) -m mypy.stubtest cranegym._native --allowlist bindings/python/stubtest-allowlist.txt

# The fuzz suite (tests/test_fuzz.py, hypothesis) and the README's Python
# blocks (tests/test_readme.py) run with the other tests, in two workers
# (pytest-xdist; the tests that start a Ray instance share one worker, see
# tests/conftest.py); venvs made before get hypothesis and pytest-xdist here.
test-python: install lint-python
	$(PY) -c "import hypothesis, xdist" 2>/dev/null || $(PY) -m pip install --quiet "hypothesis>=6.100" "pytest-xdist>=3.6"
	$(PY) -m pytest tests -q -n 2 --dist loadgroup

# The core install alone, as `pip install ./bindings/python` gives it: this
# tree's wheel (the extension built by `install`, linked again) in a venv
# without extras, and the core-install suite (tests/core; the main suite
# skips it).
CORE := .venv-core
test-core: install
	rm -rf $(CORE) target/wheels-core
	$(PYTHON) -m venv $(CORE)
	cd bindings/python && $(abspath $(BIN))/maturin build --release --quiet --out $(abspath target/wheels-core)
	$(CORE)/bin/python -m pip install --quiet target/wheels-core/*.whl "pytest>=8"
	cd tests/core && $(abspath $(CORE))/bin/python -m pytest -q -p no:cacheprovider .

# The Rust gates and tests while pip fetches and installs the Python side
# (mostly network and disk) and then cargo builds the Rust docs, then the
# Python suites and the docs' strict build.
test:
	$(MAKE) -j2 test-rust install docs-rust
	$(MAKE) test-python test-core docs NO_INSTALL=1

# A release's files in dist/: the wheel and the source distribution of the
# Python package, and the packages of the crates that are published
# (cranegym-env, cranegym-shm), each built from its own package. The version
# is Cargo.toml's workspace version. cargo refuses uncommitted changes
# (ALLOW_DIRTY=1 packages them anyway, for a try).
dist: $(BIN)/activate
	rm -rf dist
	cd bindings/python && $(abspath $(BIN))/maturin build --release --quiet --out $(abspath dist)
	cd bindings/python && $(abspath $(BIN))/maturin sdist --out $(abspath dist)
	$(UNPACK_AFRESH)
	cargo package --workspace --quiet $(if $(ALLOW_DIRTY),--allow-dirty)
	cp target/package/cranegym-env-*.crate target/package/cranegym-shm-*.crate dist/
	ls -l dist

# The README's animation (assets/readme.gif): the committed polar-crane agent
# (assets/polar_residual/policy.json) and ZV on the same move.
animation: install
	$(PY) -m agents.animation

# The documentation site (Sphinx, MyST, furo; docs/conf.py) into
# docs/_build/html, strictly: a warning fails the build. The environment
# pages are generated from the code, the docstrings and the presets; the Rust
# core's rustdoc is copied beside the site (rust/), where the API page links.
docs: install docs-rust
	$(PY) -m pip install --quiet -r docs/requirements.txt
	rm -rf docs/_build
	$(PY) -m sphinx -W --keep-going -q -b html -j 2 docs docs/_build/html
	cp -r target/doc docs/_build/html/rust

# The Rust docs write units in brackets ([m], [s]), which rustdoc reads as links.
docs-rust:
	RUSTDOCFLAGS="-A rustdoc::broken_intra_doc_links -A rustdoc::private_intra_doc_links" cargo doc -p cranegym-env --no-deps --quiet

bench: install
	$(PY) -m agents.bench

bench-remote: install
	$(PY) -m agents.bench.remote

# The planners' and the MPC's time per call on every suite, on 2 cores,
# beside their budgets (results/benchmark/planning.md).
bench-plan: install
	$(PY) -m agents.bench.planning

# What a residual base costs a training step: the ZV operator, the plan at
# every reset and a pooled plan (results/benchmark/residual_base.md).
bench-base: install
	$(PY) -m agents.bench.residual_base

# The ppo preset's end-to-end training throughput beside its earlier
# batching, in alternating runs (results/benchmark/training.md; ~5 min).
bench-train: install
	$(PY) -m agents.bench.training

# The Rust planner against its SciPy oracle on 200 nominal scenarios and
# 20 robust length_error ones (results/benchmark/oracle.md; about 15 min).
bench-oracle: install
	$(PY) -m agents.bench.oracle --episodes 200 --robust-episodes 20

# The raw batch against 5044b1f (issue 15's reference, before the hook model,
# wind and pushes), built from git archive; COMMIT= another.
bench-baseline: install
	$(PY) -m agents.bench.baseline $(if $(COMMIT),--commit $(COMMIT))

# RLlib sampling on the native batch vs a SyncVectorEnv of single envs, at 1
# and 2 env runners; a Tune sweep vs the same trials in a row; an RLlib PPO
# learning curve.
bench-ray: install
	$(PY) -m agents.bench.ray_bench

# A Tune sweep of a training preset's [tune] search space on a local Ray.
PRESET ?= ppo
SAMPLES ?= 4
tune: install
	$(PY) -m agents.tune --preset $(PRESET) --samples $(SAMPLES)

# 40 s: clients stepping, one killed and restarted every 10 s; steps, errors,
# sessions and the server's memory over time.
soak: install
	$(PY) -m agents.bench.soak

clean:
	rm -rf $(VENV) $(CORE) target dist docs/_build

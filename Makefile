# Front door for people and CI: `make run` (the main job) and `make test`.
# Needs only rust (cargo), python3 and pip; everything else goes into .venv.

SHELL := bash
.SHELLFLAGS := -euo pipefail -c
MAKEFLAGS += --no-builtin-rules
.DEFAULT_GOAL := help

VENV := .venv
PY := $(VENV)/bin/python
# Build and test against the venv's interpreter, so that cargo and maturin
# agree on the Python and do not rebuild pyo3 for each other.
export PYO3_PYTHON := $(abspath $(PY))

# What `make run` installs: the build-system requires, the dependencies and
# the plots extra of pyproject.toml (the one list of them); `hydroarm
# evaluate` needs no more.
RUN_STAMP := $(VENV)/.run.stamp
# What `make test` adds to the same venv: the dev, sb3 and ray extras.
VENV_STAMP := $(VENV)/.deps.stamp
# The extension module maturin builds into python/hydroarm/: one abi3 module
# for every CPython >= 3.10 (pyproject.toml's [tool.maturin] features).
NATIVE := python/hydroarm/_native.abi3.so
# The cargo profile it is built with: release for `make run` and `make bench`;
# `make test` builds it and the Rust tests in Cargo.toml's `checked` profile,
# so that both share one build. The stamp says which profile built the module.
PROFILE ?= release
NATIVE_STAMP := $(VENV)/.native-$(PROFILE).stamp
# tests/test_wheel.py builds its wheel in the same profile, from the same artefacts.
export HYDROARM_CARGO_PROFILE := $(PROFILE)
RUST_SOURCES := $(shell find crates -name '*.rs' -o -name Cargo.toml) Cargo.toml Cargo.lock
PY_DIRS := $(wildcard python tests agents)
# agents/ is type-checked once it holds Python files.
AGENTS := $(if $(shell find agents -name '*.py' 2>/dev/null),agents)

.PHONY: help venv develop run test checks fmt lint typecheck bench clean

help:
	@echo "make run        the main job: hydroarm evaluate, the paper reproduction (builds first)"
	@echo "make test       build, then every check: rustfmt, clippy, cargo test, ruff, mypy, pytest"
	@echo "make venv       create .venv and install the dependencies (once per pyproject.toml change)"
	@echo "make develop    build the extension (release; PROFILE=checked as make test does) into .venv"
	@echo "make fmt        format Rust and Python sources"
	@echo "make lint       rustfmt --check, clippy, ruff, mypy --strict, stubtest"
	@echo "make bench      cargo bench (criterion), then hydroarm bench (throughput vs Acrobot)"

venv: $(VENV_STAMP)

# Writes the requirements of the extras $(1) (besides the build-system
# requires and the dependencies) to $(2) and installs them.
define install_requirements
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -c 'import sys, tomllib; p = tomllib.load(open("pyproject.toml", "rb")); \
		x = p["project"]["optional-dependencies"]; \
		print("\n".join(p["build-system"]["requires"] + p["project"]["dependencies"] \
		+ [r for e in sys.argv[1:] for r in x[e]]))' $(1) > $(2)
	$(PY) -m pip install --disable-pip-version-check -r $(2)
endef

$(RUN_STAMP): pyproject.toml
	$(call install_requirements,plots,$(VENV)/requirements-run.txt)
	touch $@

$(VENV_STAMP): $(RUN_STAMP)
	$(call install_requirements,plots dev sb3 ray,$(VENV)/requirements.txt)
	touch $@

develop: $(NATIVE_STAMP)

# maturin develop installs the package in editable form (python/ on sys.path)
# and copies the freshly built module to $(NATIVE). A module built for one
# interpreter (an older non-abi3 build) would be imported before the abi3
# one, so it goes first, with the stamp of the profile that built the last one.
$(NATIVE_STAMP): $(RUN_STAMP) $(RUST_SOURCES) pyproject.toml
	rm -f python/hydroarm/_native.cpython-*.so $(VENV)/.native-*.stamp
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin develop --profile $(PROFILE)
	touch $@

run: develop
	$(VENV)/bin/hydroarm evaluate

# Everything in the `checked` profile: the extension, then the Rust tests
# (which reuse its artefacts), then pytest against that extension.
test:
	$(MAKE) --no-print-directory PROFILE=checked checks

# The examples (profilers and table printers) and the benchmarks are
# type-checked by clippy --all-targets, not built again here; the benchmark
# crate's criterion would change the features of the kernel's dependencies.
checks: $(VENV_STAMP) lint
	cargo test --profile $(PROFILE) --workspace --exclude hydroarm-bench --lib --bins --tests
	cargo test --profile $(PROFILE) --workspace --exclude hydroarm-bench --doc
	$(VENV)/bin/pytest

lint: $(VENV_STAMP) develop
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -- -D warnings
	RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --workspace
	$(VENV)/bin/ruff check $(PY_DIRS)
	$(VENV)/bin/ruff format --check $(PY_DIRS)
	$(MAKE) --no-print-directory typecheck

# mypy --strict on the package (and agents/), stubtest keeps _native.pyi honest.
typecheck: $(VENV_STAMP) develop
	$(VENV)/bin/mypy --strict python/hydroarm $(AGENTS)
	$(PY) -m mypy.stubtest hydroarm._native

fmt: $(VENV_STAMP)
	cargo fmt --all
	$(VENV)/bin/ruff check --fix $(PY_DIRS)
	$(VENV)/bin/ruff format $(PY_DIRS)

bench: $(VENV_STAMP) develop
	cargo bench -p hydroarm-bench
	$(VENV)/bin/hydroarm bench

clean:
	rm -f $(NATIVE) $(RUN_STAMP) $(VENV_STAMP) $(VENV)/.native-*.stamp

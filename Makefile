# Developer entry points. Everything runs inside .venv (Python 3.11), created by scripts/bootstrap.sh.
#   make venv    create/refresh .venv (idempotent; content-hash stamps in .venv/.stamp-*; a no-op rerun is ~0.3 s)
#   make test    bootstrap, ruff check, mypy, pytest -q tests
#   make lint    bootstrap, ruff check
#   make typecheck  bootstrap, mypy on src/ (the library and the node packages; config in pyproject.toml)
#   make demo    bootstrap, .venv/bin/explore-demo $(ARGS)
#   make bench   bootstrap, .venv/bin/python benchmarks/run_all.py $(ARGS)
#   make eval    bootstrap, explore-evaluate at its defaults (Table 1 + noise tables) into out/eval $(ARGS)
#   make clean   remove .venv, build/ and caches
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help

PYTHON ?= python3.11
VENV := .venv
VPY := $(VENV)/bin/python
ARGS ?=

.PHONY: help venv bootstrap test lint typecheck format demo bench eval clean

help:
	@sed -n 's/^#   //p' $(firstword $(MAKEFILE_LIST))

venv bootstrap:
	@PYTHON="$(PYTHON)" scripts/bootstrap.sh

lint: venv
	$(VENV)/bin/ruff check .

# mypy's cache lives in .venv: about 1 s warm, 40 s cold on 2 busy cores.
typecheck: venv
	$(VENV)/bin/mypy

# Fix what ruff can fix (import order, pyupgrade) in place.
format: venv
	$(VENV)/bin/ruff check --fix .

# ruff, mypy and pytest all run so one report shows everything; any failing fails the target.
# pytest exit code 5 (no tests collected) is a failure too, with a message saying so.
test: venv
	@lint_rc=0; $(VENV)/bin/ruff check . || lint_rc=$$?; \
	type_rc=0; $(VENV)/bin/mypy || type_rc=$$?; \
	test_rc=0; $(VPY) -m pytest -q tests || test_rc=$$?; \
	if [ $$test_rc -eq 5 ]; then echo "make test: FAILED: pytest collected no tests (exit 5)" >&2; fi; \
	if [ $$lint_rc -ne 0 ]; then echo "make test: FAILED: ruff check (exit $$lint_rc)" >&2; fi; \
	if [ $$type_rc -ne 0 ]; then echo "make test: FAILED: mypy (exit $$type_rc)" >&2; fi; \
	if [ $$test_rc -ne 0 ] && [ $$test_rc -ne 5 ]; then echo "make test: FAILED: pytest (exit $$test_rc)" >&2; fi; \
	[ $$lint_rc -eq 0 ] && [ $$type_rc -eq 0 ] && [ $$test_rc -eq 0 ]

demo: venv
	$(VENV)/bin/explore-demo $(ARGS)

bench: venv
	$(VPY) benchmarks/run_all.py $(ARGS)

eval: venv
	$(VENV)/bin/explore-evaluate --out out/eval $(ARGS)

clean:
	rm -rf $(VENV) build .pytest_cache .ruff_cache
	rm -rf src/*/build src/*/*.egg-info
	find src tests $(wildcard benchmarks) -type d -name __pycache__ -prune -exec rm -rf {} +

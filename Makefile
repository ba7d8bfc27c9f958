# acopfbench: `make run` sets up .venv and runs the main job; `make test` sets up .venv and runs the
# fast tests, `make test-slow` the slow ones (both in parallel, pytest-xdist).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# pytest-xdist workers (`make test PYTEST_WORKERS=4` on a larger machine; the suite is sized for 2)
PYTEST_WORKERS ?= 2
# loadgroup: tests spread one at a time over the workers, those of one xdist_group kept on one
PYTEST_ARGS ?=
PYTEST := OMP_NUM_THREADS=1 $(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) --dist loadgroup $(PYTEST_ARGS)

.PHONY: venv run test test-slow test-all check-wheel clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# torch chosen first: on a CPU machine this takes the CPU wheel (pyproject's open range alone
	# would pull a CUDA build of several GB)
	$(BIN)/python -m pip install --quiet "torch==2.13.0"
	# compat: the source tree on sys.path, so that Hydra's plugin scan finds hydra_plugins/ (the
	# default editable finder hides it from pkgutil and `-m experiment=paper` fails)
	$(BIN)/python -m pip install --quiet -e ".[test]" --config-settings editable_mode=compat
	touch $(STAMP)

venv: $(STAMP)

run: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/python -m acopfbench.main_job

test: $(STAMP)
	$(PYTEST) -m "not slow"

test-slow: $(STAMP)
	$(PYTEST) -m slow

test-all: $(STAMP)
	$(PYTEST)

# the wheel installed into a fresh venv outside the clone, its entry points run elsewhere (CI runs it)
check-wheel:
	bash .ci/check-wheel

clean:
	rm -rf $(VENV) runs/* outputs multirun build

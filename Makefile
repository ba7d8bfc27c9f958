# acopfbench: `make run` sets up .venv and runs the main job; `make test` sets up .venv and runs the tests.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv run test test-all check-wheel clean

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
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -q -m "not slow"

test-all: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -q

# the wheel installed into a fresh venv outside the clone, its entry points run elsewhere (CI runs it)
check-wheel:
	bash .ci/check-wheel

clean:
	rm -rf $(VENV) runs/* outputs multirun build

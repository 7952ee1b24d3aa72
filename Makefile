# Two commands do all the set-up on a fresh machine:
#   make demo   builds .venv, installs sb3-extract and runs the main job (`sb3-extract demo`)
#   make test   builds .venv, installs sb3-extract with test extras and runs the test suite
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
EXTRAS ?= kitchen,data,zoo,plots,notebooks,language,robosuite,dev
TORCH ?= torch==2.13.0
export MUJOCO_GL ?= egl

.PHONY: venv demo test test-all lint format type clean

$(BIN)/activate:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# torch is installed first and pinned, so that no package pulls a multi-GB CUDA build on a CPU machine
$(VENV)/.installed: $(BIN)/activate setup.cfg pyproject.toml
	$(BIN)/python -m pip install --quiet "$(TORCH)"
	$(BIN)/python -m pip install --quiet -e ".[$(EXTRAS)]"
	# robosuite 1.5.2 without its mink pin (numpy<2); mink only serves a humanoid IK
	$(BIN)/python -m pip install --quiet --no-deps "robosuite==1.5.2"
	touch $@

venv: $(VENV)/.installed

demo: venv
	$(BIN)/sb3-extract demo $(ARGS)

test: venv
	$(BIN)/python -m pytest -q -n 2 --dist loadfile $(ARGS)

test-all: venv
	$(BIN)/python -m pytest -q -m "slow or not slow" $(ARGS)

lint: venv
	$(BIN)/ruff check sb3_extract tests benchmarks

format: venv
	$(BIN)/ruff format sb3_extract tests benchmarks
	$(BIN)/ruff check --fix sb3_extract tests benchmarks

type: venv
	$(BIN)/mypy sb3_extract

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .mypy_cache .ruff_cache

# Two fresh-machine commands: `make trial` (the main job) and `make test` (all tests).
# Both create .venv with python3.11 and install everything themselves.

PYTHON ?= python3.11
VENV := .venv
STAMP := $(VENV)/.installed
BIN := $(VENV)/bin
OUT ?= trial_out
TRIAL_ARGS ?=

.PHONY: trial test venv clean bench

venv: $(STAMP)

$(STAMP): requirements.txt setup.py package.xml
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found (the ROS 2 Jazzy wheels need CPython 3.11)"; exit 2; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -r requirements.txt
	$(BIN)/pip install -q --no-deps --no-build-isolation -e .
	@touch $@

trial: $(STAMP)
	$(BIN)/run_trial --out $(OUT) --overwrite $(TRIAL_ARGS)

test: $(STAMP)
	$(BIN)/python -m pytest test

bench: $(STAMP)
	$(BIN)/python -m bench.run_all

clean:
	rm -rf build install log $(OUT) .pytest_cache bench_out

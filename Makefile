# One-command entry points. Every target creates .venv if it is missing.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
SCENARIO ?= missions/thesis_full_mission.yaml
OUT      ?= runs/demo

.PHONY: demo test lint bench sweep clean venv flight-venv

# the whole project (flight app, simulator, evaluation, tests) at the tested versions (constraints.txt)
$(BIN)/.installed: pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[sim,test]'
	touch $@

venv: $(BIN)/.installed

# the thesis full mission with contact handling, the same flight without it, then the figures
demo: $(BIN)/.installed
	$(BIN)/companion sim $(SCENARIO) --out $(OUT)
	$(BIN)/companion sim $(SCENARIO) --out $(OUT)_baseline --controller baseline --quiet \
	  || echo "[demo] baseline (no contact handling): mission not completed, as expected; see $(OUT)_baseline/report.json"
	$(BIN)/companion plot $(OUT) --baseline $(OUT)_baseline

test: $(BIN)/.installed lint
	$(BIN)/python -m pytest -q

lint: $(BIN)/.installed
	$(BIN)/ruff check companion sitl_shim scenario_schema tests missions

# the flight app alone, as on a companion computer (no simulator, no plots): .venv-flight
flight-venv: pyproject.toml constraints.txt
	test -x .venv-flight/bin/python || $(PYTHON) -m venv .venv-flight
	.venv-flight/bin/python -m pip install -q -c constraints.txt .

bench: $(BIN)/.installed
	$(BIN)/python tests/bench.py --out runs/bench

# the evaluation campaign behind the README's results (each resumable; see README "Results")
sweep: $(BIN)/.installed
	$(BIN)/companion sweep missions/suites/thesis.yaml --controller both --out runs/thesis
	$(BIN)/companion sweep missions/suites/sweep.yaml --controller both --out runs/sweep
	$(BIN)/companion sweep missions/suites/freeflight.yaml --controller both --out runs/freeflight
	$(BIN)/companion plot runs/sweep

clean:
	rm -rf runs .pytest_cache .venv-flight

# Two entry points for a fresh machine: `make run` (main job) and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install run test lint bench clean

$(STAMP): pyproject.toml constraints-cpu.txt
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints-cpu.txt -e ".[rl,zoo,dev]"
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/python evaluate.py --out report
	$(BIN)/python -m servo_env.zone --v-off 0.15 --v-amp 0.1 --t-l 0.058 --p-r 0:0.45:0.05 --json report/zone.json --plot report/zone.png
	$(BIN)/python -m servo_env.bode --curve conventional --curve new:0.166:0.1 --curve new:0.294:0.1 --curve new:0.379:0.1 --curve new:0.513:0.1 --curve new:0.92:0.1 --png report/bode.png --json report/bode.json

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python bench/run_all.py

clean:
	rm -rf $(VENV)

# Two entry points for a fresh machine: `make run` (main job) and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install run $(RUN_JOBS) test test-static test-suite lint bench figures docs clean

$(STAMP): pyproject.toml constraints-cpu.txt
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints-cpu.txt -e ".[rl,zoo,dev,cluster,docs,datasets,export,jax]"
	touch $(STAMP)

install: $(STAMP)

# make run: five independent jobs, two at a time (this machine's cores), each on one
# thread of BLAS and torch so that the two never contend for a core.
RUN_JOBS := run-ideal run-realistic run-spread run-tracking run-tracking-rig run-tracking-spread run-analyses
THREADS := OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
JOBS ?= 2

run: $(STAMP)
	@$(MAKE) --no-print-directory -j$(JOBS) $(RUN_JOBS)

run-ideal:
	$(THREADS) $(BIN)/python evaluate.py --policies $(IDEAL) --out report
run-realistic:
	$(THREADS) $(BIN)/python evaluate.py --policies $(REALISTIC_SET) $(REALISTIC) --out report/realistic
run-spread:
	$(THREADS) $(BIN)/python evaluate.py --policies $(SPREAD_SET) $(SPREAD) --out report/spread
run-tracking:
	$(THREADS) $(BIN)/python -m agents.benchmark.tracking --out report/tracking
run-tracking-rig:
	$(THREADS) $(BIN)/python -m agents.benchmark.tracking --out report/tracking/rig --sensors rig
run-tracking-spread:
	$(THREADS) $(BIN)/python -m agents.benchmark.tracking --out report/tracking/spread --sensors rig --plant-spread rig
run-analyses:
	$(THREADS) $(BIN)/python -m servo_env.cli.zone --v-off 0.15 --v-amp 0.1 --t-l 0.058 --p-r 0:0.45:0.05 --json report/zone.json --plot report/zone.png
	$(THREADS) $(BIN)/python -m servo_env.cli.bode --curve conventional --curve new:0.166:0.1 --curve new:0.294:0.1 --curve new:0.379:0.1 --curve new:0.513:0.1 --curve new:0.92:0.1 --png report/bode.png --json report/bode.json
	$(THREADS) $(BIN)/python -m servo_env.cli.bode $(FLOOR_CURVES) --png report/bode_floor.png --json report/bode_floor.json
	$(THREADS) $(BIN)/python -m servo_env.cli.ablation --md report/ablation.md --json report/ablation.json
	$(THREADS) $(BIN)/python -m servo_env.cli.sensitivity --json report/sensitivity.json --png report/sensitivity.png
	$(THREADS) $(BIN)/python -m servo_env.cli.step --curve conventional --curve new:0.379:0.1 --curve new:0.513:0.1 --curve new:0.513:0.3 --eps 1 --png report/closed_loop/step.png --json report/closed_loop/step.json
	$(THREADS) $(BIN)/python -m servo_env.cli.bode --eps 1 --curve conventional --curve new:0.379:0.1 --curve new:0.513:0.1 --curve new:0.513:0.3 --w 0.05:5:40 --png report/closed_loop/bode.png --json report/closed_loop/bode.json
	$(THREADS) $(BIN)/python -m servo_env.cli.settling --eps 1 --json report/closed_loop/settling.json --map-json report/closed_loop/settling_map.json --map-png report/closed_loop/settling_map.png
	$(THREADS) $(BIN)/python -m servo_env.cli.trends --eps 1 --md report/closed_loop/trends.md --json report/closed_loop/trends.json

# The benchmark's lean sets (agents/common/registry.py names each tuner; a learned
# tuner's name stands for its five shipped seeds). Ideal: the reference, the thesis's
# tunings and on-line computer, the best causal model-based tuner, the greedy yardstick,
# the clairvoyant bound, PPO alone, the DAgger policy alone, the best residual student and
# the offline tuners.
IDEAL := conventional,fixed,zone-table,zone-adaptive,zone-mpc,zone-oracle,zone-planner,ppo,policy,student-mpc,bc,iql
# Realistic: the same baselines, PPO trained there and residual PPO on zone-mpc.
REALISTIC_SET := conventional,fixed,zone-table,zone-adaptive,zone-mpc,zone-oracle,zone-planner,ppo-rig,residual-mpc
# The realistic setting: the rig's sensors, motorised set-points and the relief valve's sag.
REALISTIC := --env-kwargs sensors:"'rig'" rate_limits:"(0.5, 0.2)" relief_sag:0.06
# The spread: the realistic setting on plants whose valves are not their dials
# (servo_env.envs.spread), every tuner on the model's atlas; zone-mpc-valves identifies them,
# residual-mpc-valves corrects it, trained across the spread.
SPREAD_SET := conventional,fixed,zone-table,zone-adaptive,zone-mpc,zone-mpc-valves,zone-oracle,zone-planner,ppo-rig,residual-mpc,residual-mpc-valves
SPREAD := $(REALISTIC) plant_spread:"'rig'"

# The thesis's model against the vacuum-floored one at 5 and 6 turns, 100 psi.
FLOOR_CURVES := --curve conventional --curve new:0.379:0.1 --curve new:0.513:0.1 --curve new:0.379:0.1:floor --curve new:0.513:0.1:floor

# The figures of the README and the site's first pages (docs/figures/), from the shipped code.
figures: $(STAMP)
	$(BIN)/python docs/pictures.py
	$(BIN)/python -m servo_env.cli.bode $(FLOOR_CURVES) --png docs/figures/bode_floor.png
	$(BIN)/python -m servo_env.cli.zone --v-off 0.15 --v-amp 0.1 --t-l 0.058 --p-r 0:0.45:0.05 --plot docs/figures/zone.png

# make test: the static checks and the docs build beside the suite (pytest on both cores).
test: $(STAMP)
	@$(MAKE) --no-print-directory -j$(JOBS) test-static test-suite

test-static:
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports
	$(BIN)/mypy
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

test-suite:
	$(THREADS) $(BIN)/python -m pytest -q -n $(JOBS) --dist worksteal

# The generated docs pages and README table (from report/ if there, else docs/data/), then
# the site into build/site/.
docs: $(STAMP)
	$(BIN)/python docs/generate.py
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

bench: $(STAMP)
	$(BIN)/python bench/run_all.py

clean:
	rm -rf $(VENV)

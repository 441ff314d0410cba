# Two entry points for a fresh machine: `make run` (main job) and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install run test lint bench figures docs clean

$(STAMP): pyproject.toml constraints-cpu.txt
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints-cpu.txt -e ".[rl,zoo,dev,cluster,docs,datasets]"
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/python evaluate.py --policies $(BASELINES),$(PPO_SEEDS),$(STUDENT_SEEDS),$(RESIDUAL_SEEDS),$(STUDENT_MPC_SEEDS),$(OFFLINE) --out report
	$(BIN)/python evaluate.py --policies $(BASELINES),$(RIG_PPO_SEEDS),$(RESIDUAL_SEEDS),$(RESIDUAL_MPC_SEEDS) $(REALISTIC) --out report/realistic
	$(BIN)/python -m servo_env.cli.zone --v-off 0.15 --v-amp 0.1 --t-l 0.058 --p-r 0:0.45:0.05 --json report/zone.json --plot report/zone.png
	$(BIN)/python -m servo_env.cli.bode --curve conventional --curve new:0.166:0.1 --curve new:0.294:0.1 --curve new:0.379:0.1 --curve new:0.513:0.1 --curve new:0.92:0.1 --png report/bode.png --json report/bode.json
	$(BIN)/python -m servo_env.cli.bode $(FLOOR_CURVES) --png report/bode_floor.png --json report/bode_floor.json
	$(BIN)/python -m servo_env.cli.ablation --md report/ablation.md --json report/ablation.json
	$(BIN)/python -m servo_env.cli.step --curve conventional --curve new:0.379:0.1 --curve new:0.513:0.1 --curve new:0.513:0.3 --eps 1 --png report/closed_loop/step.png --json report/closed_loop/step.json
	$(BIN)/python -m servo_env.cli.bode --eps 1 --curve conventional --curve new:0.379:0.1 --curve new:0.513:0.1 --curve new:0.513:0.3 --w 0.05:5:40 --png report/closed_loop/bode.png --json report/closed_loop/bode.json
	$(BIN)/python -m servo_env.cli.settling --eps 1 --json report/closed_loop/settling.json --map-json report/closed_loop/settling_map.json --map-png report/closed_loop/settling_map.png
	$(BIN)/python -m servo_env.cli.trends --eps 1 --md report/closed_loop/trends.md --json report/closed_loop/trends.json
	$(BIN)/python -m agents.benchmark.tracking --out report/tracking
	$(BIN)/python -m agents.benchmark.tracking --out report/tracking/rig --sensors rig

BASELINES := conventional,fixed,zone-table,zone-adaptive,zone-adaptive-cd,zone-mpc,zone-oracle,zone-oracle-mpc,zone-planner
# Five training seeds of the default PPO run (seed 1 is the shipped policy).
PPO_SEEDS := ppo.s1=ppo:agents/data/ppo_default/model.zip,ppo.s2=ppo:agents/data/ppo_seeds/s2/model.zip,ppo.s3=ppo:agents/data/ppo_seeds/s3/model.zip,ppo.s4=ppo:agents/data/ppo_seeds/s4/model.zip,ppo.s5=ppo:agents/data/ppo_seeds/s5/model.zip
# Five training seeds of the default PPO run in the realistic setting (servo-train --algo ppo
# -conf agents/data/ppo_rig/config.yml --seed K; seed 1 is agents/data/ppo_rig).
RIG_PPO_SEEDS := ppo.s1=ppo:agents/data/ppo_rig/model.zip,ppo.s2=ppo:agents/data/ppo_rig_seeds/s2/model.zip,ppo.s3=ppo:agents/data/ppo_rig_seeds/s3/model.zip,ppo.s4=ppo:agents/data/ppo_rig_seeds/s4/model.zip,ppo.s5=ppo:agents/data/ppo_rig_seeds/s5/model.zip
# Five seeds of the oracle's student (python -m agents.learning.imitation --conf-file agents/hyperparams/ppo_identified.yml).
STUDENT_SEEDS := student.s1=ppo:agents/data/student/s1/model.zip,student.s2=ppo:agents/data/student/s2/model.zip,student.s3=ppo:agents/data/student/s3/model.zip,student.s4=ppo:agents/data/student/s4/model.zip,student.s5=ppo:agents/data/student/s5/model.zip
# Five seeds of the residual student, correcting zone-adaptive-cd (python -m agents.learning.imitation
# --conf-file agents/hyperparams/student_residual.yml); trained in the ideal setting.
RESIDUAL_SEEDS := student-residual.s1=ppo:agents/data/student_residual/s1/model.zip,student-residual.s2=ppo:agents/data/student_residual/s2/model.zip,student-residual.s3=ppo:agents/data/student_residual/s3/model.zip,student-residual.s4=ppo:agents/data/student_residual/s4/model.zip,student-residual.s5=ppo:agents/data/student_residual/s5/model.zip
# Five seeds of the residual student of zone-mpc, trained in the ideal setting
# (python -m agents.learning.imitation --conf-file agents/hyperparams/student_residual_mpc.yml).
STUDENT_MPC_SEEDS := student-mpc.s1=ppo:agents/data/student_mpc/s1/model.zip,student-mpc.s2=ppo:agents/data/student_mpc/s2/model.zip,student-mpc.s3=ppo:agents/data/student_mpc/s3/model.zip,student-mpc.s4=ppo:agents/data/student_mpc/s4/model.zip,student-mpc.s5=ppo:agents/data/student_mpc/s5/model.zip
# Five seeds of residual PPO on zone-mpc, trained in the realistic setting from zero correction
# (servo-train --conf-file agents/hyperparams/ppo_residual_mpc.yml --seed K).
RESIDUAL_MPC_SEEDS := residual-mpc.s1=ppo:agents/data/residual_mpc/s1/model.zip,residual-mpc.s2=ppo:agents/data/residual_mpc/s2/model.zip,residual-mpc.s3=ppo:agents/data/residual_mpc/s3/model.zip,residual-mpc.s4=ppo:agents/data/residual_mpc/s4/model.zip,residual-mpc.s5=ppo:agents/data/residual_mpc/s5/model.zip
# Two offline tuners trained from the oracle's Minari dataset alone, five training seeds each,
# labelled by seed (python -m agents.datasets, then python -m agents.learning.offline --seed K;
# docs/datasets.md).
OFFLINE := bc.s0=offline:agents/data/offline/bc.pt,bc.s1=offline:agents/data/offline/bc_s1.pt,bc.s2=offline:agents/data/offline/bc_s2.pt,bc.s3=offline:agents/data/offline/bc_s3.pt,bc.s4=offline:agents/data/offline/bc_s4.pt,iql.s0=offline:agents/data/offline/iql.pt,iql.s1=offline:agents/data/offline/iql_s1.pt,iql.s2=offline:agents/data/offline/iql_s2.pt,iql.s3=offline:agents/data/offline/iql_s3.pt,iql.s4=offline:agents/data/offline/iql_s4.pt
# The realistic setting: the rig's sensors, motorised set-points and the relief valve's sag.
REALISTIC := --env-kwargs sensors:"'rig'" rate_limits:"(0.5, 0.2)" relief_sag:0.06

# The thesis's model against the vacuum-floored one at 5 and 6 turns, 100 psi.
FLOOR_CURVES := --curve conventional --curve new:0.379:0.1 --curve new:0.513:0.1 --curve new:0.379:0.1:floor --curve new:0.513:0.1:floor

# The figures the README shows (docs/figures/), regenerated from the shipped code.
figures: $(STAMP)
	$(BIN)/python -m servo_env.cli.bode $(FLOOR_CURVES) --png docs/figures/bode_floor.png
	$(BIN)/python -m servo_env.cli.zone --v-off 0.15 --v-amp 0.1 --t-l 0.058 --p-r 0:0.45:0.05 --plot docs/figures/zone.png

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports
	$(BIN)/mypy
	$(BIN)/python -m pytest -q
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

# The generated docs pages and README table (from report/ if there, else docs/data/), then
# the site into build/site/.
docs: $(STAMP)
	$(BIN)/python docs/generate.py
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

bench: $(STAMP)
	$(BIN)/python bench/run_all.py

clean:
	rm -rf $(VENV)

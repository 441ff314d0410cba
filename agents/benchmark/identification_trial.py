"""What each identification option buys the identifying tuners (a JSON for the docs).

``python -m agents.benchmark.identification_trial [--out FILE]`` (default
``docs/data/identification_trials.json``) runs ``zone-adaptive-cd``
and ``zone-mpc`` on the 48 test episodes of both settings (ideal; realistic: rig
sensors, rate limits 0.5 / 0.2 per s, 6 % relief sag, as ``make run``) under each of
:data:`VARIANTS` of their identification: ``envelope`` (the input from the window's
envelope, a constant load: what the runs trained before the options act on), ``fit``
(the input from the command's sine fit, ``input_fit``) and ``ramp`` (the fit, and a
load that may ramp over the window, ``load_ramp``: what the benchmark runs).  It
records per tuner, setting and variant: mean episode reward, time in zone and zone
margin, the identification error per channel and the ``t_l`` error after the
condition's jumps (``agents.benchmark.jumps``), time in zone where the load moves and
where it holds (:func:`settled_by_load`); and the paired differences of episode
reward ``fit - envelope`` (``paired``) and ``ramp - fit`` (``paired_ramp``): bootstrap
interval, Wilcoxon p, wins (``agents.benchmark.stats.paired``).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from agents.baselines.controllers import ZoneAdaptiveController
from agents.baselines.receding import ZoneMPCController
from agents.benchmark import jumps, stats
from agents.benchmark.rollout import make_eval_env, run_policy
from agents.common import scenario_sets
from agents.common.registry import IDENTIFICATION
from agents.common.settings import options

HORIZON = 200
SETTINGS = {name: options(name) for name in ("ideal", "realistic")}
TUNERS = {
    "zone-adaptive-cd": lambda env, opts: ZoneAdaptiveController(env, restart=True, **opts),
    "zone-mpc": lambda env, opts: ZoneMPCController(env, **opts),
}
VARIANTS = {  # the identification options of each variant (module docstring)
    "envelope": {"input_fit": False, "load_ramp": False},
    "fit": {"input_fit": True, "load_ramp": False},
    "ramp": IDENTIFICATION,  # the benchmark's
}
PAIRS = {"paired": ("fit", "envelope"), "paired_ramp": ("ramp", "fit")}
CHANNELS = ("v_off", "v_amp", "t_l", "temperature")


SETTLED = 5  # steps after an episode's start or a jump from which a step counts as settled


def settled_by_load(rec: dict) -> dict:
    """Time in zone (%), steps and load error of the settled steps, where the load moves and holds.

    A step is settled more than :data:`SETTLED` steps after the episode's start and after
    the last jump (``agents.benchmark.jumps``); the load "moves" at a step whose true
    ``t_l`` differs from the step before's.
    """
    jump = jumps.jump_mask(rec)
    jump[:, 0] = True
    k = np.arange(jump.shape[1])
    last = np.maximum.accumulate(np.where(jump, k, 0), axis=1)
    settled = (k - last) > SETTLED
    moves = np.zeros_like(jump)
    moves[:, 1:] = np.diff(rec["t_l"], axis=1) != 0
    err = np.abs(rec["est_t_l"] - rec["t_l"])
    out = {}
    for name, m in (("load_moves", settled & moves), ("load_holds", settled & ~moves)):
        out[name] = {
            "steps": int(m.sum()),
            "time_in_zone_pct": float(100 * np.mean(rec["in_zone"][m])),
            "t_l_error": float(np.mean(err[m])),
        }
    return out


def summary(rec: dict) -> dict:
    """Means over episodes and the identification's errors of one run's record."""
    err = {q: float(np.nanmean(np.abs(rec[f"est_{q}"] - rec[q]))) for q in CHANNELS}
    return {
        "episode_reward": float(rec["reward"].sum(axis=1).mean()),
        "time_in_zone_pct": float(100 * np.nanmean(rec["in_zone"])),
        "zone_margin_db": float(np.nanmean(rec["zone_margin_db"])),
        "error": err,
        "t_l_after_jumps": [round(float(v), 5) for v in jumps.after_jumps(rec, "t_l")],
        "settled": settled_by_load(rec),
    }


def trial(scenarios: str = "test") -> dict:
    """Every tuner of :data:`TUNERS` under every variant of :data:`VARIANTS`, both settings."""
    from tqdm.auto import tqdm

    scen, _ = scenario_sets.load(scenarios)
    out: dict = {"what": __doc__.split("\n\n")[1].replace("\n", " "), "scenarios": scenarios}
    runs = [(s, t, v) for s in SETTINGS for t in TUNERS for v in VARIANTS]
    rewards = {}
    for setting, tuner, variant in tqdm(runs, desc="identification trial"):
        venv = make_eval_env(scen, HORIZON, SETTINGS[setting])
        rec = run_policy(TUNERS[tuner](venv, VARIANTS[variant]), venv, HORIZON)
        rewards[setting, tuner, variant] = rec["reward"].sum(axis=1)
        out.setdefault(setting, {}).setdefault(tuner, {})[variant] = summary(rec)
    for setting, tuner in {(s, t) for s, t, _ in runs}:
        for key, (new, old) in PAIRS.items():
            pair = stats.paired(rewards[setting, tuner, new], rewards[setting, tuner, old])
            out[setting][tuner][key] = pair
    return out


def main(argv=None) -> int:
    """Run :func:`trial` and write its JSON (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="docs/data/identification_trials.json")
    ap.add_argument("--scenarios", default="test", help="test, val or a scenario file")
    args = ap.parse_args(argv)
    from servo_env.common.fileio import atomic_write_text, refuse_bad_outputs

    refuse_bad_outputs(ap, {"--out": args.out})
    res = trial(args.scenarios)
    atomic_write_text(args.out, json.dumps(res, indent=1, sort_keys=True) + "\n")
    for setting in SETTINGS:
        for tuner in TUNERS:
            r = res[setting][tuner]
            means = ", ".join(f"{v} {r[v]['episode_reward']:.2f}" for v in VARIANTS)
            pairs = "; ".join(
                f"{a} - {b} {r[k]['diff']:+.3f} [{r[k]['diff_lo']:+.3f}, {r[k]['diff_hi']:+.3f}]"
                f", p {r[k]['p_wilcoxon']:.2g}"
                for k, (a, b) in PAIRS.items()
            )
            print(f"{setting} {tuner}: {means} ({pairs})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

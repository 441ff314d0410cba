"""What the input's sine fit buys the identifying tuners: ``docs/data/input_fit_trials.json``.

``python -m agents.benchmark.input_fit_trial [--out FILE]`` runs ``zone-adaptive-cd`` and
``zone-mpc`` on the 48 test episodes of both settings (ideal; realistic: rig sensors,
rate limits 0.5 / 0.2 per s, 6 % relief sag, as ``make run``), each with the window's
envelope (what ships) and with ``input_fit`` (``agents.baselines.input_fit``), and
records per tuner and setting: mean episode reward, time in zone and zone margin, the
paired difference fit - envelope on episode reward (bootstrap interval, Wilcoxon p,
``agents.benchmark.stats.paired``), the identification error per channel and the
``t_l`` error after the condition's jumps (``agents.benchmark.jumps``).  The shipped
learned residuals were trained on the envelope's estimates, so the fit stays an
option until they are retrained on it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from agents.baselines.controllers import ZoneAdaptiveController
from agents.baselines.receding import ZoneMPCController
from agents.benchmark import jumps, stats
from agents.benchmark.evaluate import make_eval_env, run_policy
from agents.common import scenario_sets

HORIZON = 200
SETTINGS = {
    "ideal": {},
    "realistic": {"sensors": "rig", "rate_limits": (0.5, 0.2), "relief_sag": 0.06},
}
TUNERS = {
    "zone-adaptive-cd": lambda env, fit: ZoneAdaptiveController(env, restart=True, input_fit=fit),
    "zone-mpc": lambda env, fit: ZoneMPCController(env, input_fit=fit),
}
CHANNELS = ("v_off", "v_amp", "t_l", "temperature")


def summary(rec: dict) -> dict:
    """Means over episodes and the identification's errors of one run's record."""
    err = {q: float(np.nanmean(np.abs(rec[f"est_{q}"] - rec[q]))) for q in CHANNELS}
    return {
        "episode_reward": float(rec["reward"].sum(axis=1).mean()),
        "time_in_zone_pct": float(100 * np.nanmean(rec["in_zone"])),
        "zone_margin_db": float(np.nanmean(rec["zone_margin_db"])),
        "error": err,
        "t_l_after_jumps": [round(float(v), 5) for v in jumps.after_jumps(rec, "t_l")],
    }


def trial(scenarios: str = "test") -> dict:
    """Every tuner of :data:`TUNERS` with and without the fit, in both settings."""
    from tqdm.auto import tqdm

    scen, _ = scenario_sets.load(scenarios)
    out: dict = {"what": __doc__.split("\n\n")[1].replace("\n", " "), "scenarios": scenarios}
    runs = [(s, t, f) for s in SETTINGS for t in TUNERS for f in (False, True)]
    rewards = {}
    for setting, tuner, fit in tqdm(runs, desc="input fit trial"):
        venv = make_eval_env(scen, HORIZON, SETTINGS[setting])
        rec = run_policy(TUNERS[tuner](venv, fit), venv, HORIZON)
        rewards[setting, tuner, fit] = rec["reward"].sum(axis=1)
        key = "fit" if fit else "envelope"
        out.setdefault(setting, {}).setdefault(tuner, {})[key] = summary(rec)
    for setting, tuner in {(s, t) for s, t, _ in runs}:
        pair = stats.paired(rewards[setting, tuner, True], rewards[setting, tuner, False])
        out[setting][tuner]["paired"] = pair
    return out


def main(argv=None) -> int:
    """Run :func:`trial` and write its JSON (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="docs/data/input_fit_trials.json")
    ap.add_argument("--scenarios", default="test", help="test, val or a scenario file")
    args = ap.parse_args(argv)
    res = trial(args.scenarios)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=1, sort_keys=True) + "\n")
    for setting in SETTINGS:
        for tuner in TUNERS:
            r = res[setting][tuner]
            p = r["paired"]
            print(
                f"{setting} {tuner}: envelope {r['envelope']['episode_reward']:.2f}, "
                f"fit {r['fit']['episode_reward']:.2f} ({p['diff']:+.3f} "
                f"[{p['diff_lo']:+.3f}, {p['diff_hi']:+.3f}], p {p['p_wilcoxon']:.2g})"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

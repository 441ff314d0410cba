"""The narrative lines of ``results.md``: what was run, and what each run's records say.

:func:`context` names the scenario set and the atlas; :func:`policy_notes` reports,
from one policy's step records (``rollout.run_policy``), its identification error
``mean_t |c_est(t) - c(t)|`` per condition channel, its re-convergence after the
condition jumps (``agents.benchmark.jumps``) and how often ``x0`` sat at its upper
limit; :func:`spec_notes` says where each saved model came from.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from agents.benchmark import jumps
from agents.common import scenario_sets
from servo_env.envs.interface import INFO_CONDITION


def context(scenarios: str, horizon: int, env_kwargs: dict | None, scen, groups) -> list[str]:
    """The lines of ``results.md`` that name the scenario set and the atlas."""
    from servo_env.atlas.atlas import Atlas, default_path

    kw = env_kwargs or {}
    path = kw.get("atlas") or default_path(bool(kw.get("cavitation", False)))
    atlas = Atlas.load(path)
    nodes = int(np.prod([len(v) for v in atlas.grid.values()]))
    shipped = Path(path).resolve() == default_path(atlas.meta["model"]["cavitation"]).resolve()
    counts = ", ".join(f"{n} {g}" for g, n in Counter(groups).items())
    if set(groups) == {"nominal", "drift"}:
        counts += "; `nominal` holds the oil at 45 degC, `drift` lets it drift over 30-60 degC"
    return [
        f"**Scenarios**: `{scenario_sets.path_of(scenarios).name}` ({len(scen)} "
        f"episodes: {counts}), {horizon} steps of 0.1 s each, every policy on the "
        "same episodes.",
        f"**Atlas** (scores every reward and zone metric): `{Path(path).name}`"
        + (" (the shipped one)" if shipped else "")
        + f", {nodes:,} nodes over (x0, p_r, v_off, v_amp/v_off, t_l, oil temperature),"
        + (
            " the vacuum-floored model."
            if atlas.meta["model"]["cavitation"]
            else " the thesis's model."
        ),
    ]


def policy_notes(name: str, rec: dict, x0_max: float) -> list[str]:
    """One policy's lines: its identification (if it identifies) and ``x0`` at ``x0_max``."""
    notes = []
    if np.isfinite(rec["est_t_l"]).any():
        chans = [k for k in INFO_CONDITION if np.isfinite(rec[f"est_{k}"]).any()]
        err = {k: float(np.nanmean(np.abs(rec[f"est_{k}"] - rec[k]))) for k in chans}
        notes.append(
            f"{name} condition identification, mean |error| over all steps: "
            + ", ".join(
                f"{k} {v:.4f}{' degC' if k == 'temperature' else ''}" for k, v in err.items()
            )
        )
        back = jumps.steps_to_reconverge(rec)
        if len(back):  # a short run may hold no jump: nothing to report
            notes.append(
                f"{name} after the {len(back)} condition jumps: mean |t_l error| at "
                "0-5 steps after "
                + ", ".join(f"{v:.3f}" for v in jumps.after_jumps(rec, "t_l"))
                + f"; steps until it stays below {jumps.TL_TOL}: median "
                f"{np.median(back):.0f}, mean {back.mean():.2f}"
            )
    if "est_k_x" in rec:
        notes.append(valve_note(name, rec))
    notes.append(
        f"{name}: x0 at its upper limit ({x0_max:g}) on "
        f"{100 * np.mean(rec['x0'] >= 0.99 * x0_max):.1f} % of steps"
    )
    return notes


VALVE_TOL = 0.01  # a factor's error a tuner may carry: a tenth of the rig spread's width


def valve_note(name: str, rec: dict) -> str:
    """The valve identification's line: its mean error and its time to converge.

    Per episode, the steps until both factors' errors stay within :data:`VALVE_TOL`
    (the horizon where they never do).
    """
    err = np.maximum(np.abs(rec["est_k_x"] - rec["k_x"]), np.abs(rec["est_k_p"] - rec["k_p"]))
    late = (
        np.nanmean(np.abs(rec["est_k_x"] - rec["k_x"])[:, 20:]),
        np.nanmean(np.abs(rec["est_k_p"] - rec["k_p"])[:, 20:]),
    )
    out = err > VALVE_TOL
    h = err.shape[1]
    # the first step after the last one out of tolerance
    settle = np.where(out.any(axis=1), h - np.argmax(out[:, ::-1], axis=1), 0)
    return (
        f"{name} valve identification: mean |k_x error| {late[0]:.4f}, |k_p error| "
        f"{late[1]:.4f} after the first 20 steps; steps until both stay within "
        f"{VALVE_TOL}: median {np.median(settle):.0f}, mean {settle.mean():.1f}"
    )


def spec_notes(specs) -> list[str]:
    """Where each offline or learned policy of ``specs`` (``policy_specs.Spec``) came from."""
    notes = []
    for sp in specs:
        if sp.kind == "offline":
            sv = sp.policy.saved
            notes.append(
                f"{sp.label}: offline {sv['algo']} {sp.path}, trained on "
                f"{sv.get('dataset', '?')} ({sv['episodes']} episodes, {sv['steps']} "
                f"minibatches, {sv['seconds']} s)"
            )
        if sp.kind == "jax":
            meta = sp.policy.meta
            notes.append(
                f"{sp.label}: jax_ppo {sp.path}, seed {meta.get('seed', '?')}, "
                f"{meta.get('timesteps', '?')} steps, env options "
                f"{json.dumps(sp.env_kwargs, sort_keys=True)}"
            )
        if sp.kind == "learned":
            notes.append(
                f"{sp.label}: {sp.policy.algo} {sp.path}, env options "
                f"{json.dumps(sp.env_kwargs, sort_keys=True)}"
            )
            if sp.policy.caveat:
                notes.append(f"{sp.label}: {sp.policy.caveat}")
    return notes

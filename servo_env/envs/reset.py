"""What a reset may ask for, checked per environment before anything changes.

A reset of environments ``idx`` takes one seed per index (``None`` or an integer
>= 0) and options: ``"scenario"`` (``None`` to draw one, a ``Scenario``, or an
index into a fixed set) and ``"initial_tuning"`` (as in ``EnvConfig``), either one
dict for all (a scenario may then be a list, one per index) or a list of dicts,
one per index.  Errors name the option, the environment and the valid range.

:func:`prepare_reset` then computes the new episodes (the seeds' streams, the scenario
tables, the start at equilibrium and the warm-up interval) as a ``Pending`` call of the
core, which ``EnvCore.commit`` applies.
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding

from servo_env.common.checks import check_options, check_seed, is_int
from servo_env.envs.config import check_initial_tuning
from servo_env.envs.interface import NOMINAL_TUNING
from servo_env.envs.intervals import C_OFF, N_COL
from servo_env.envs.pending import Pending, clone_generator
from servo_env.model.equilibrium import equilibrium
from servo_env.model.packing import A_H, A_ROUTE, A_TIMER, X_V
from servo_env.model.signals import CONST, IN_KIND, IN_PHASE, IN_W, KINDS
from servo_env.scenarios.generators import FixedScenarios
from servo_env.scenarios.scenario import Scenario

RESET_OPTIONS = ("scenario", "initial_tuning")


def check_seeds(idx, seeds) -> list:
    """One validated seed per index (``None`` for all if ``seeds`` is ``None``)."""
    if seeds is None:
        return [None] * len(idx)
    if not isinstance(seeds, (list, tuple, np.ndarray)) or len(seeds) != len(idx):
        raise ValueError(
            f"seeds must be None or a list of one seed per environment reset "
            f"({len(idx)}); got {seeds!r}"
        )
    return [check_seed(s, f"seed for environment {b}") for s, b in zip(seeds, idx, strict=True)]


def reset_options(core, idx, options):
    """``(scenarios, tunings)``: per index, a validated ``Scenario`` or ``None``, and a tuning."""
    n = len(idx)
    cfg = core.cfg
    if isinstance(options, (list, tuple)):
        if len(options) != n:
            raise ValueError(
                f"options must be one dict for all or a list of one dict per "
                f"environment reset ({n}); got a list of {len(options)}"
            )
        per = [
            check_options(o, RESET_OPTIONS, f"options[{b}]")
            for o, b in zip(options, idx, strict=True)
        ]
        scen = [
            resolve_scenario(core, o.get("scenario"), f"options[{b}]['scenario']", b)
            for o, b in zip(per, idx, strict=True)
        ]
        tun = [
            check_initial_tuning(
                o["initial_tuning"],
                cfg.x0_range,
                cfg.p_r_range,
                f"options[{b}]['initial_tuning'] (environment {b})",
            )
            if "initial_tuning" in o
            else cfg.initial_tuning
            for o, b in zip(per, idx, strict=True)
        ]
        return scen, tun
    opts = check_options(options, RESET_OPTIONS, "options")
    sc = opts.get("scenario")
    if isinstance(sc, (list, tuple)):
        if len(sc) != n:
            raise ValueError(
                f"options['scenario'] list must have one entry per "
                f"environment reset ({n}); got {len(sc)}"
            )
        scen = [
            resolve_scenario(core, s, f"options['scenario'][{j}]", b)
            for j, (s, b) in enumerate(zip(sc, idx, strict=True))
        ]
    else:
        scen = [resolve_scenario(core, sc, "options['scenario']", None)] * n
    t = cfg.initial_tuning
    if "initial_tuning" in opts:
        t = check_initial_tuning(
            opts["initial_tuning"], cfg.x0_range, cfg.p_r_range, "options['initial_tuning']"
        )
    return scen, [t] * n


def resolve_scenario(core, sc, name, b):
    """``None`` (draw one), or a validated ``Scenario`` from a scenario or an index."""
    where = "" if b is None else f" (environment {b})"
    if sc is None:
        return None
    gen = core.generator
    if is_int(sc):
        if not isinstance(gen, FixedScenarios):
            raise ValueError(f"{name}{where} may be an index only with a fixed scenario set")
        if not 0 <= sc < len(gen):
            raise ValueError(f"{name}{where} must be in [0, {len(gen) - 1}]; got {sc}")
        sc = gen[int(sc)]
    elif not isinstance(sc, Scenario):
        raise ValueError(f"{name}{where} must be None, a Scenario or an index; got {sc!r}")
    core.require_scenario(sc, f"{name}{where}: scenario {sc.name!r}")
    return sc


def prepare_reset(core, idx, seeds=None, options=None, rngs=None) -> Pending:
    """New episodes for the environments ``idx`` of ``core``, computed, not applied.

    ``core`` an ``envs.core.EnvCore``; ``idx`` distinct indices.

    ``seeds``: ``None`` or one seed per index, each ``None`` or an integer >= 0
    (``checks.SeedError`` otherwise).  ``options``: ``None``, one dict for all
    (``"scenario"``: a ``Scenario``, an index into a fixed set, ``None`` or a list
    of those, one per index; ``"initial_tuning"`` as in :class:`EnvConfig`) or a
    list of such dicts, one per index, each with a single scenario.  ``rngs``:
    the generators to draw from where a seed is ``None`` (default the core's
    own; the single env passes its ``np_random``).  Nothing is drawn from them:
    the draws are made on clones, which the commit installs.
    """
    idx = core.check_idx(idx)
    count = len(idx)
    seeds = check_seeds(idx, seeds)
    scen_list, tuning_list = core.check_reset_options(idx, options)
    rows = core.table.shape[1]
    u0 = np.empty((count, 2))
    angle = np.empty(count)
    tables = np.empty((count, rows, N_COL))
    inp = core.inp[idx]
    new_rngs, new_noise, new_scen = [], [], []
    calib = np.ones((count, 2))
    for j, b in enumerate(idx):
        if seeds[j] is not None:
            g = seeding.np_random(seeds[j])[0]
        else:
            base = core.rngs[b] if rngs is None else rngs[j]
            g = seeding.np_random()[0] if base is None else clone_generator(base)
        ss = np.random.SeedSequence([int(v) for v in g.integers(0, 2**32, size=8, dtype=np.uint64)])
        # A spread's stream is a fourth child: the first three are the same either way.
        s_scen, s_init, s_noise, *s_plant = ss.spawn(3 if core.spread is None else 4)
        if core.spread is not None:
            calib[j] = core.spread.draw(np.random.default_rng(s_plant[0]))
        sc = scen_list[j]
        if sc is None:
            sc = core.generator.sample(
                np.random.default_rng(s_scen), core.cfg.horizon * core.dt, core.dt
            )
        init = np.random.default_rng(s_init)
        ur = init.uniform(-1.0, 1.0, 2)
        angle[j] = init.uniform(0.0, 2 * np.pi)
        # The noise stream is spawned either way (so the other two do not depend on
        # the sensors); its generator is built only if something draws from it.
        new_noise.append(np.random.default_rng(s_noise) if core.sensors.enabled else None)
        t_opt = tuning_list[j]
        if isinstance(t_opt, str):
            u0[j] = ur if t_opt == "random" else core.actions.coordinates(*NOMINAL_TUNING)
        else:
            u0[j] = core.actions.coordinates(t_opt[0], t_opt[1])
        tables[j] = core._build_table(sc, rows)
        inp[j, IN_KIND] = CONST if sc.waveform == "two_step" else KINDS[sc.waveform]
        inp[j, IN_W] = sc.w
        inp[j, IN_PHASE] = sc.phase
        new_rngs.append(g)
        new_scen.append(sc)
    u0 = np.clip(u0, -1.0, 1.0)
    x0, pr = core.actions.x0(u0[:, 0]), core.actions.p_r(u0[:, 1])
    sel = slice(None) if count == core.n and np.array_equal(idx, core._ar) else idx
    row = tables[:, 0]
    # Rest at the equilibrium for the warm-up's offset, at t* = -dt*.  One batched
    # solve (closed form where Newton fails): ``equilibrium`` gives each plant the same
    # bits in any batch, so a start does not depend on batch-mates.
    y0 = equilibrium(
        core._prm_rows(sel, row, x0, pr, calib), row[:, C_OFF], on_failure="closed_form"
    )
    aux = core.state.aux[idx]
    aux[:, A_ROUTE] = np.where(y0[:, X_V] >= 0, 1.0, -1.0)
    aux[:, A_TIMER] = 0.0
    aux[:, A_H] = 0.0
    # Distinct arrays: a commit of the whole batch adopts them as the core's own.
    p = core._compute(
        sel,
        row,
        x0,
        pr,
        u0,
        np.zeros(count),
        np.zeros(count, np.int64),
        np.zeros(count, np.int64),
        np.zeros(count, np.int64),
        y0,
        aux,
        np.full(count, -core.dt_star),
        angle,
        new_noise,
        inp,
        calib,
        warmup=True,
    )
    p.rows["started"] = np.ones(count, dtype=bool)
    p.lists = {"rngs": new_rngs, "noise_rngs": new_noise, "scenarios": new_scen}
    p.tables = tables
    return p

"""What a reset may ask for, checked per environment before anything changes.

A reset of environments ``idx`` takes one seed per index (``None`` or an integer
>= 0) and options: ``"scenario"`` (``None`` to draw one, a ``Scenario``, or an
index into a fixed set) and ``"initial_tuning"`` (as in ``EnvConfig``), either one
dict for all (a scenario may then be a list, one per index) or a list of dicts,
one per index.  Errors name the option, the environment and the valid range.
"""

from __future__ import annotations

import numpy as np

from servo_env.common.checks import check_options, check_seed, is_int
from servo_env.envs.config import check_initial_tuning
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

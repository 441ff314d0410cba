"""The twin's pytrees: what its functions read (:class:`EnvParams`), change (:class:`EnvState`).

Frozen dataclasses registered with ``jax.tree_util.register_dataclass``: every field is
an array (a leaf), so they pass through ``jit``, ``vmap`` and ``lax.scan``; ``.replace``
is ``dataclasses.replace``.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class EnvParams:
    """The arrays the env's functions read (module docstring); made by :func:`make`.

    ``prm`` the plant's base parameter row (``model.packing``); ``tables`` ``(S, H + 1,
    N_COL)`` the scenario bank's tables and ``waves`` ``(S, 3)`` their waveform code,
    ``w*`` and phase; ``atlas`` the spline arrays (``spline.JaxAtlasLookup.arrays``);
    the action map's ``log_x0_range``, ``p_r_range`` and ``relief_sag``; ``step_limits``
    the most a set-point moves per step (``inf`` without rate limits); ``noise_scale``
    (speed, pressure, pressure) and ``ripple`` of the sensors; the reward's ``clip``,
    ``travel_weight`` and ``peak_weight``; ``initial_u`` the initial tuning's
    coordinates when it is fixed.
    """

    prm: jax.Array
    tables: jax.Array
    waves: jax.Array
    atlas: dict
    log_x0_range: jax.Array
    p_r_range: jax.Array
    relief_sag: jax.Array
    step_limits: jax.Array
    rate_limited: jax.Array
    noise_scale: jax.Array
    ripple: jax.Array
    clip: jax.Array
    travel_weight: jax.Array
    peak_weight: jax.Array
    initial_u: jax.Array


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class EnvState:
    """One environment's state: the plant, the set-points, the episode's scenario table.

    ``y`` ``(x_v, p1, p2, phi)``, ``aux`` (DCV route, timer, warm-start step), ``t`` the
    plant's ``t*`` (``-dt*`` at the warm-up), ``k`` the steps taken, ``u`` the applied
    set-points' coordinates, ``x0``/``p_r`` the set-points (``p_r`` the dial),
    ``angle`` the shaft angle, ``n_clipped`` the clipped action components of the
    episode, ``table``/``wave`` the scenario.
    """

    y: jax.Array
    aux: jax.Array
    t: jax.Array
    k: jax.Array
    u: jax.Array
    x0: jax.Array
    p_r: jax.Array
    angle: jax.Array
    n_clipped: jax.Array
    table: jax.Array
    wave: jax.Array

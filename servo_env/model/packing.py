"""The plant's arrays: parameter, state and auxiliary columns, and how to pack them.

A batch of ``n`` plants is a parameter array ``(n, N_PARAM)`` (:func:`pack_params`:
the physical parameters, the tuning, the configuration and the model options of
``docs/model.md``), a state array ``(n, N_STATE)`` ``(x_v, p1, p2, phi)`` and an
auxiliary array ``(n, N_AUX)`` (the DCV route, its timer and the last step size).

The velocity loop is the column ``P_EPS_INV = 1/eps`` (``equations.loop_current``):
0 is open loop (``eps`` infinite, the thesis's runs), so no column holds an infinity.
"""

from __future__ import annotations

import numpy as np

from servo_env.model.orifice import DELTA
from servo_env.model.params import PlantParams, check_finite

CONVENTIONAL, NEW = 0, 1
CONFIGS = {"conventional": CONVENTIONAL, "new": NEW}

# Parameter-array columns.
(
    P_ALPHA,
    P_GAMMA,
    P_CIM,
    P_CEM,
    P_TL,
    P_TAUV,
    P_X0,
    P_PR,
    P_CONFIG,
    P_DELTA,
    P_PHI_EPS,
    P_TDCV,
    P_PCAV,
    P_CAVITATION,
    P_EPS_INV,
) = range(15)
N_PARAM = 15
# State columns.
X_V, P1, P2, PHI = range(4)
N_STATE = 4
# Auxiliary (discrete) state columns: DCV route, time the route has been wrong, last step.
A_ROUTE, A_TIMER, A_H = range(3)
N_AUX = 3

PHI_EPS = 1e-3
P_CAV = -14.6959 / 1000.0  # vacuum, as a fraction of P_s = 1000 psi (gauge)


def config_code(config) -> np.ndarray:
    """``'conventional'``/``'new'`` (or codes 0/1, or an array of either) -> float codes."""
    if isinstance(config, str):
        if config not in CONFIGS:
            raise ValueError(f"config must be one of {sorted(CONFIGS)}; got {config!r}")
        return np.asarray(float(CONFIGS[config]))
    arr = np.asarray(config)
    if arr.dtype.kind in "US":
        bad = [c for c in np.unique(arr) if c not in CONFIGS]
        if bad:
            raise ValueError(f"config must be one of {sorted(CONFIGS)}; got {bad[0]!r}")
        return np.vectorize(CONFIGS.get, otypes=[float])(arr)
    arr = arr.astype(float)
    if not np.all(np.isin(arr, [0.0, 1.0])):
        raise ValueError("config codes must be 0 (conventional) or 1 (new)")
    return arr


def pack_params(
    n: int,
    params: PlantParams | None = None,
    *,
    config="new",
    x0=0.379,
    p_r=0.1,
    delta=DELTA,
    phi_eps=PHI_EPS,
    t_dcv=0.0,
    cavitation=False,
    p_cav=P_CAV,
    eps=None,
) -> np.ndarray:
    """Build a validated ``(n, N_PARAM)`` parameter array; every field broadcasts over ``n``.

    ``cavitation`` (a bool, or an array of them): floor the chamber pressures at
    ``p_cav`` (module docstring); ``False`` (default) is the thesis's equations,
    with no floor, and then ``p_cav`` is unused.  ``eps`` (eq. 5.6, the ratio of the
    maximum error voltage to the maximum feedback voltage): ``None`` (default) is open
    loop, a number closes the velocity loop (:func:`eps_inverse`).  Valid ranges (``ValueError``
    otherwise, naming the argument): ``x0 > 0``, ``0 <= p_r < 1``, ``delta > 0``,
    ``phi_eps > 0``, ``t_dcv >= 0``, ``p_cav < 0``, ``eps`` in ``[EPS_MIN, EPS_MAX]``,
    and those of :class:`PlantParams`.
    """
    params = PlantParams() if params is None else params
    params.validate()
    out = np.empty((n, N_PARAM))
    out[:, P_ALPHA] = params.alpha
    out[:, P_GAMMA] = params.gamma
    out[:, P_CIM] = params.c_im
    out[:, P_CEM] = params.c_em
    out[:, P_TL] = params.t_l
    out[:, P_TAUV] = params.tau_v
    out[:, P_X0] = check_finite("x0", x0, 0.0, lo_open=True)
    out[:, P_PR] = check_finite("p_r", p_r, 0.0, 1.0, hi_open=True)
    out[:, P_CONFIG] = config_code(config)
    out[:, P_DELTA] = check_finite("delta", delta, 0.0, 0.1, lo_open=True)
    out[:, P_PHI_EPS] = check_finite("phi_eps", phi_eps, 0.0, 0.1, lo_open=True)
    out[:, P_TDCV] = check_finite("t_dcv", t_dcv, 0.0, 10.0)
    out[:, P_PCAV] = check_finite("p_cav", p_cav, -1.0, 0.0, hi_open=True)
    out[:, P_CAVITATION] = cavitation_code(cavitation)
    out[:, P_EPS_INV] = eps_inverse(eps)
    return out


# The loop's range: eps = 0.05 is a loop gain of 20 (the loop rings hard there); at
# eps = 1000 the feedback changes the current by 0.1 % and the loop is open in effect.
EPS_MIN, EPS_MAX = 0.05, 1000.0


def eps_inverse(eps) -> np.ndarray:
    """``eps`` (``None``, a number or an array of numbers) -> the column ``1/eps``.

    ``None`` is open loop, ``1/eps = 0``.  A number must lie in ``[EPS_MIN, EPS_MAX]``
    (``ValueError`` naming ``eps`` otherwise).
    """
    if eps is None:
        return np.asarray(0.0)
    if isinstance(eps, bool):
        raise ValueError(f"eps must be None (open loop) or a number; got {eps!r}")
    return 1.0 / check_finite("eps", eps, EPS_MIN, EPS_MAX)


def cavitation_code(cavitation) -> np.ndarray:
    """``cavitation`` (bool or an array of bools) -> 0.0/1.0; anything else is refused."""
    arr = np.asarray(cavitation)
    if arr.dtype != np.bool_:
        raise ValueError(f"cavitation must be a bool (or an array of bools); got {cavitation!r}")
    return arr.astype(float)

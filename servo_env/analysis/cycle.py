"""What the dwell and the periodic search share: one steady cycle's metrics and results.

Per steady cycle (``m`` uniform samples of ``phi``, ``frequency`` module docstring):
the amplitude ratio ``AR = (max phi - min phi) / (2 v_amp)`` with max and min refined
by the parabola through the three samples around each (:func:`parabola_peak`); the
first harmonic ``X_1`` by lock-in and the harmonic distortion (:func:`cycle_metrics`).
The results of both searches are :class:`DwellResult` and :class:`Resonance`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from servo_env.model.equilibrium import equilibrium
from servo_env.model.params import check_finite
from servo_env.model.signals import W_MAX, W_MIN

N_PER_CYCLE = 64
TOL = 1e-4
W_GRID = np.geomspace(0.12, 2.0, 18)


@dataclass
class DwellResult:
    """Steady-state response of each plant of a batch (arrays of shape ``(n,)``)."""

    w: np.ndarray
    ar_db: np.ndarray  # thesis's peak-to-peak amplitude ratio, dB
    gain1_db: np.ndarray  # first-harmonic gain, dB
    phase_deg: np.ndarray  # first-harmonic phase of phi behind v_i, degrees (negative = lag)
    thd: np.ndarray  # harmonic distortion, ratio
    mean_phi: np.ndarray  # mean speed over the cycle
    cycles: np.ndarray  # cycles integrated
    converged: np.ndarray  # bool: steady by the criterion above
    last_cycle: np.ndarray | None = None  # (n, n_per_cycle, 4) states, with keep_cycle

    @classmethod
    def assemble(cls, w, res: dict, cycles, converged, last) -> DwellResult:
        """From the per-plant metrics ``res``, in dB and degrees.

        ``res`` holds ``ar``, ``g1``, ``ph``, ``thd``, ``mean``: ratios and radians, as
        :func:`cycle_metrics` gives them.
        """
        return cls(
            w=w,
            ar_db=20 * np.log10(res["ar"]),
            gain1_db=20 * np.log10(res["g1"]),
            phase_deg=np.degrees(res["ph"]),
            thd=res["thd"],
            mean_phi=res["mean"],
            cycles=cycles,
            converged=converged,
            last_cycle=last,
        )


METRICS = ("ar", "g1", "ph", "thd", "mean")  # what cycle_metrics returns, in order


@dataclass
class Resonance:
    """Peak of the amplitude ratio over frequency, per plant."""

    peak_db: np.ndarray
    w_peak: np.ndarray
    resonant: np.ndarray  # False where the maximum sits at the grid's lowest frequency


METHODS = ("periodic", "dwell")
DEFAULT_METHOD = "dwell"


def drive(n: int, w, v_off, v_amp) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sine drive of ``n`` plants, checked and broadcast: ``(w, v_off, v_amp)``.

    ``ValueError`` naming the argument for ``w`` outside ``[W_MIN, W_MAX]``
    (``model.signals``: the work of a dwell grows as ``1 / w``), ``v_amp`` outside
    ``(0, 1.5]``, ``v_off`` outside ``[-1.5, 1.5]`` or NaN.
    """
    w = np.broadcast_to(check_finite("w (w*)", w, W_MIN, W_MAX), (n,)).astype(float)
    v_amp = np.broadcast_to(check_finite("v_amp", v_amp, 0.0, 1.5, lo_open=True), (n,)).astype(
        float
    )
    v_off = np.broadcast_to(check_finite("v_off", v_off, -1.5, 1.5), (n,)).astype(float)
    return w, v_off, v_amp


def parabola_peak(a, b, c):
    """Vertex of the parabola through ``(-1, a), (0, b), (1, c)`` (uniform spacing).

    ``off = (a - c) / (2 (a - 2b + c))`` where the parabola is concave
    (``a - 2b + c < 0``), else 0; value ``b - (a - c) off / 4``.  Returns
    ``(off, value, concave)``.
    """
    den = a - 2 * b + c
    concave = den < 0
    off = np.where(concave, 0.5 * (a - c) / np.where(concave, den, -1.0), 0.0)
    return off, b - 0.25 * (a - c) * off, concave


def parabola_vertex(xs: np.ndarray, fs: np.ndarray):
    """Vertex ``(x, f)`` of the parabola through three points per row, and a concave flag.

    The points may have any spacing.
    """
    x1, x2, x3 = xs.T
    f1, f2, f3 = fs.T
    d12, d23, d13 = x1 - x2, x2 - x3, x1 - x3
    # Newton form: f = f1 + s1 (x - x1) + c (x - x1)(x - x2).
    s1 = (f1 - f2) / d12
    c = (s1 - (f2 - f3) / d23) / d13
    concave = c < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        xv = np.where(concave, 0.5 * (x1 + x2) - 0.5 * s1 / c, x2)
    fv = f1 + s1 * (xv - x1) + c * (xv - x1) * (xv - x2)
    return xv, fv, concave


def refined_extrema(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Max and min of periodic samples ``x`` ``(n, m)``, parabola-refined."""

    def peak(v):
        k = np.argmax(v, axis=1)
        r = np.arange(len(v))
        m = v.shape[1]
        return parabola_peak(v[r, (k - 1) % m], v[r, k], v[r, (k + 1) % m])[1]

    return peak(x), -peak(-x)


def cycle_metrics(phi: np.ndarray, v_amp: np.ndarray):
    """``(AR, |X_1| / v_amp, phase, THD, mean)`` of one steady cycle ``phi`` ``(n, m)``."""
    m = phi.shape[1]
    hi, lo = refined_extrema(phi)
    ar = (hi - lo) / (2 * v_amp)
    # Samples sit at t_s + (j+1) T/m with t_s a whole number of cycles.
    k = np.arange(11)
    spec = np.fft.rfft(phi, axis=1)[:, :11] * (2.0 / m) * np.exp(-1j * k * 2 * np.pi / m)
    x1 = spec[:, 1]
    g1 = np.abs(x1) / v_amp
    ph = np.angle(1j * x1)
    thd = np.sqrt(np.sum(np.abs(spec[:, 2:]) ** 2, axis=1)) / np.maximum(np.abs(x1), 1e-300)
    return ar, g1, ph, thd, phi.mean(axis=1)


def equilibria(prm: np.ndarray, i: np.ndarray) -> np.ndarray:
    """Equilibria for many rows, solving each distinct (row, i) once."""
    key = np.concatenate([prm, np.asarray(i, dtype=float)[:, None]], axis=1)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    return equilibrium(uniq[:, :-1], uniq[:, -1])[inv.ravel()]

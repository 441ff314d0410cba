"""The atlas's interpolant: two tensor-product B-splines, public and documented.

Every consumer of the atlas -- :meth:`servo_env.atlas.Atlas.query`, the env's
compiled lookup (``servo_env.atlas.lookup``), the oracle's tuning search and the
imitation student's differentiable margin (``agents.baselines.search``, on the basis
matrices of ``servo_env.atlas.basis``, numpy or torch) -- evaluates these splines from
the same knots and coefficients; none refits or copies them.

A :class:`TensorSpline` over ``d`` axes with ``f`` value fields is

    F(x)[q] = sum_{i_1..i_d} C[i_1, ..., i_d, q] B_{1,i_1}(x_1) ... B_{d,i_d}(x_d)

with ``B_{j,i}`` the B-spline basis of degree ``degrees[j]`` on the knots
``knots[j]`` (``scipy.interpolate.NdBSpline`` evaluates it; ``prod(k + 1)`` terms a
point).  ``[lower, upper]`` is the box of the grid's first and last nodes; the
atlas clips its coordinates onto it before evaluating, so it never extrapolates.

:class:`AtlasInterpolant` is the atlas's pair of splines and its coordinates:

* ``tuning``: 6 axes ``(log x0, p_r, v_off, ratio, t_l, T)``, fields
  ``TUNING_FIELDS = (A, -P, G, w_peak)`` with ``A = G - G_c`` the gain advantage;
* ``reference``: 4 axes ``(v_off, ratio, t_l, T)``, fields
  ``REFERENCE_FIELDS = (G_c, P_c, w_c)``, the conventional circuit;

so that the peak margin is ``B = P_c - P = reference[1] + tuning[1]`` and the zone
margin ``min(A, B)``.  :meth:`AtlasInterpolant.coordinates` maps a query
``(x0, p_r, v_off, v_amp, t_l, T)`` to the spline's axes: ``log x0`` and
``ratio = v_amp / v_off``, clipped.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import NdBSpline, make_interp_spline

from servo_env.atlas import fit_cache

TUNING_FIELDS = ("gain_advantage", "neg_peak", "gain", "w_peak")
REFERENCE_FIELDS = ("ref_gain", "ref_peak", "ref_w")


@dataclass(frozen=True)
class TensorSpline:
    """A vector-valued tensor-product B-spline (module docstring for the formula).

    ``knots``: one knot vector per axis; ``coefficients``: ``(n_1, ..., n_d, f)`` with
    ``n_j = len(knots[j]) - degrees[j] - 1``; ``degrees``: per axis; ``lower``,
    ``upper``: the clipping box of the coordinates.
    """

    knots: tuple[np.ndarray, ...]
    coefficients: np.ndarray
    degrees: tuple[int, ...]
    lower: np.ndarray
    upper: np.ndarray
    _spline: NdBSpline = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        """Check that the axes agree (``ValueError``) and build the ``NdBSpline``."""
        d = len(self.knots)
        if not (
            len(self.degrees) == d == len(self.lower) == len(self.upper)
            and self.coefficients.ndim == d + 1
        ):
            raise ValueError(
                f"a {d}-axis spline needs {d} degrees, bounds and a "
                f"{d + 1}-dimensional coefficient array"
            )
        object.__setattr__(
            self, "_spline", NdBSpline(tuple(self.knots), self.coefficients, tuple(self.degrees))
        )

    @classmethod
    def fit(
        cls, points: Sequence[np.ndarray], values: np.ndarray, degrees: Sequence[int]
    ) -> TensorSpline:
        """The interpolating spline through ``values`` at the nodes ``points``, one axis at a time.

        ``values`` is ``(len(p_1), ..., len(p_d), f)``; ``points`` one increasing array per
        axis.

        Interpolation is linear and separable, so fitting 1-D splines along each axis in
        turn (``make_interp_spline``, not-a-knot ends) yields the tensor-product
        coefficients.  An axis with fewer than ``k + 1`` nodes gets degree ``len - 1``.
        """
        knots, c, ks = fit_cache.fitted(points, values, degrees, _fit_axes)
        return cls(
            knots,
            c,
            ks,
            np.array([p[0] for p in points]),
            np.array([p[-1] for p in points]),
        )

    @property
    def ndim(self) -> int:
        """Number of axes ``d``."""
        return len(self.knots)

    def clip(self, x: np.ndarray) -> np.ndarray:
        """Points ``x`` ``(..., d)`` clipped onto ``[lower, upper]``."""
        return np.clip(x, self.lower, self.upper)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """``F(x)`` ``(..., f)`` at points ``x`` ``(..., d)`` inside the box.

        See :meth:`clip`; outside the box the spline extrapolates.
        """
        return self._spline(x)


def _fit_axes(
    points: Sequence[np.ndarray], values: np.ndarray, degrees: Sequence[int]
) -> fit_cache.Fit:
    """``(knots, coefficients, degrees)`` of :meth:`TensorSpline.fit`, computed."""
    c = values
    knots = []
    ks = []
    for ax, (p, k) in enumerate(zip(points, degrees, strict=True)):
        k = min(k, len(p) - 1)
        s = make_interp_spline(p, c, k=k, axis=ax)
        knots.append(s.t)
        ks.append(k)
        c = np.moveaxis(s.c, 0, ax)
    return tuple(knots), c, tuple(ks)


@dataclass(frozen=True)
class AtlasInterpolant:
    """The atlas's two splines and its query coordinates (module docstring)."""

    tuning: TensorSpline
    reference: TensorSpline

    @property
    def lower(self) -> np.ndarray:
        """Lower bounds of ``(log x0, p_r, v_off, ratio, t_l, T)``."""
        return self.tuning.lower

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds of ``(log x0, p_r, v_off, ratio, t_l, T)``."""
        return self.tuning.upper

    def coordinates(
        self,
        x0: ArrayLike,
        p_r: ArrayLike,
        v_off: ArrayLike,
        v_amp: ArrayLike,
        t_l: ArrayLike,
        temperature: ArrayLike,
    ) -> np.ndarray:
        """``(log x0, p_r, v_off, v_amp / v_off, t_l, T)`` ``(..., 6)``, clipped onto the grid.

        The arguments broadcast together.  ``ValueError`` if any is not finite.
        """
        b = np.broadcast_arrays(
            *(np.asarray(v, float) for v in (x0, p_r, v_off, v_amp, t_l, temperature))
        )
        if not all(np.all(np.isfinite(v)) for v in b):
            raise ValueError("atlas query coordinates must be finite")
        pts = np.stack(
            [
                np.log(np.maximum(b[0], 1e-300)),
                b[1],
                b[2],
                b[3] / np.maximum(b[2], 1e-300),
                b[4],
                b[5],
            ],
            axis=-1,
        )
        return np.clip(pts, self.lower, self.upper)

    def components(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(tuning fields, reference fields)`` at coordinates ``pts`` ``(..., 6)``."""
        return self.tuning(pts), self.reference(pts[..., 2:])

    def margins(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gain advantage ``A`` and peak margin ``B = P_c - P`` (dB) at ``pts``."""
        return self.split_margins(*self.components(pts))

    @staticmethod
    def split_margins(v: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B)`` of the fields ``(v, r)`` of :meth:`components`.

        ``A = v[..., 0]``; ``B = P_c - P = r[..., 1] + v[..., 1]``, the reference's
        ``P_c`` plus the tuning's ``-P``.
        """
        return v[..., 0], r[..., 1] + v[..., 1]

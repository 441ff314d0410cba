"""The best tuning for a condition, searched in the zone atlas: fast enough for every step.

The oracle and ``zone-adaptive`` controllers need, at every step and for every
environment, the tuning ``(x0, p_r)`` of largest zone margin
``min(A, B)`` (``A = G - G_c``, ``B = P_c - P``) at that step's condition
``(v_off, v_amp, t_l, T)``.  The atlas interpolates ``A`` and ``-P`` with a
tensor-product B-spline over ``(log x0, p_r, v_off, ratio, t_l, T)``, and the
reference's ``P_c`` with its own spline over the condition (``B = P_c + (-P)``)::

    F(u) = sum_{a,b,c,d,e,f} C[a,b,c,d,e,f] B_a(log x0) B_b(p_r) B_c(v_off) B_d(ratio)
                                           B_e(t_l) B_f(T)

For a fixed condition the last four sums collapse into a 2-D spline in the tuning,
``S[a, b] = sum_{c..f} C[a,b,c,d,e,f] B_c B_d B_e B_f`` -- one contraction per
condition, plus ``P_c`` on every ``-P`` coefficient -- and on a fixed candidate grid
the margins of every candidate are two small matrix products, ``Bx S Bp^T``, with
the candidates' basis matrices ``Bx``, ``Bp`` computed once. :class:`TuningSearch`
does exactly that for 48 x 26 candidates (``log x0`` x ``p_r`` over the atlas's
range; the zone table is this search without refinement), then refines ``rounds`` times
on a ``local`` x ``local`` grid one
candidate cell either side of the best point, each round a third of the last. The
interpolant is the atlas's own (``Atlas.interpolant``: knots, coefficients and the
clipping of coordinates onto the grid are read from it, nothing refitted); agreement
with ``Atlas.margin``, the env's compiled lookup and :func:`margin_torch` is tested.
"""

from __future__ import annotations

import numpy as np

from servo_env.atlas.atlas import Atlas
from servo_env.atlas.basis import design_matrix, design_matrix_torch
from servo_env.atlas.quantities import zone_quantities

N_X0, N_PR = 48, 26  # candidates: log x0 x p_r over the atlas's range
FIELDS = (0, 1)  # gain advantage and -P: the atlas spline's first two columns


class TuningSearch:
    """Best ``(x0, p_r, margin)`` per condition in ``atlas`` (module docstring)."""

    def __init__(self, atlas: Atlas, *, local: int = 7, rounds: int = 2):
        self.atlas = atlas
        interp = atlas.interpolant
        sp = interp.tuning
        self.reference = interp.reference
        self.t, self.k = sp.knots, [int(v) for v in sp.degrees]
        c = sp.coefficients[..., list(FIELDS)]  # (n_x0, n_pr, n_voff, n_ratio, n_tl, n_T, 2)
        self.tshape = c.shape[:2]
        # (condition coefficients, field x tuning coefficients): a slice is one matmul.
        self.cmat = np.ascontiguousarray(
            np.transpose(c, (2, 3, 4, 5, 6, 0, 1)).reshape(int(np.prod(c.shape[2:6])), -1)
        )
        self.lo, self.hi = interp.lower, interp.upper
        self.lx = np.linspace(self.lo[0], self.hi[0], N_X0)
        self.pr = np.linspace(self.lo[1], self.hi[1], N_PR)
        self.bx = design_matrix(self.lx, self.t[0], self.k[0])
        self.bp = design_matrix(self.pr, self.t[1], self.k[1])
        self.local, self.rounds = local, rounds

    def candidates(self) -> tuple[np.ndarray, np.ndarray]:
        """The candidate tunings ``(x0, p_r)``, ``N_X0 * N_PR`` of them, ``x0``-major."""
        lx, pr = np.meshgrid(self.lx, self.pr, indexing="ij")
        return np.exp(lx.ravel()), pr.ravel()

    def slices(self, v_off, v_amp, t_l, temperature) -> np.ndarray:
        """``S`` ``(n, 2, n_x0_coef, n_pr_coef)``: the 2-D tuning spline of each condition."""
        v_off = np.asarray(v_off, float)
        pts = np.stack(
            [
                v_off,
                np.asarray(v_amp, float) / np.maximum(v_off, 1e-300),
                np.asarray(t_l, float),
                np.asarray(temperature, float),
            ],
            axis=-1,
        )
        if not np.all(np.isfinite(pts)):
            raise ValueError("conditions must be finite")
        pts = np.clip(pts, self.lo[2:], self.hi[2:])
        w = [design_matrix(pts[:, j], self.t[2 + j], self.k[2 + j]) for j in range(4)]
        n = len(pts)
        outer = (
            w[0][:, :, None, None, None]
            * w[1][:, None, :, None, None]
            * w[2][:, None, None, :, None]
            * w[3][:, None, None, None, :]
        )
        s = (outer.reshape(n, -1) @ self.cmat).reshape(n, 2, *self.tshape)
        # B = P_c - P: the B-splines sum to one, so adding the condition's reference
        # peak to every coefficient of the -P slice adds it to the function.
        s[:, 1] += self.reference(pts)[:, 1][:, None, None]
        return s

    def __call__(self, v_off, v_amp, t_l, temperature):
        """Best ``(x0, p_r, margin)``, arrays over the (broadcast) conditions."""
        b = np.broadcast_arrays(
            *(np.asarray(v, float).ravel() for v in (v_off, v_amp, t_l, temperature))
        )
        return self.best(self.slices(*b))

    def best(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Best ``(x0, p_r, margin)`` of the tuning splines ``s`` of :meth:`slices`."""
        n = len(s)
        vals = self.bx @ s @ self.bp.T  # (n, 2, N_X0, N_PR)
        m = zone_quantities(vals[:, 0], vals[:, 1])["margin"].reshape(n, -1)
        k = np.argmax(m, axis=1)
        r = np.arange(n)
        best_lx = self.lx[k // N_PR]
        best_pr = self.pr[k % N_PR]
        best_m = m[r, k]
        hx = self.lx[1] - self.lx[0]
        hp = self.pr[1] - self.pr[0]
        u = np.linspace(-1.0, 1.0, self.local)
        for _ in range(self.rounds):
            lx = np.clip(best_lx[:, None] + hx * u[None], self.lo[0], self.hi[0])
            pr = np.clip(best_pr[:, None] + hp * u[None], self.lo[1], self.hi[1])
            bx = design_matrix(lx.ravel(), self.t[0], self.k[0]).reshape(n, self.local, -1)
            bp = design_matrix(pr.ravel(), self.t[1], self.k[1]).reshape(n, self.local, -1)
            v = bx[:, None] @ s @ np.swapaxes(bp, 1, 2)[:, None]  # (n, 2, local, local)
            mm = zone_quantities(v[:, 0], v[:, 1])["margin"].reshape(n, -1)
            j = np.argmax(mm, axis=1)
            better = mm[r, j] > best_m
            best_lx = np.where(better, lx[r, j // self.local], best_lx)
            best_pr = np.where(better, pr[r, j % self.local], best_pr)
            best_m = np.where(better, mm[r, j], best_m)
            hx, hp = hx / 3, hp / 3
        return np.exp(best_lx), best_pr, best_m

    def _clipped(self, x0, p_r) -> tuple[np.ndarray, np.ndarray]:
        """Tuning coordinates ``(log x0, p_r)`` clipped onto the atlas's range, as it does."""
        lx = np.clip(np.log(np.asarray(x0, float)), self.lo[0], self.hi[0])
        return lx, np.clip(np.asarray(p_r, float), self.lo[1], self.hi[1])

    def on_grid(self, s: np.ndarray, x0, p_r) -> np.ndarray:
        """``(A, B)`` ``(n, 2, len(x0), len(p_r))`` of splines ``s`` on the grid ``x0 x p_r``."""
        lx, pr = self._clipped(x0, p_r)
        return (
            design_matrix(lx, self.t[0], self.k[0]) @ s @ design_matrix(pr, self.t[1], self.k[1]).T
        )

    def on_grids(self, s: np.ndarray, x0s, p_rs) -> list[np.ndarray]:
        """:meth:`on_grid` of each spline ``s[i]`` on its own grid ``x0s[i] x p_rs[i]``.

        One design matrix per axis for all the grids (the same rows as one grid's).
        """
        lx, pr = self._clipped(np.concatenate(x0s), np.concatenate(p_rs))
        bx = design_matrix(lx, self.t[0], self.k[0])
        bp = design_matrix(pr, self.t[1], self.k[1])
        ix = np.cumsum([0, *(len(a) for a in x0s)])
        ip = np.cumsum([0, *(len(a) for a in p_rs)])
        return [bx[ix[i] : ix[i + 1]] @ s[i] @ bp[ip[i] : ip[i + 1]].T for i in range(len(x0s))]

    def at_each(self, s: np.ndarray, x0, p_r) -> np.ndarray:
        """``(A, B)`` ``(n, 2, m)`` of each spline ``s[i]`` at its tunings ``(x0[i], p_r[i])``.

        ``x0``, ``p_r`` ``(n, m)``: :meth:`at` of ``m`` tunings per spline, without
        repeating the splines.
        """
        n, m = np.shape(x0)
        lx, pr = self._clipped(np.ravel(x0), np.ravel(p_r))
        # the basis of each distinct coordinate once: tunings on a lattice share them
        ux, ix = np.unique(lx, return_inverse=True)
        up, ip = np.unique(pr, return_inverse=True)
        bx = design_matrix(ux, self.t[0], self.k[0])[ix].reshape(n, 1, m, -1)
        bp = design_matrix(up, self.t[1], self.k[1])[ip].reshape(n, 1, m, -1)
        return np.sum((bx @ s) * bp, axis=-1)

    def at(self, s: np.ndarray, x0, p_r) -> np.ndarray:
        """``(A, B)`` ``(n, 2)`` of each spline ``s[i]`` at its own tuning ``(x0[i], p_r[i])``."""
        lx, pr = self._clipped(x0, p_r)
        bx = design_matrix(lx, self.t[0], self.k[0])
        bp = design_matrix(pr, self.t[1], self.k[1])
        return np.einsum("nc,nfcd,nd->nf", bx, s, bp)


def margin_torch(search: TuningSearch, slices, log_x0, p_r):
    """``(A, B)`` of each sample's 2-D tuning spline ``slices`` at ``(log x0, p_r)``.

    ``slices`` is ``(n, 2, nx, np)``; torch tensors, clipped onto the atlas's range as the
    atlas does: the atlas's own interpolant, differentiable in the tuning.
    """
    bx = design_matrix_torch(log_x0, search.t[0], search.k[0])
    bp = design_matrix_torch(p_r, search.t[1], search.k[1])
    v = (bx[:, None, :, None] * slices * bp[:, None, None, :]).sum(dim=(2, 3))
    return v[:, 0], v[:, 1]

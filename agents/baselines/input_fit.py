"""The input's offset and amplitude from a least-squares fit of the command window.

The env drives the servovalve with ``i(t) = (v_off + b t) + (v_amp + e t) sin(w t + phi)``
(``servo_env.model.signals.command``): offset and amplitude ramp linearly between the
scenario's breakpoints.  The envelope of a window (``(max + min) / 2``,
``(max - min) / 2``) blends the window's whole ramp into one value; a fit of the
waveform itself names the condition at one instant.  With ``tau`` the time from the
window's newest sample, scaled by the window's span ``S``, and ``s = tau / S``,

    i(tau) = a + b s + (C + E s) sin(w tau) + (D + F s) cos(w tau)

is linear in ``(a, b, C, D, E, F)`` for a given ``w``: least squares on a grid of ``w``
(spacing :data:`W_STEP`), then golden-section search on the best grid cell's bracket.
At the middle of the interval about to run (``s_m = m h / (2 S)``: the env scores a
tuning at the condition in the middle of the interval it is applied over, one
interval after the newest sample) the input is

    v_off = a + b s_m,    v_amp = hypot(C + E s_m, D + F s_m):

the ramps extrapolated half an interval past the window, exact up to the next
breakpoint.

The fit is trusted where its root-mean-square residual is below ``tol`` (the
command is the computer's own output, without sensor noise, so a sine holds to
rounding); elsewhere -- another waveform, a breakpoint inside the window, a
frequency outside ``w_range`` -- the caller keeps the envelope.  Windows of fewer
than two control intervals are not fitted: over less than one interval a slow sine
and the ramp terms cannot be told apart.
"""

from __future__ import annotations

import numpy as np

from servo_env.common.checks import check_int, check_pair, check_real

W_STEP = 0.02  # of the frequency grid, in rad per t*: a quarter of 2 pi / S at 4 intervals
GOLDEN_ITERS = 24  # bracket 2 W_STEP * 0.618**24: 3e-7 rad per t*
RIDGE = 1e-12  # of the normal equations (the basis is scaled to order one)


class SineFit:
    """Least-squares sine fit of command windows (module docstring), batched over envs.

    ``h``: sample spacing in ``t*``; ``m``: samples per control interval;
    ``w_range``: the frequencies searched, ``(low, high)`` rad per ``t*``;
    ``tol``: the largest RMS residual (command units) of a trusted fit.
    """

    def __init__(self, h: float, m: int, w_range=(0.05, 3.0), tol: float = 1e-4):
        self.h = check_real("h", h, 0.0, lo_open=True)
        self.m = check_int("m", m, 1, 256)  # EnvConfig.n_samples' range
        lo, hi = check_pair("w_range", w_range, what="(low, high)")
        if not 0.0 < lo < hi:
            raise ValueError(f"w_range must be (low, high) with 0 < low < high; got {w_range!r}")
        self.w_range = (lo, hi)
        self.tol = check_real("tol", tol, 0.0, lo_open=True)
        n_grid = max(3, int(np.ceil((hi - lo) / W_STEP)) + 1)
        self.grid = np.linspace(lo, hi, n_grid)

    def _basis(self, w: np.ndarray, tau: np.ndarray, span: float) -> np.ndarray:
        """``(..., L, 6)`` columns ``1, s, sin, cos, s sin, s cos`` at frequencies ``w``."""
        wt = w[..., None] * tau
        sn, cs = np.sin(wt), np.cos(wt)
        s = np.broadcast_to(tau / span, sn.shape)
        return np.stack([np.ones_like(sn), s, sn, cs, s * sn, s * cs], axis=-1)

    def _solve(self, w, y, valid, tau, span):
        """Coefficients ``(..., n, 6)`` and residual sums of squares ``(..., n)``."""
        b = self._basis(w, tau, span) * valid[..., None]
        bt = np.swapaxes(b, -1, -2)
        a = bt @ b + RIDGE * np.eye(6)
        coef = np.linalg.solve(a, bt @ y[..., None])
        res = (b @ coef)[..., 0] - y
        coef = coef[..., 0]
        return coef, (res * res * valid).sum(axis=-1)

    def _golden(self, lo, hi, yv, vm, tau, span, iters):
        """Golden-section search of the residual over ``[lo, hi]`` per env; the best ``w``."""
        phi = (np.sqrt(5.0) - 1.0) / 2.0
        a, b = hi - phi * (hi - lo), lo + phi * (hi - lo)
        fa = self._solve(a, yv, vm, tau, span)[1]
        fb = self._solve(b, yv, vm, tau, span)[1]
        for _ in range(iters):
            left = fa < fb  # the minimum lies in [lo, b]
            hi = np.where(left, b, hi)
            lo = np.where(left, lo, a)
            new = np.where(left, hi - phi * (hi - lo), lo + phi * (hi - lo))
            fn = self._solve(new, yv, vm, tau, span)[1]
            a, b = np.where(left, new, b), np.where(left, a, new)
            fa, fb = np.where(left, fn, fb), np.where(left, fa, fn)
        return np.where(fa < fb, a, b)

    def fit(self, y: np.ndarray, valid: np.ndarray, w_hint: np.ndarray | None = None) -> dict:
        """Fit windows ``y`` ``(n, L)`` (newest sample last) on their ``valid`` samples.

        Where the whole window does not hold a sine (a breakpoint inside it), its newest
        intervals are fitted alone, one interval fewer at a time down to two.
        ``w_hint`` ``(n,)``: a frequency each env's last fit found (NaN: none); the
        search starts in the grid cells around it, and falls back to the whole grid
        where that fit does not hold.  Returns arrays ``(n,)``: ``v_off``, ``v_amp``
        (at the coming interval's middle), ``w``, ``rms``, ``ok`` (a fit of at least
        two intervals with ``rms <= tol``) and ``intervals`` (how many it used);
        ``v_off``, ``v_amp`` are NaN where not ``ok``; and ``coef`` ``(n, 6)``, the
        fit's ``(a, b, C, D, E, F)`` (module docstring; ``s = tau / span``, ``span`` the
        window's, also returned), from which the input can be extrapolated past the
        window.
        """
        y = np.asarray(y, float)
        valid = np.asarray(valid, bool)
        n, length = y.shape
        if valid.shape != y.shape:
            raise ValueError(f"valid must have y's shape {y.shape}; got {valid.shape}")
        out = {k: np.full(n, np.nan) for k in ("v_off", "v_amp", "w", "rms")}
        out["ok"] = np.zeros(n, dtype=bool)
        out["intervals"] = np.zeros(n, dtype=int)
        out["coef"] = np.full((n, 6), np.nan)
        out["span"] = length * self.h
        hint = np.full(n, np.nan) if w_hint is None else np.array(w_hint, float)
        held = valid.sum(axis=1) // self.m
        recent = np.arange(length)[None, :] >= length - self.m * np.arange(held.max() + 1)[:, None]
        for keep in range(int(held.max()), 1, -1):
            todo = ~out["ok"] & (held >= keep)
            if todo.any():
                self._fit_some(np.flatnonzero(todo), y, valid & recent[keep], hint, keep, out)
        return out

    def _fit_some(self, idx, y, valid, hint, keep, out) -> None:
        """Fit envs ``idx`` on ``valid`` (``keep`` intervals); write the fits that hold."""
        every = idx
        length = y.shape[1]
        tau = (np.arange(length) - (length - 1)) * self.h
        span = length * self.h
        s_m = 0.5 * self.m * self.h / span
        lo_w, hi_w = self.w_range
        g = self.grid
        for warm in (True, False):
            idx = every[~out["ok"][every]]
            if warm:
                idx = idx[np.isfinite(hint[idx])]
            if not len(idx):
                continue
            vi = valid[idx].astype(float)
            yi = np.where(valid[idx], y[idx], 0.0)
            if warm:
                lo = np.maximum(hint[idx] - W_STEP, lo_w)
                hi = np.minimum(hint[idx] + W_STEP, hi_w)
            else:
                _, rss = self._solve(
                    np.broadcast_to(g[:, None], (len(g), len(idx))), yi[None], vi[None], tau, span
                )
                best = np.clip(rss.argmin(axis=0), 1, len(g) - 2)
                lo, hi = g[best - 1], g[best + 1]
            w = self._golden(lo, hi, yi, vi, tau, span, GOLDEN_ITERS)
            coef, rss = self._solve(w, yi, vi, tau, span)
            rms = np.sqrt(rss / vi.sum(axis=1))
            good = rms <= self.tol
            if not warm:  # a cold fit that fails still reports its residual
                out["w"][idx], out["rms"][idx] = w, rms
            idx, w, coef, rms = idx[good], w[good], coef[good], rms[good]
            out["w"][idx], out["rms"][idx] = w, rms
            out["v_off"][idx] = coef[:, 0] + coef[:, 1] * s_m
            cos_part, sin_part = coef[:, 2] + coef[:, 4] * s_m, coef[:, 3] + coef[:, 5] * s_m
            out["v_amp"][idx] = np.hypot(cos_part, sin_part)
            out["ok"][idx] = True
            out["coef"][idx] = coef
            out["intervals"][idx] = keep
            hint[idx] = w

"""Drawing an episode of servo_env/ServoTuning-v1: speed, pressures, command, tuning, zone margin.

:class:`EpisodeHistory` collects, per step, the samples the tuner observed and
the step's ``info``; :func:`draw_episode` draws them with matplotlib (Agg, no
display needed) into an RGB ``uint8`` array of shape ``(H, W, 3)``:

1. speed ``phi`` (as measured: with sensor noise and ripple, if any);
2. chamber pressures ``p1``, ``p2``;
3. the command ``v_i``;
4. the set-points ``x0`` and ``p_r`` applied (``p_r`` on the right axis);
5. the zone margin (dB) of each step, with the zone (``>= 0``) shaded.

:class:`HumanViewer` shows the image in a matplotlib window (``render_mode="human"``).
"""

from __future__ import annotations

from typing import Any

import numpy as np


class EpisodeHistory:
    """Per-step record of one episode (time in rig seconds)."""

    def __init__(self, dt: float) -> None:
        self.dt = dt
        # per step: the samples' times and readings (arrays of m), then one value each
        self.t: list[np.ndarray] = []
        self.phi: list[np.ndarray] = []
        self.p1: list[np.ndarray] = []
        self.p2: list[np.ndarray] = []
        self.cmd: list[np.ndarray] = []
        self.step_t: list[float] = []
        self.x0: list[float] = []
        self.p_r: list[float] = []
        self.margin: list[float] = []
        self.reward: list[float] = []

    def append(
        self,
        k: int,
        readings: np.ndarray,
        cmd: np.ndarray,
        info: dict[str, Any],
        reward: float | None,
    ) -> None:
        """Record step ``k``: its samples, at ``(k - 1 + i / m) dt`` for ``i = 1..m``, and info.

        ``readings`` holds ``phi, p1, p2`` as columns; ``reward`` ``None`` (at reset) is kept
        as nan.
        """
        m = len(cmd)
        t = (k - 1 + np.arange(1, m + 1) / m) * self.dt
        self.t.append(t)
        self.phi.append(readings[:, 0].copy())
        self.p1.append(readings[:, 1].copy())
        self.p2.append(readings[:, 2].copy())
        self.cmd.append(np.asarray(cmd).copy())
        self.step_t.append(k * self.dt)
        self.x0.append(info["tuning"]["x0"])
        self.p_r.append(info["tuning"]["p_r"])
        self.margin.append(info["zone_margin_db"])
        self.reward.append(np.nan if reward is None else reward)

    def __len__(self) -> int:
        """The number of steps recorded."""
        return len(self.step_t)


def draw_episode(h: EpisodeHistory, size=(800, 720), dpi=100) -> np.ndarray:
    """The episode so far as an RGB image (module docstring)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    axs = fig.subplots(5, 1, sharex=True)
    t = np.concatenate(h.t) if h.t else np.zeros(0)

    def cat(v):
        return np.concatenate(v) if v else np.zeros(0)

    axs[0].plot(t, cat(h.phi), lw=0.8, color="tab:blue")
    axs[0].set_ylabel("speed phi")
    axs[1].plot(t, cat(h.p1), lw=0.8, label="p1")
    axs[1].plot(t, cat(h.p2), lw=0.8, label="p2")
    axs[1].set_ylabel("pressure")
    axs[1].legend(loc="upper right", fontsize=7)
    axs[2].plot(t, cat(h.cmd), lw=0.8, color="tab:green")
    axs[2].set_ylabel("command")
    st = np.asarray(h.step_t)
    axs[3].step(st, h.x0, where="post", color="tab:purple", label="x0")
    axs[3].set_ylabel("x0", color="tab:purple")
    ax2 = axs[3].twinx()
    ax2.step(st, h.p_r, where="post", color="tab:orange", label="p_r")
    ax2.set_ylabel("p_r", color="tab:orange")
    mg = np.asarray(h.margin, dtype=float)
    axs[4].axhspan(0, max(1.0, np.nanmax(mg) if mg.size else 1.0), color="tab:green", alpha=0.15)
    axs[4].plot(st, mg, "o-", ms=2, lw=0.8, color="k")
    axs[4].axhline(0, color="tab:green", lw=0.8)
    axs[4].set_ylabel("zone margin dB")
    axs[4].set_xlabel("rig time [s]")
    if mg.size:
        lo = float(np.nanmin(mg))
        axs[4].set_ylim(max(lo, -12.0) - 0.5, max(1.0, float(np.nanmax(mg))) + 0.5)
    fig.suptitle(f"servo_env/ServoTuning-v1, step {len(h) - 1}", fontsize=9)
    fig.tight_layout()
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
    return img


class HumanViewer:
    """A matplotlib window showing successive frames."""

    def __init__(self):
        import matplotlib.pyplot as plt

        self._plt = plt
        plt.ion()
        self.fig, self.ax = plt.subplots()
        self.ax.axis("off")
        self.im = None

    def show(self, img: np.ndarray):
        """Show ``img``, in place of the previous frame."""
        if self.im is None:
            self.im = self.ax.imshow(img)
        else:
            self.im.set_data(img)
        self.fig.canvas.draw_idle()
        self._plt.pause(0.001)

    def close(self):
        """Close the window."""
        self._plt.close(self.fig)

"""The pictures the site's home and env pages open with (``make figures``).

* ``docs/figures/circuit.png``: the new configuration's circuit, drawn here: supply,
  servovalve, motor and load, and the return line throttled by the metering orifice
  ``x0`` and the relief valve set to ``p_r``;
* ``docs/figures/episode.png``: one test episode of ServoTuning-v1 as the env's own
  ``render()`` draws it (``render_mode="rgb_array"``), tuned each step by ``zone-oracle``
  (the atlas's best tuning at the condition of the interval just run).

    .venv/bin/python docs/pictures.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib import patches

FIGURES = Path(__file__).resolve().parent / "figures"
EPISODE = 0  # of the test scenarios


def _box(ax, xy, w, h, text, **kw):
    ax.add_patch(patches.FancyBboxPatch(xy, w, h, boxstyle="round,pad=0.02", fill=False, lw=1.5))
    ax.text(xy[0] + w / 2, xy[1] + h / 2, text, ha="center", va="center", **kw)


def _line(ax, xs, ys, **kw):
    ax.plot(xs, ys, color="k", lw=1.5, **kw)


def draw_circuit(path: Path) -> None:
    """The schematic of the module docstring, at ``path``."""
    fig, ax = plt.subplots(figsize=(8.0, 3.6))
    ax.set_xlim(0, 10)
    ax.set_ylim(-0.35, 4.5)
    ax.axis("off")
    _box(ax, (0.3, 2.8), 1.6, 1.0, "supply\n$P_s$")
    _box(ax, (3.0, 2.6), 2.0, 1.4, "servovalve\nspool $x_v$ ($i$)")
    _box(ax, (6.6, 2.6), 1.5, 1.4, "motor\n$\\phi$")
    _box(ax, (8.6, 2.85), 1.2, 0.9, "load\n$T_L$, $J$", fontsize=9)
    _line(ax, [1.9, 3.0], [3.3, 3.3])
    _line(ax, [5.0, 6.6], [3.6, 3.6])
    _line(ax, [5.0, 6.6], [3.0, 3.0])
    ax.text(5.8, 3.72, "$p_1$", ha="center")
    ax.text(5.8, 2.72, "$p_2$", ha="center", va="top")
    _line(ax, [8.1, 8.6], [3.3, 3.3], ls="--")
    # the return line: orifice x0 and relief valve p_r to tank
    _line(ax, [4.0, 4.0], [2.6, 1.6])
    ax.add_patch(patches.Polygon([[3.7, 1.6], [4.3, 1.6], [4.0, 1.2]], fill=False, lw=1.5))
    ax.text(4.45, 1.4, "metering orifice $x_0$", va="center")
    _line(ax, [4.0, 4.0], [1.2, 0.9])
    _box(ax, (3.45, 0.35), 1.1, 0.55, "relief $p_r$", fontsize=9)
    _line(ax, [4.0, 4.0], [0.35, 0.05])
    ax.text(4.0, 0.0, "tank", ha="center", va="top", fontsize=9)
    ax.text(
        0.3,
        1.0,
        "new configuration:\nthe return line throttled,\nthe back pressure held",
        fontsize=9,
        va="center",
    )
    ax.set_title("The servovalve-driven motor of Leung (1989), new configuration", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def episode_image() -> np.ndarray:
    """The rendered test episode of the module docstring, RGB ``(H, W, 3)``."""
    import gymnasium as gym

    import servo_env  # noqa: F401  (registers the env)
    from agents.common import registry, scenario_sets
    from servo_env.envs.sb3 import ServoTuningVecEnv

    scenarios, _ = scenario_sets.load("test")
    env = gym.make("servo_env/ServoTuning-v1", render_mode="rgb_array")
    # the oracle reads the infos' true condition; its atlas and action map are the env's
    oracle = registry.make("zone-oracle", ServoTuningVecEnv(num_envs=1))
    _, info = env.reset(seed=2026 + EPISODE, options={"scenario": scenarios[EPISODE]})
    done = False
    while not done:
        action = oracle.oracle_actions([info])[0]
        _, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    img = env.render()
    env.close()
    return img


def main() -> int:
    FIGURES.mkdir(exist_ok=True)
    draw_circuit(FIGURES / "circuit.png")
    plt.imsave(FIGURES / "episode.png", episode_image())
    print(f"wrote {FIGURES / 'circuit.png'} and {FIGURES / 'episode.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The benchmark's figures: per-episode strips, one episode's traces, the tunings.

Each policy keeps one colour in every figure (:func:`colour_map`); the seeds
``NAME.sN`` of a policy share it.  Figures are written atomically as PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agents.benchmark.report import REFERENCE, base_name, group_mask, group_names, pool
from agents.common.metrics import KEY_METRICS
from servo_env.common.fileio import atomic_write

# One colour per policy in every figure; learned policies take the rest in order.
COLOURS = {
    "conventional": "0.5",
    "fixed": "tab:brown",
    "zone-table": "tab:blue",
    "zone-adaptive": "tab:orange",
    "zone-oracle": "black",
}
SPARE = (
    "tab:green",
    "tab:red",
    "tab:purple",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
    "navy",
    "lime",  # not gold: beside tab:olive, the two yellows read as one
    "teal",
    "magenta",
    "gold",
    "maroon",
)


def colour_map(names) -> dict:
    """A colour per label; the seeds ``NAME.sN`` of a policy share its colour."""
    out, base_col, k = {}, dict(COLOURS), 0
    for n in names:
        base = base_name(n)
        if base not in base_col:
            base_col[base] = SPARE[k % len(SPARE)]
            k += 1
        out[n] = base_col[base]
    return out


def save_figure(fig, path) -> None:
    """Write ``fig`` as a PNG at ``path``, atomically (``fileio.atomic_write``)."""
    with atomic_write(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


# Held tunings that miss the zone by far: they would set the margin axis and squeeze
# the band where the tuners differ, so the axis ignores them and their points below
# it are drawn on its edge as triangles.
FAR = ("fixed",)


def _margin_limits(pooled: dict, names) -> tuple[float, float] | None:
    """The margin axis: every episode of every policy not in :data:`FAR`, padded 5 %."""
    vals = [pooled[n]["zone_margin_db"].mean(axis=0) for n in names if n not in FAR]
    if not vals:
        return None
    lo, hi = float(min(v.min() for v in vals)), float(max(v.max() for v in vals))
    pad = 0.05 * max(hi - lo, 1e-3)
    return lo - pad, hi + pad


def unique_labels(ax) -> tuple[list, list]:
    """The legend's handles and labels, one per policy: seeds ``NAME.sN`` become ``NAME``."""
    seen: dict[str, object] = {}
    for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
        seen.setdefault(base_name(lab), h)
    return list(seen.values()), list(seen)


def plot_episodes(metrics: dict, groups, path: Path) -> None:
    """Per-episode time in zone and margin by policy and group (strips over boxes).

    The margin axis spans the policies not in :data:`FAR`; their points beyond it sit
    on its edge as triangles, counted in the panel's title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pooled, _ = pool(metrics)
    names = [n for n in pooled if n != REFERENCE]
    col = colour_map(pooled)
    gnames = [g for g in group_names(groups) if g != "all"] or ["all"]
    fig, axes = plt.subplots(2, 1, figsize=(max(7, 1.3 * len(names) * len(gnames)), 7))
    rng = np.random.default_rng(0)
    lim = _margin_limits(pooled, names)
    clipped = 0
    for ax, k, lab in zip(axes, KEY_METRICS, ("time in zone [%]", "zone margin [dB]"), strict=True):
        pos, ticks = 0, []
        for gi, g in enumerate(gnames):
            sel = group_mask(groups, g)
            for n in names:
                v = pooled[n][k][:, sel].mean(axis=0)
                ax.boxplot(
                    [v],
                    positions=[pos],
                    widths=0.6,
                    showfliers=False,
                    medianprops={"color": col[n]},
                )
                x = pos + rng.uniform(-0.2, 0.2, len(v))
                if k == "zone_margin_db" and lim is not None:
                    out = v < lim[0]
                    clipped += int(out.sum())
                    ax.scatter(x[out], np.full(out.sum(), lim[0]), s=16, marker="v", color=col[n])
                    x, v = x[~out], v[~out]
                ax.scatter(x, v, s=9, color=col[n], alpha=0.7)
                ticks.append((pos, f"{n}\n{g}"))
                pos += 1
            if gi < len(gnames) - 1:
                ax.axvline(pos - 0.5 + 0.5, color="0.8", lw=0.8)
                pos += 1
        ax.set_xticks([p for p, _ in ticks], [t for _, t in ticks], fontsize=7)
        ax.set_ylabel(lab)
        if k == "zone_margin_db":
            ax.axhline(0, color="k", lw=0.8)
            if lim is not None:
                ax.set_ylim(*lim)
                if clipped:
                    ax.set_title(
                        f"{clipped} episodes of {', '.join(FAR)} lie below the axis "
                        "(triangles on its edge)",
                        fontsize=8,
                    )
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_title(
        "per episode (mean over runs): the conventional reference is 100 % and 0 dB by definition",
        fontsize=9,
    )
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


JUMP = {"v_off": 0.015, "v_amp": 0.015, "t_l": 0.03}  # per step: faster than any ramp


def _jumps(rec, episode):
    """Steps where the condition jumps: a channel moves more in one step than a ramp does.

    The random scenarios' ramps move ``v_off`` by at most ~0.007 a step.
    """
    d = np.stack([np.abs(np.diff(rec[k][episode])) > v for k, v in JUMP.items()])
    return np.flatnonzero(d.any(axis=0)) + 1


def plot_traces(recs: dict, episode: int, path: Path, dt: float) -> None:
    """One episode, every policy: condition, set-points, and the margin zoomed to +-1 dB."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    col = colour_map(recs)
    c = next(iter(recs.values()))
    t = dt * np.arange(1, c["reward"].shape[1] + 1)
    jumps = _jumps(c, episode)
    fig, ax = plt.subplots(
        4, 1, figsize=(10.5, 10), sharex=True, gridspec_kw={"height_ratios": [1, 1, 1, 1.6]}
    )
    # the conditions in black line styles: colours mean policies in the other panels
    for k, ls in (("v_off", "-"), ("v_amp", "--"), ("t_l", ":")):
        ax[0].plot(t, c[k][episode], color="k", ls=ls, label=k)
    a2 = ax[0].twinx()
    a2.plot(t, c["temperature"][episode], color="0.55", lw=1.2, label="oil")
    a2.set_ylabel("oil [degC] (grey)")
    ax[0].legend(loc="upper left", bbox_to_anchor=(1.08, 1.0), fontsize=7)
    ax[0].set_ylabel("condition")
    for name, r in recs.items():
        ax[1].plot(t, r["x0"][episode], color=col[name], lw=1, label=name)
        ax[2].plot(t, r["p_r"][episode], color=col[name], lw=1)
        ax[3].plot(t, r["zone_margin_db"][episode], color=col[name], lw=1.2, label=name)
    ax[1].set_yscale("log")
    ax[1].set_ylabel("x0")
    ax[2].set_ylabel("p_r")
    ax[3].axhspan(0, 1, color="tab:green", alpha=0.12, label="in the zone")
    ax[3].axhline(0, color="k", lw=0.8)
    ax[3].set_ylim(-1, 1)
    ax[3].set_ylabel("zone margin [dB] (clipped to +-1)")
    ax[3].set_xlabel("time [s]")
    ax[3].legend(*unique_labels(ax[3]), fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    for a in ax:
        for j in jumps:
            a.axvline(t[j], color="0.6", lw=0.6, ls=":")
    fig.suptitle(
        f"episode {episode}: every policy on the same scenario (dotted: condition jumps)",
        fontsize=10,
    )
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def plot_tunings(
    recs: dict,
    path: Path,
    x0_range: tuple[float, float] = (0.05, 1.5),
    p_r_range: tuple[float, float] = (0.0, 0.5),
    oracle: str = "zone-oracle",
) -> None:
    """Each step's tuning relative to the oracle's at the same step, and the x0 chosen."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    col = colour_map(recs)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.6))
    rng = np.random.default_rng(0)
    bins = np.geomspace(*x0_range, 31)
    for name, r in recs.items():
        x0 = r["x0"].ravel()
        if np.ptp(x0) == 0.0:  # a held tuning: one bin would set the axis; a line instead
            a2.axvline(x0[0], color=col[name], lw=1.4, ls="-.", label=f"{name} (held)")
            continue
        a2.hist(x0, bins=bins, histtype="step", color=col[name], lw=1.4, density=True, label=name)
        if oracle in recs and name != oracle:
            dx = np.log(r["x0"] / recs[oracle]["x0"]).ravel()
            dp = (r["p_r"] - recs[oracle]["p_r"]).ravel()
            k = rng.choice(len(dx), min(len(dx), 2000), replace=False)
            a1.scatter(dp[k], dx[k], s=3, alpha=0.35, color=col[name], label=name)
    a1.axhline(0, color="k", lw=0.6)
    a1.axvline(0, color="k", lw=0.6)
    a1.set_xlabel("p_r - oracle's p_r")
    a1.set_ylabel("log(x0 / oracle's x0)")
    a1.set_title(
        "tuning relative to the oracle's at the same step (0, 0: the oracle's)", fontsize=8
    )
    if a1.get_legend_handles_labels()[0]:  # no oracle among the policies: nothing drawn
        a1.legend(*unique_labels(a1), fontsize=7, markerscale=4)
    a2.set_xscale("log")
    for v in x0_range:
        a2.axvline(v, color="k", lw=0.8, ls="--")
    a2.set_xlabel("x0 chosen (dashed: the action's limits)")
    a2.set_ylabel("density over all steps")
    a2.set_title("distribution of the x0 chosen", fontsize=8)
    a2.legend(*unique_labels(a2), fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)

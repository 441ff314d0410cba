"""``validation.png``: a run's validation history, drawn from its ``evaluations.npz``.

The PNG's text chunk ``Source`` names the SHA-256 of the ``evaluations.npz`` it was drawn
from and :data:`PLOT_VERSION`, so ``--check`` finds a stale figure without comparing
pixels (which differ between matplotlib and FreeType builds).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agents.cards.sources import Run
from agents.common.metrics import ci95

PNG = "validation.png"
PLOT_VERSION = 1  # bump when the drawing changes, so that --check asks for a rerun


def source_tag(sha256: str) -> str:
    """The ``Source`` text of a validation PNG drawn from a history of this digest."""
    return f"agents.cards validation plot {PLOT_VERSION}, evaluations.npz sha256 {sha256}"


def read_source_tag(path: Path) -> str | None:
    """The ``Source`` text chunk of the PNG at ``path`` (None if absent or unreadable)."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            return getattr(im, "text", {}).get("Source")
    except OSError:
        return None


def validation_series(hist: dict) -> dict[str, np.ndarray]:
    """Per validation: ``steps``, and the mean and 95 % half-width of return and time in zone.

    The time in zone is NaN where the history does not hold it.
    """
    steps = np.asarray(hist["timesteps"], dtype=float)
    ret = np.array([ci95(r) for r in hist["results"]])
    tiz = np.asarray(hist["time_in_zone_pct"], dtype=float)
    if tiz.size and not np.isnan(tiz).all():
        zone = np.array([ci95(r) for r in tiz])
    else:
        zone = np.full((len(steps), 2), np.nan)
    return {
        "steps": steps,
        "return": ret[:, 0],
        "return_ci95": ret[:, 1],
        "zone": zone[:, 0],
        "zone_ci95": zone[:, 1],
    }


def draw_validation(run: Run, path: Path) -> None:
    """Draw ``run``'s validation history into ``path`` (a PNG)."""
    from matplotlib.figure import Figure

    if run.history is None or run.history_sha256 is None:
        raise ValueError(f"{run.rel} has no validation history to draw")
    s = validation_series(run.history)
    has_zone = not np.isnan(s["zone"]).all()
    episodes = len(run.history["results"][0])
    length = int(np.mean(run.history["ep_lengths"]))
    fig = Figure(figsize=(7.0, 5.6 if has_zone else 3.6), dpi=100, layout="constrained")
    axes = fig.subplots(2 if has_zone else 1, 1, sharex=True, squeeze=False)[:, 0]
    x = s["steps"] / 1e6
    best = int(np.argmax(s["return"]))
    ax = axes[0]
    ax.fill_between(
        x, s["return"] - s["return_ci95"], s["return"] + s["return_ci95"], alpha=0.25, lw=0
    )
    ax.plot(x, s["return"], marker=".", label="mean, with its 95 % interval")
    ax.plot(x[best], s["return"][best], "o", mfc="none", ms=9, label="best validation")
    ax.set_ylabel(f"episode return (dB, sum of {length} steps)")
    ax.legend(loc="lower right", fontsize="small")
    ax.grid(alpha=0.3)
    if has_zone:
        ax = axes[1]
        lo, hi = s["zone"] - s["zone_ci95"], s["zone"] + s["zone_ci95"]
        ax.fill_between(x, lo, hi, color="C2", alpha=0.25, lw=0)
        ax.plot(x, s["zone"], marker=".", color="C2")
        ax.set_ylabel("time in zone (%)")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("training steps (millions of env steps)")
    fig.suptitle(
        f"{run.rel} ({run.label}): {len(x)} validations, each on {episodes} scenarios",
        fontsize="medium",
    )
    fig.savefig(
        path,
        format="png",
        metadata={"Software": None, "Source": source_tag(run.history_sha256)},
    )

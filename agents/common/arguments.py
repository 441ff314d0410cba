"""Command-line argument types shared by the tools: counts, seeds, rl-zoo3's KEY:VALUE.

Each type refuses what its tool could not use with an ``argparse`` message naming the
valid range, so that a bad value is a usage error (exit 2), never a traceback later:
``inf`` or ``1e400`` as a count, a seed numpy cannot take, a folder that cannot be
written.
"""

from __future__ import annotations

import argparse
import ast
import math
from pathlib import Path

from servo_env.common.fileio import probe_writable

MAX_COUNT = 10**15  # no step count, seed or size of this project comes near it
MAX_N_ENVS = 4096  # SB3's rollout buffer holds n_steps x n_envs frames in memory


def positive_int(text: str, hi: int = MAX_COUNT) -> int:
    """An integer in ``[1, hi]``; ``2.2e6`` is accepted (the YAMLs write step counts so)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v) or v != int(v) or not 1 <= v <= hi:
        raise argparse.ArgumentTypeError(f"must be an integer in [1, {hi:g}]; got {text}")
    return int(v)


def int_at_most(hi: int):
    """``positive_int`` with the upper bound ``hi``, as an argparse ``type``."""

    def parse(text: str) -> int:
        return positive_int(text, hi)

    parse.__name__ = f"integer in [1, {hi}]"
    return parse


def frequency(text: str) -> int:
    """Env steps between events, or ``-1`` for none (rl-zoo3's ``--eval-freq``/``--save-freq``)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v == -1 or v >= 1:
        return v
    raise argparse.ArgumentTypeError(f"must be >= 1 (env steps), or -1 to disable; got {v}")


MAX_SEED = 2**31 - 1  # numpy's legacy seeding, which SB3's set_random_seed calls, takes < 2**32


def nonneg_int(text: str) -> int:
    """A seed: an integer in ``[0, MAX_SEED]``."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= v <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, {MAX_SEED}]; got {v}")
    return v


class StoreDict(argparse.Action):
    """rl-zoo3's ``KEY:VALUE`` arguments, as a dict.

    Values are Python literals (``ast.literal_eval``, not zoo's ``eval``); anything else
    is kept as a string (``lin_1e-3``, ``dict(...)``), which the hyperparameter reader
    interprets as zoo would.
    """

    def __call__(self, parser, namespace, values, option_string=None):
        """Parse ``values`` into ``{key: value}`` on ``namespace``; a usage error if malformed."""
        out = {}
        for item in values:
            key, sep, value = item.partition(":")
            if not sep or not key:
                hint = (
                    " (a hyperparameter file is -conf FILE)"
                    if option_string in ("-params", "--hyperparams")
                    else ""
                )
                parser.error(f"{option_string} takes KEY:VALUE items; got {item!r}{hint}")
            try:
                out[key] = ast.literal_eval(value)
            except (ValueError, SyntaxError):
                out[key] = value
        setattr(namespace, self.dest, out)


def writable_dir(path: Path) -> str | None:
    """Why ``path`` cannot be a new output folder, or None.

    Its nearest existing ancestor must be a folder in which a file can be made
    (``servo_env.common.fileio.probe_writable``: ``os.access`` says yes to root on
    read-only places and on ``/proc``).
    """
    p = path
    while not p.exists():
        if p.parent == p:
            return f"{path}: no existing ancestor"
        p = p.parent
    if not p.is_dir():
        return f"{path}: {p} is not a directory"
    if why := probe_writable(p):
        return f"{path}: {why}"
    return None


def parse_episodes(text: str, n: int) -> list[int]:
    """``START:STOP[:STEP]`` or ``I,J,...``: distinct indices in ``[0, n)``, in order.

    ``ValueError`` naming the valid range otherwise.
    """
    try:
        if ":" in text:
            parts = [int(p) for p in text.split(":")]
            if len(parts) not in (2, 3) or (len(parts) == 3 and parts[2] < 1):
                raise ValueError
            idx = list(range(*parts))
        else:
            idx = [int(p) for p in text.split(",")]
    except ValueError:
        raise ValueError(
            f"{text!r} is not START:STOP[:STEP] (STEP >= 1) or a comma list of integers"
        ) from None
    bad = [i for i in idx if not 0 <= i < n]
    if not idx or bad or len(set(idx)) != len(idx) or idx != sorted(idx):
        raise ValueError(
            f"{text!r} must name distinct, increasing episodes in [0, {n - 1}]"
            + (f"; {bad[:3]} are outside" if bad else "")
        )
    return idx

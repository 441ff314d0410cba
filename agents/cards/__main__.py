"""``python -m agents.cards``: write, check or export the shipped policies' model cards.

Commands::

    python -m agents.cards                 # README.md (+ validation.png) in every folder,
                                           # and agents/data/offline/README.md
    python -m agents.cards --check         # exit 1 if any card or figure is out of date
    python -m agents.cards zoo-export RUN --out DIR [--exp-id N]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agents.cards import offline
from agents.cards.card import benchmarks, render
from agents.cards.plot import PNG, draw_validation, read_source_tag, source_tag
from agents.cards.sources import CardError, Run, read_run_folder, shipped_folders
from agents.cards.zoo import enjoy_command, zoo_export
from servo_env import MAX_EPISODE_STEPS
from servo_env.common.fileio import atomic_write, atomic_write_text

CARD = "README.md"


def runs() -> list[Run]:
    """A :class:`Run` for every shipped policy folder."""
    benches = benchmarks()
    return [read_run_folder(f, benches) for f in shipped_folders()]


def stale(run: Run) -> list[str]:
    """What of ``run``'s card and figure differs from what would be generated."""
    out = []
    card = run.folder / CARD
    if not card.is_file() or card.read_text(encoding="utf-8") != render(run):
        out.append(f"{run.rel}/{CARD}")
    png = run.folder / PNG
    if run.history_sha256 is None:
        if png.exists():
            out.append(f"{run.rel}/{PNG} (the run has no validation history)")
    elif read_source_tag(png) != source_tag(run.history_sha256):
        out.append(f"{run.rel}/{PNG}")
    return out


def write(run: Run) -> list[Path]:
    """Write ``run``'s card and figure (the figure only if its history changed)."""
    written = []
    card = run.folder / CARD
    text = render(run)
    if not card.is_file() or card.read_text(encoding="utf-8") != text:
        atomic_write_text(card, text)
        written.append(card)
    png = run.folder / PNG
    if run.history_sha256 is None:
        png.unlink(missing_ok=True)
    elif read_source_tag(png) != source_tag(run.history_sha256):
        with atomic_write(png, suffix=".png") as tmp:
            draw_validation(run, tmp)
        written.append(png)
    return written


def main(argv=None) -> int:
    """The command line of the module docstring."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["zoo-export"]:
        ap = argparse.ArgumentParser(
            prog="python -m agents.cards zoo-export",
            description="Write a servo-train run folder in rl-zoo3's log layout (rl_zoo3.enjoy).",
        )
        ap.add_argument("run", help="run folder (or its model.zip), e.g. agents/data/ppo/s1")
        ap.add_argument("--out", required=True, help="rl-zoo3 log folder (enjoy's -f)")
        ap.add_argument("--exp-id", type=int, default=1, help="experiment number (default 1)")
        args = ap.parse_args(argv[1:])
        if args.exp_id < 1:
            ap.error(f"--exp-id must be >= 1; got {args.exp_id}")
        try:
            written = zoo_export(args.run, args.out, args.exp_id)
        except CardError as e:
            ap.error(str(e))
        for path in written.values():
            if path.is_file():
                print(f"wrote {path}")
        algo = written["model"].parent.parent.name
        print(enjoy_command(args.out, algo, args.exp_id, 2 * MAX_EPISODE_STEPS))
        return 0
    ap = argparse.ArgumentParser(
        prog="python -m agents.cards",
        description="Write the model card of every shipped policy folder (agents/data).",
    )
    ap.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 if a card is out of date"
    )
    args = ap.parse_args(argv)
    try:
        all_runs = runs()
    except CardError as e:
        print(f"agents.cards: {e}", file=sys.stderr)
        return 2
    if args.check:
        bad = [x for run in all_runs for x in stale(run)]
        if offline.stale():
            bad.append("agents/data/offline/README.md")
        for x in bad:
            print(f"out of date: {x}", file=sys.stderr)
        if bad:
            print("run: .venv/bin/python -m agents.cards", file=sys.stderr)
        return 1 if bad else 0
    for run in all_runs:
        for path in write(run):
            print(f"wrote {path}")
    if offline.stale():
        atomic_write_text(offline.FOLDER / CARD, offline.render())
        print(f"wrote {offline.FOLDER / CARD}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""``python -m servo_env.cli.trends``: the model's step-response trends against the thesis's.

Computes ``analysis.trends.step_trends`` (open loop and the loop at ``--eps``) and
writes the table as Markdown (``--md``) and JSON (``--json``); prints the table.
"""

from __future__ import annotations

import argparse
import json

from servo_env.analysis.trends import step_trends, trends_markdown
from servo_env.common.fileio import atomic_write_text, refuse_bad_outputs
from servo_env.model.packing import EPS_MAX, EPS_MIN


def main(argv=None) -> int:
    """Compute the trend table; write ``--md`` and ``--json``; 0."""
    ap = argparse.ArgumentParser(
        prog="python -m servo_env.cli.trends",
        description="Step-response trends of the model against those the thesis reports.",
    )
    ap.add_argument(
        "--eps",
        type=float,
        default=1.0,
        help=f"the closed loop's eps in [{EPS_MIN:g}, {EPS_MAX:g}] (besides open loop)",
    )
    ap.add_argument("--md", default=None, help="write the Markdown table here")
    ap.add_argument("--json", default=None, help="write the data here")
    args = ap.parse_args(argv)
    refuse_bad_outputs(ap, {"--md": args.md, "--json": args.json})
    try:
        data = step_trends((None, args.eps))
    except ValueError as e:
        ap.error(str(e))
    text = trends_markdown(data)
    if args.md:
        atomic_write_text(args.md, "# Step-response trends: model against thesis\n\n" + text)
    if args.json:
        atomic_write_text(args.json, json.dumps(data, indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

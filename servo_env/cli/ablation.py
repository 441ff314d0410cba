"""``python -m servo_env.cli.ablation``: the model's open choices against chapters 5-7.

From ``servo_env.analysis.ablation``, as Markdown and JSON.
"""

from __future__ import annotations

import argparse
import json
import time

from tqdm.auto import tqdm

from servo_env.analysis.ablation import (
    STANDARD,
    THESIS,
    VARIANTS,
    chapter_numbers,
    engagement,
    markdown,
)
from servo_env.common.fileio import atomic_write_text, refuse_bad_outputs


def main(argv=None) -> int:
    """Print the ablation tables (and write ``--md``, ``--json``); 0."""
    ap = argparse.ArgumentParser(
        prog="python -m servo_env.cli.ablation",
        description="Ablation of the model's open choices against "
        "the thesis's chapter 5-7 results.",
    )
    ap.add_argument("--md", default=None, help="write both tables as Markdown here")
    ap.add_argument("--json", default=None, help="write the numbers as JSON here")
    args = ap.parse_args(argv)

    refuse_bad_outputs(ap, {"--md": args.md, "--json": args.json})
    t0 = time.perf_counter()
    rows = {
        name: chapter_numbers(m)
        for name, m in tqdm(VARIANTS.items(), desc="ablation", unit="variant")
    }
    eng = engagement()
    text = markdown(rows, eng)
    print(text, end="")
    if args.md:
        atomic_write_text(args.md, text)
    if args.json:
        atomic_write_text(
            args.json,
            json.dumps(
                {
                    "standard_input": STANDARD,
                    "thesis": {k: v[0] for k, v in THESIS.items()},
                    "variants": {n: {"model": VARIANTS[n].as_dict(), **r} for n, r in rows.items()},
                    "engagement": eng,
                },
                indent=1,
                allow_nan=False,
            ),
        )
    print(f"({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""A run as a controller without this project: ONNX export, and observations to test it on.

    python -m agents.export onnx RUN --out DIR         # DIR/policy.onnx + DIR/policy.json
    python -m agents.export record RUN --out obs.npz   # raw observations and torch's actions

RUN is a model zip or a run folder (its ``model.zip``, else ``best/best_model.zip``).
What cannot be exported (a recurrent policy, a residual run, ...) and a run that does
not load exit with code 2 and the reason.  ``docs/export.md`` describes the graph.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agents.common.arguments import int_at_most, nonneg_int, positive_int
from agents.runs import errors, model_set

MAX_RECORD_ENVS = 256  # a record is for a test or an example, not a dataset


def model_path(text: str) -> Path:
    """The model zip of ``RUN`` (module docstring), or ``ValueError`` saying what is missing."""
    p = Path(text)
    if p.is_dir():
        for cand in (p / "model.zip", p / "best" / "best_model.zip"):
            if cand.is_file():
                return cand
        raise ValueError(f"RUN {p} holds neither model.zip nor best/best_model.zip")
    if p.is_file() or p.with_suffix(".zip").is_file():
        return p if p.is_file() else p.with_suffix(".zip")
    raise ValueError(f"RUN {p} is neither a model zip nor a run folder")


def load(text: str):
    """The :class:`LearnedPolicy` of ``RUN``, on the env its run was trained on."""
    from agents.learning.rl import LearnedPolicy

    path = model_path(text)
    env_id = model_set.read_run(model_set.model_set(path)).env_id
    return LearnedPolicy.load(path, env_id=env_id)


def main(argv: list[str] | None = None) -> int:
    """The command line of the module docstring; the exit code (2: a usage error or a refusal)."""
    ap = argparse.ArgumentParser(prog="python -m agents.export", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    onnx = sub.add_parser("onnx", help="write RUN's policy as DIR/policy.onnx + policy.json")
    onnx.add_argument("run", metavar="RUN")
    onnx.add_argument("--out", type=Path, required=True, metavar="DIR")
    rec = sub.add_parser("record", help="record raw observations and torch's actions (.npz)")
    rec.add_argument("run", metavar="RUN")
    rec.add_argument("--out", type=Path, required=True, metavar="FILE.npz")
    rec.add_argument("--steps", type=positive_int, default=250, help="steps per env (250)")
    rec.add_argument(
        "--envs", type=int_at_most(MAX_RECORD_ENVS), default=4, help="envs side by side (4)"
    )
    rec.add_argument("--seed", type=nonneg_int, default=0, help="env i is seeded seed + i (0)")
    args = ap.parse_args(argv)
    if args.out.exists() and (args.command == "onnx") != args.out.is_dir():
        ap.error(
            f"--out {args.out} exists and is not a {'folder' if args.command == 'onnx' else 'file'}"
        )
    if args.command == "record" and args.out.suffix != ".npz":
        ap.error(f"--out must name an .npz file; got {args.out}")
    try:
        policy = load(args.run)
    except (ValueError, errors.RunError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.command == "onnx":
        from agents.export.onnx_file import export

        try:
            paths = export(policy, args.out)
        except ValueError as e:
            print(f"error: cannot export: {e}", file=sys.stderr)
            return 2
        for p in paths:
            print(f"wrote {p} ({p.stat().st_size:,} bytes)")
        return 0
    from agents.export.graph import refusal
    from agents.export.record import record, save

    why = refusal(policy)
    if why is not None:  # the record is for checking an export: refuse what none exists for
        print(f"error: cannot export, so nothing to record for: {why}", file=sys.stderr)
        return 2
    path = save(record(policy, args.steps, args.envs, args.seed), args.out)
    print(f"wrote {path}: {args.steps} steps of {args.envs} envs")
    return 0


if __name__ == "__main__":
    sys.exit(main())

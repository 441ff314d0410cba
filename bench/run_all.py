"""Run every ``bench/bench_*.py`` (each exposes ``main()``, which prints its markdown table
and returns it) and print all tables together at the end.  A bench whose ``main()``
returns an exit code instead is listed by name (its report is in the output above).
Results land in ``bench/results/*.json``.

    .venv/bin/python bench/run_all.py                  # every bench
    .venv/bin/python bench/run_all.py bench_plant      # only some
"""

from __future__ import annotations

import importlib.util
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> int:
    """Run the benches named in ``argv`` (stems or file names; default: all of them)."""
    wanted = {Path(a).stem for a in (sys.argv[1:] if argv is None else argv)}
    paths = [p for p in sorted(HERE.glob("bench_*.py")) if not wanted or p.stem in wanted]
    if wanted - {p.stem for p in paths}:
        print(f"unknown bench: {sorted(wanted - {p.stem for p in paths})}")
        return 2
    tables, failed = [], []
    saved_argv = sys.argv
    for path in paths:
        print(f"--- running {path.name}", flush=True)
        t0 = time.perf_counter()
        sys.argv = [str(path)]  # each bench sees its own default command line
        try:
            result = load(path).main()
            if isinstance(result, str):
                tables.append(result)
            else:  # a bench that prints its own report and returns an exit code
                tables.append(f"### {path.stem}: see its output above (main() returned {result!r})")
                if result not in (None, 0):
                    failed.append(path.name)
        except (Exception, SystemExit) as exc:  # keep going: report every bench
            failed.append(path.name)
            tables.append(f"### {path.stem}: FAILED ({type(exc).__name__}: {exc})")
        finally:
            sys.argv = saved_argv
        print(f"--- {path.name} took {time.perf_counter() - t0:.1f} s\n", flush=True)
    print("\n## Benchmarks\n")
    print("\n\n".join(tables))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

"""Shared by the benches: where results go and what each result file records of the machine."""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import numba

RESULTS = Path(__file__).resolve().parent / "results"


def write_result(name: str, payload: dict, results: Path = RESULTS) -> Path:
    """Write ``results/NAME.json``: ``payload`` plus the time and the machine it ran on."""
    results.mkdir(exist_ok=True)
    path = results / f"{name}.json"
    doc = {
        "name": name,
        "time": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "machine": {
            "cpus": os.cpu_count(),
            "numba_threads": numba.get_num_threads(),
            "python": platform.python_version(),
            "platform": platform.platform(),
            "loadavg_1min": os.getloadavg()[0],
        },
        **payload,
    }
    path.write_text(json.dumps(doc, indent=2))
    return path

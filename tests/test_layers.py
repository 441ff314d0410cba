"""The package's structure: no import cycles, and the env loads no analysis.

The layers themselves (model -> analysis -> atlas -> envs -> agents) are
import-linter's contracts in pyproject.toml (``lint-imports`` in ``make test``); a
cycle inside a layer, which they do not see, is this file's.
"""

from __future__ import annotations

import subprocess
import sys

import grimp


def _cycles(graph) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), imports inside
    functions included."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.find_modules_directly_imported_by(v)):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for m in sorted(graph.modules):
        if m not in index:
            visit(m)
    return out


def test_no_import_cycles():
    graph = grimp.build_graph("servo_env", "agents")
    assert _cycles(graph) == []


def test_cycle_finder_finds_a_cycle():
    """The finder itself: a two-module cycle added to the real graph is reported."""
    graph = grimp.build_graph("servo_env")
    graph.add_import(importer="servo_env.model.params", imported="servo_env.envs.config")
    cycles = _cycles(graph)
    assert any("servo_env.model.params" in c and "servo_env.envs.config" in c for c in cycles)


def test_making_the_env_loads_no_analysis_builder_or_cli():
    """``import servo_env; gym.make(...)``: only the model, scenarios, the atlas's file and
    query and the env are loaded (a fresh interpreter, so nothing else imported them)."""
    code = (
        "import sys, gymnasium as gym, servo_env\n"
        "env = gym.make(servo_env.ENV_ID); env.reset(seed=0)\n"
        "env.step(env.action_space.sample())\n"
        "print(' '.join(sorted(m for m in sys.modules if m.startswith('servo_env'))))"
    )
    mods = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    assert "servo_env.envs.single" in mods
    bad = [
        m
        for m in mods
        if m.startswith(
            (
                "servo_env.analysis",
                "servo_env.cli",
                "servo_env.atlas.build",
                "servo_env.atlas.verify",
            )
        )
    ]
    assert bad == []

"""One control step of a rig's controller: the ONNX policy, torch's, zone-mpc, zone-adaptive.

    .venv/bin/python bench/bench_controller.py [--episodes 5] [--run agents/data/ppo/s1]
    .venv/bin/python bench/bench_controller.py --run agents/data/policy/s1 \
        --name bench_controller_policy

One plant (a batch of 1), the ideal setting, everything pinned to one core (the first
of the process's affinity) with torch, onnxruntime and numba on one thread each.

Latency: the four controllers in one process, each closed-loop on its own env over the
first ``--episodes`` test scenarios (200 steps each), alternating episode by episode,
after a warm-up of 20 steps each; only the controller's call is timed:

* ``onnx``: ``docs/examples/onnx_controller.py``'s ``Controller.step`` on the graph of
  ``--run`` (``python -m agents.export onnx``), normalisation and stack inside;
* ``torch``: the same run as this project runs it (``LearnedPolicy``): SB3's frame stack
  (``StackedObservations``, as ``VecFrameStack`` holds it), ``VecNormalize.normalize_obs``
  and ``predict(deterministic=True)``;
* ``zone-mpc``, ``zone-adaptive``: their ``predict`` (identification, atlas, plan).

p50 and p99 over all timed steps, of the wall time and of the process's CPU time (which
leaves out the time the core ran another process: on a shared machine the wall time's
p99 is mostly that), and how many calls were preempted.  The measurement runs in a
fresh process with BLAS, OpenMP and numba on one thread from their import on.

Memory: for each controller a fresh process on the same core that imports only what it
needs, builds the controller and runs it over one recorded episode (the ONNX policy's
observations of the first scenario); its peak RSS (``VmHWM``), beside that of a process
that imports numpy alone.  Files: what each
controller reads from disk.  Writes ``bench/results/NAME.json`` (``--name``, default
``bench_controller``).
"""

from __future__ import annotations

import argparse
import gc
import importlib.util
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
EXAMPLE = ROOT / "docs" / "examples" / "onnx_controller.py"
NAMES = ("onnx", "torch", "zone-mpc", "zone-adaptive")
STEPS = 200  # one episode
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def pin() -> int:
    """Pin this process to one core and every library to one thread; the core."""
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return cpu


def example():
    spec = importlib.util.spec_from_file_location("onnx_controller", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class Onnx:
    def __init__(self, graph_dir: Path):
        self.c = example().Controller(graph_dir, 1)

    def step(self, obs, first: bool):
        if first:
            self.c.reset()
        return self.c.step(obs)


class Torch:
    def __init__(self, run: str):
        import torch
        from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

        from agents.export.__main__ import load
        from agents.export.graph import stacks_first

        torch.set_num_threads(1)
        self.policy = load(run)
        k, total = self.policy.frame_stack, self.policy.model.observation_space.shape[0]
        if not stacks_first(self.policy, total // k):
            raise SystemExit(f"{run}: the bench's torch path stacks, then normalises")
        import gymnasium

        frame = gymnasium.spaces.Box(-np.inf, np.inf, (total // k,), np.float32)
        self.stack = StackedObservations(1, k, frame)
        self.vn = self.policy.checked.vecnormalize
        self.none = np.zeros(1, bool)

    def step(self, obs, first: bool):
        if first:
            x = self.stack.reset(obs)
        else:
            x, _ = self.stack.update(obs, self.none, [{}])
        # A run that normalises no observations (an IdentifiedSignals one) has no statistics.
        x = x if self.vn is None else self.vn.normalize_obs(x)
        act, _ = self.policy.predict(x, deterministic=True)
        return act


class Baseline:
    def __init__(self, name: str, venv):
        from agents.common import registry

        self.policy = registry.make(name, venv)

    def step(self, obs, first: bool):
        act, _ = self.policy.predict(obs, episode_start=np.array([first]))
        return act


def make_env(scenarios):
    from servo_env.envs.sb3 import ServoTuningVecEnv

    return ServoTuningVecEnv(num_envs=1, max_episode_steps=STEPS, scenarios=scenarios)


def build(name: str, args, venv):
    if name == "onnx":
        return Onnx(args.graph)
    if name == "torch":
        return Torch(args.run)
    return Baseline(name, venv)


def episode(ctl, venv, scenario: int, steps: int = STEPS, keep=None) -> np.ndarray:
    """Each of ``steps`` controller calls, closed-loop on scenario ``scenario``, ``(steps, 3)``.

    Per call: wall nanoseconds, the process's CPU nanoseconds (all its threads), and
    whether it was preempted during the call (an involuntary context switch).
    """
    from agents.benchmark.rollout import EVAL_SEED

    venv.seed(EVAL_SEED)
    venv.set_options([{"scenario": scenario}])
    obs = venv.reset()
    first = True
    out = np.zeros((steps, 3), np.int64)
    gc.collect()
    for t in range(steps):
        if keep is not None:
            keep.append(np.array(obs))
        sw = resource.getrusage(resource.RUSAGE_SELF).ru_nivcsw
        c0, t0 = time.process_time_ns(), time.perf_counter_ns()
        act = ctl.step(obs, first)
        t1, c1 = time.perf_counter_ns(), time.process_time_ns()
        out[t] = t1 - t0, c1 - c0, resource.getrusage(resource.RUSAGE_SELF).ru_nivcsw > sw
        obs, _, dones, _ = venv.step(act)
        first = bool(dones[0])
    return out


def percentiles(us: np.ndarray) -> dict:
    return {
        "p50_us": float(np.percentile(us, 50)),
        "p90_us": float(np.percentile(us, 90)),
        "p99_us": float(np.percentile(us, 99)),
        "mean_us": float(us.mean()),
        "max_us": float(us.max()),
    }


def latency(args) -> int:
    """The four controllers side by side (module docstring); timings and a record to ``--obs``."""
    pin()
    import numba
    import torch

    from agents.common import scenario_sets

    numba.set_num_threads(1)
    torch.set_num_threads(1)
    scen = scenario_sets.load("test")[0][: args.episodes]
    envs = {n: make_env(scen) for n in NAMES}
    ctls = {n: build(n, args, envs[n]) for n in NAMES}
    for n in NAMES:  # warm-up: numba's caches, onnxruntime's and torch's first calls
        episode(ctls[n], envs[n], 0, 20)
    runs: dict[str, list] = {n: [] for n in NAMES}
    recorded: list = []
    for e in range(args.episodes):
        for n in NAMES:
            keep = recorded if (n == "onnx" and e == 0) else None
            runs[n].append(episode(ctls[n], envs[n], e, keep=keep))
    np.savez(args.obs, obs=np.stack(recorded), **{n: np.concatenate(v) for n, v in runs.items()})
    return 0


def child(args) -> int:
    """One controller alone over a recorded episode; prints its process's peak RSS (MB)."""
    pin()
    obs = np.load(args.obs)["obs"]
    if args.child != "numpy":
        venv = None
        if args.child in ("zone-mpc", "zone-adaptive"):
            from agents.common import scenario_sets

            venv = make_env(scenario_sets.load("test")[0][:1])
        ctl = build(args.child, args, venv)
        for t, o in enumerate(obs):
            ctl.step(o, t == 0)
    # VmHWM, the peak RSS of this program: ru_maxrss would keep the forking parent's
    # peak across fork and exec.
    status = Path("/proc/self/status").read_text().splitlines()
    peak_mb = next(int(x.split()[1]) for x in status if x.startswith("VmHWM:")) / 1024
    print(json.dumps({"peak_rss_mb": peak_mb, "modules": len(sys.modules)}))
    return 0


def files(name: str, args) -> dict[str, int]:
    if name == "onnx":
        return {p.name: p.stat().st_size for p in sorted(Path(args.graph).iterdir())}
    if name == "torch":
        from agents.export.__main__ import model_path
        from agents.runs import model_set

        ms = model_set.model_set(model_path(args.run))
        return {p.name: p.stat().st_size for p in ms.files().values()}
    from servo_env.atlas.atlas import default_path

    return {default_path().name: default_path().stat().st_size}


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--run", default=str(ROOT / "agents" / "data" / "ppo" / "s1"))
    ap.add_argument("--name", default="bench_controller", help="results file: NAME.json")
    ap.add_argument("--graph", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--child", choices=(*NAMES, "numpy", "latency"), help=argparse.SUPPRESS)
    ap.add_argument("--obs", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        sys.exit(latency(args) if args.child == "latency" else child(args))
    from _report import write_result

    from agents.export.__main__ import load
    from agents.export.onnx_file import export

    cpu = min(os.sched_getaffinity(0))
    tmp = Path(tempfile.mkdtemp(prefix="bench-controller-"))
    args.graph = tmp / "graph"
    export(load(args.run), args.graph)
    # Each measurement in a fresh process: BLAS, OpenMP and numba take their thread
    # counts from the environment when first imported.
    env = {**os.environ, **dict.fromkeys(THREAD_VARS, "1")}
    base = [sys.executable, str(Path(__file__).resolve()), "--run", args.run]
    base += ["--graph", str(args.graph), "--obs", str(tmp / "latency.npz")]
    subprocess.run(
        [*base, "--child", "latency", "--episodes", str(args.episodes)],
        check=True,
        cwd=ROOT,
        env=env,
    )
    timed = np.load(tmp / "latency.npz")
    ns = {n: timed[n] for n in NAMES}
    memory = {}
    for n in ("numpy", *NAMES):
        r = subprocess.run(
            [*base, "--child", n], capture_output=True, text=True, check=True, cwd=ROOT, env=env
        )
        memory[n] = json.loads(r.stdout.strip().splitlines()[-1])
    stats = {}
    for n, a in ns.items():
        stats[n] = {
            "wall": percentiles(a[:, 0] / 1e3),
            "cpu": percentiles(a[:, 1] / 1e3),
            "steps": len(a),
            "preempted_steps": int(a[:, 2].sum()),
            "peak_rss_mb": memory[n]["peak_rss_mb"],
            "files_bytes": files(n, args),
        }
    ratio = {
        k: stats["zone-mpc"][k]["p99_us"] / stats["onnx"][k]["p99_us"] for k in ("wall", "cpu")
    }
    onnx_bytes = sum(stats["onnx"]["files_bytes"].values())
    rows = [
        f"| {n} | {s['wall']['p50_us']:,.0f} | {s['wall']['p99_us']:,.0f} | "
        f"{s['cpu']['p99_us']:,.0f} | {s['preempted_steps']} | {s['peak_rss_mb']:,.0f} | "
        f"{sum(s['files_bytes'].values()) / 1e6:.2f} |"
        for n, s in stats.items()
    ]
    table = "\n".join(
        [
            f"### bench_controller: one control step of one plant, one core (cpu {cpu})",
            "",
            "| controller | p50 [us] | p99 [us] | p99 CPU time [us] | steps preempted | "
            "process peak RSS [MB] | files [MB] |",
            "|---|---:|---:|---:|---:|---:|---:|",
            *rows,
            "",
            f"{args.episodes} test episodes of {STEPS} steps each, controllers alternating; "
            f"a process of numpy alone peaks at {memory['numpy']['peak_rss_mb']:.0f} MB. "
            f"zone-mpc's p99 / the ONNX policy's: {ratio['wall']:.0f}x wall, "
            f"{ratio['cpu']:.0f}x CPU time (target >= 20x); the ONNX files "
            f"{onnx_bytes / 1e6:.2f} MB (target < 1 MB). Load average "
            f"{os.getloadavg()[0]:.2f} at the end.",
        ]
    )
    write_result(
        args.name,
        {
            "run": os.path.relpath(args.run, ROOT),
            "episodes": args.episodes,
            "steps_per_episode": STEPS,
            "cpu": cpu,
            "baseline_peak_rss_mb": memory["numpy"]["peak_rss_mb"],
            "controllers": stats,
            "p99_ratio_zone_mpc_over_onnx": ratio,
            "loadavg_at_end": list(os.getloadavg()),
        },
    )
    shutil.rmtree(tmp)
    print(table)
    return table


if __name__ == "__main__":
    main()

"""The speed page's tables and figures, from the benches' raw results (``bench/results/``).

The env, the plant, the atlas, the controllers, the JAX twin and the spread, and the
``{{ b ... }}`` family of single values.
"""

from __future__ import annotations

import statistics
from pathlib import Path

from docsgen.data import Data, GenerateError, _dig, fmt, md_table
from servo_env import ENV_ID, TRACKING_ID


def _when(doc) -> str:
    m = doc.get("machine", {})
    when = doc.get("time", "")[:10]
    cpus = m.get("cpus")
    load = m.get("loadavg_1min")
    if load is None and isinstance(m.get("loadavg_at_end"), list):
        load = m["loadavg_at_end"][0]
    bits = [when] if when else []
    if not m and isinstance(doc.get("meta"), dict):  # bench_jax_env.py's first format
        cpus = doc["meta"].get("cpus")
        if doc["meta"].get("load"):
            load = doc["meta"]["load"]  # the 1-, 5- and 15-minute load averages
    if cpus:
        bits.append(f"{cpus} CPUs")
    if isinstance(load, list):
        bits.append(f"load {_range(load, '.1f')}")
    elif load is not None:
        bits.append(f"load {load:.1f}")
    return ", ".join(bits)


def _range(xs, spec) -> str:
    lo, hi = min(xs), max(xs)
    return (
        format(lo, spec)
        if format(lo, spec) == format(hi, spec)
        else f"{format(lo, spec)}-{format(hi, spec)}"
    )


def speed_env_table(d: Data) -> str:
    e = d.bench("env.json")
    t, rounds = e["throughput"], e.get("rounds", {})
    n = e.get("num_envs", 64)
    labels = {
        "single": "single env, `gym.make`, one core",
        "vector": f"native vector env (`gym.make_vec`), {n} envs, one core",
        "sb3_vecenv": f"native SB3 `ServoTuningVecEnv`, {n} envs, one core",
        "sync": f"`SyncVectorEnv` of {n} single envs, one core",
        "vector_all_cores": f"native vector env, {n} envs, all cores",
    }
    rows = []
    for k, label in labels.items():
        if k not in t:
            continue
        r = rounds.get(k)
        rows.append([label, f"{t[k]:,.0f}", _range(r, ",.0f") if r else ""])
    rows.append([f"vector / Sync, {n} envs", f"{e['ratio_vector_over_sync']:.1f}x", ""])
    return md_table(["what", "env-steps/s (median round)", "rounds"], rows, "lrr")


def speed_decomp_table(d: Data) -> str:
    r = d.bench("env.json")["ratio_decomposition"]
    rows = [
        ["`P1`: the plant alone, per env-step", f"{r['plant_alone_us_per_env']:.1f} us"],
        [
            "`Pv`: the plant in the 64-plant batch, per env-step",
            f"{r['plant_batch_us_per_env']:.1f} us",
        ],
        ["`S`: a Sync env-step", f"{r['sync_us_per_env']:.1f} us"],
        ["`V`: a vector env-step", f"{r['vector_us_per_env']:.1f} us"],
        ["`Rp = P1 / Pv`: the plant's batch gain", f"{r['plant_gain']:.1f}x"],
        ["`Ro = (S - P1) / (V - Pv)`: everything else's gain", f"{r['rest_gain']:.1f}x"],
        [
            "`s = P1 / S`: the plant's share of a Sync step",
            f"{100 * r['plant_share_of_sync']:.0f} %",
        ],
        [
            "`S / Pv`: vector / Sync if the vector env cost nothing but its plant",
            f"{d.bench('env.json')['amdahl_ratio_bound']:.1f}x",
        ],
    ]
    return md_table(["", "measured"], rows, "lr")


def speed_analysis_table(d: Data) -> str:
    z, b = d.bench("bench_zone.json"), d.bench("bench_bode.json")
    rows = [
        [
            "master graph: 10 `p_r`, both boundaries, `0.15 + 0.1 sin`, `t_l` 0.058, "
            "computed in a warm process (`bench_zone.py`)",
            f"{z['median_s']:.2f} s",
            _range(z["times_s"], ".2f") + " s",
            _when(z),
        ]
    ]
    if "process_times_s" in z:  # the CLI as a whole process: what the user waits for
        rows.insert(
            0,
            [
                "`python -m servo_env.cli.zone`, the master-graph command as a whole "
                "process (start-up, imports, numba cache, compute)",
                f"{z['process_median_s']:.2f} s",
                _range(z["process_times_s"], ".2f") + " s",
                _when(z),
            ],
        )
    if "floor_times_s" in z:  # what the command cannot go below: its third-party imports
        rows.insert(
            1,
            [
                "its floor: a process that only imports what the command needs ("
                + ", ".join(f"`{m}`" for m in z["floor_modules"])
                + ")",
                f"{z['floor_median_s']:.2f} s",
                _range(z["floor_times_s"], ".2f") + " s",
                _when(z),
            ],
        )
    c = b["config"]
    rows.append(
        [
            f"Bode sweep, {c['n_freq']} frequencies `w*` {c['w_min']:g}-{c['w_max']:g}, "
            "conventional, in a warm process (`bench_bode.py`)",
            f"{b['median_s'] * 1000:.1f} ms",
            _range([t * 1000 for t in b["times_s"]], ".1f") + " ms",
            _when(b),
        ]
    )
    return md_table(["what", "median", "runs", "measured"], rows, "lrrl")


def speed_against_table(d: Data) -> str:
    """This checkout against another, side by side: the vector env and the zone CLI."""
    a, z = d.bench("against.json"), d.bench("bench_zone.json")
    others = [k for k in a["median"] if k != "this checkout"]
    rows = []
    for name in ["this checkout", *others]:
        r = a["rounds"][name]
        proc = z["process_times_s"] if name == "this checkout" else z.get("against", {}).get(name)
        rows.append(
            [
                name,
                f"{a['median'][name]:,.0f}",
                _range(r, ",.0f"),
                "" if not proc else f"{statistics.median(proc):.2f} s",
            ]
        )
    head = [
        "checkout",
        f"vector env, {a['envs']} envs, one core: env-steps/s (median)",
        "rounds",
        "`servo_env.cli.zone` master graph as a process (median)",
    ]
    return md_table(head, rows, "lrrr")


def speed_plant_table(d: Data) -> str:
    p = d.bench("bench_plant.json")
    rows = []
    for r in p["rows"]:
        if r["plants"] == p["config"]["n_batch"] and r["speedup_of_batch"] == 1.0:
            base = r
    for r in p["rows"]:
        ratio = base["plant_tstar_per_s"] / r["plant_tstar_per_s"]
        rows.append(
            [
                r["method"],
                f"{r['wall_per_plant_ms']:.3f} ms",
                f"{ratio:.1f}x" if ratio < 10 else f"{ratio:.0f}x",
            ]
        )
    return md_table(
        ["integration", "wall time per plant", "batch (all threads) faster by"], rows, "lrr"
    )


def speed_atlas_table(d: Data) -> str:
    full = d.bench("bench_atlas_full.json")
    names = {"coarse": "coarse grid", "default": "default grid (shipped)"}
    rows = []
    for key, s in full.get("full_build_s", {}).items():
        grid, method, model = key.split("/")
        model = {"thesis": "thesis's equations", "floor": "vacuum floor"}.get(model, model)
        rows.append([names.get(grid, grid), method, model, f"{s:.0f} s"])
    return (
        md_table(["atlas", "peak search", "model", "build, serial"], rows, "lllr")
        + f"\n\nMeasured {_when(full)} (`bench_atlas.py --full`)."
    )


def speed_atlas_pairs_table(d: Data) -> str:
    a = d.bench("bench_atlas.json")
    rows = [
        [
            m,
            f"{a['median_s'][m]:.2f} s",
            f"{1000 * a['median_s'][m] / a['pairs']:.2f} ms",
            f"{a['dense_err_max_db'][m]:.4f} dB",
        ]
        for m in a["median_s"]
    ]
    return md_table(
        ["peak search", f"{a['pairs']:,} pairs (median)", "per pair", "peak vs dense dwell, worst"],
        rows,
        "lrrr",
    )


def speed_cost_table(d: Data) -> str:
    c = d.bench("bench_atlas_cost.json")
    names = {"shipped": "the shipped atlas", "other": f"`{Path(c.get('other', 'other')).name}`"}
    rows = [
        [
            f"{names.get(k, k)} ({c['pairs'][k]:,} pairs)",
            f"{c['median'][k]:,.0f}",
            _range(c["rates"][k], ",.0f"),
        ]
        for k in c["median"]
    ]
    return md_table(
        ["vector env, 64 envs, one core, scored by", "env-steps/s (median)", "rounds"], rows, "lrr"
    )


CONTROLLERS = {
    "onnx": "the ONNX policy (`python -m agents.export onnx`, onnxruntime)",
    "torch": "the same policy in torch (`LearnedPolicy`: SB3's stack, normalisation, predict)",
    "zone-mpc": "`zone-mpc` (identification, atlas, 8-step plan)",
    "zone-adaptive": "`zone-adaptive` (identification, atlas)",
}


def speed_controller_table(d: Data) -> str:
    """``bench_controller.py``: per control step of one plant, latency, memory and files."""
    doc = d.bench("bench_controller.json")
    rows = [
        [
            CONTROLLERS.get(k, k),
            f"{v['wall']['p50_us']:,.0f} us",
            f"{v['wall']['p99_us']:,.0f} us",
            f"{v['cpu']['p99_us']:,.0f} us",
            f"{v['preempted_steps']:,} of {v['steps']:,}",
            f"{v['peak_rss_mb']:,.0f} MB",
            f"{sum(v['files_bytes'].values()) / 1e6:.2f} MB",
        ]
        for k, v in doc["controllers"].items()
    ]
    head = ["controller", "p50", "p99", "p99 of CPU time", "calls preempted"]
    head += ["process peak RSS", "files it reads"]
    return md_table(head, rows, "lrrrrrr") + f"\n\nThe policy: `{doc['run']}`."


# The tolerances of tests/test_jax_twin.py's agreement test (its constants, not measured).
JAX_TARGETS = {
    "reward": "1e-6",
    "episode_reward": "1e-4",
    "margin": "0.003 dB",
    "obs": "1e-6 at 99 %",
    "obs_all": "1e-3",
}


def _jax_pairs(d: Data) -> list[tuple[dict, dict]]:
    """``jax_env.json``'s rows as (JAX twin, numba) pairs of the same cores and envs."""
    rows = d.bench("jax_env.json")["rows"]
    numba = {(r["cores"], r["envs"]): r for r in rows if r["backend"] == "numba"}
    pairs = [(r, numba.get((r["cores"], r["envs"]))) for r in rows if r["backend"] == "jax"]
    if not pairs or any(n is None for _, n in pairs):
        raise GenerateError("jax_env.json: every JAX row needs a numba row of its cores and envs")
    return pairs


def jax_speed_table(d: Data) -> str:
    """Env-steps/s of the JAX twin and the numba vector env, and numba's over the twin's."""
    rows = [
        [
            j["cores"],
            f"{j['envs']:,}",
            f"{j['steps_per_s']:,.0f}",
            f"{j['compile_s']:.0f} s",
            f"{n['steps_per_s']:,.0f}",
            f"{n['steps_per_s'] / j['steps_per_s']:.1f}",
        ]
        for j, n in _jax_pairs(d)
    ]
    head = ["cores", "envs", "JAX twin: env-steps/s", "compile", "numba: env-steps/s"]
    return md_table([*head, "numba / JAX"], rows, "rrrrrr")


def jax_slower(d: Data, cores) -> str:
    """The range over the env counts of numba's env-steps/s over the twin's, on ``cores``."""
    ratios = [
        n["steps_per_s"] / j["steps_per_s"] for j, n in _jax_pairs(d) if j["cores"] == int(cores)
    ]
    if not ratios:
        raise GenerateError(f"jax_env.json has no rows on {cores} cores")
    return _range(ratios, ".1f")


def jax_best(d: Data, backend: str, cores) -> str:
    """``backend``'s best env-steps/s on ``cores`` over the env counts, and at how many envs."""
    rows = [r for r in d.bench("jax_env.json")["rows"] if r["backend"] == backend]
    rows = [r for r in rows if r["cores"] == int(cores)]
    if not rows:
        raise GenerateError(f"jax_env.json has no {backend} rows on {cores} cores")
    best = max(rows, key=lambda r: r["steps_per_s"])
    return f"{best['steps_per_s']:,.0f} env-steps/s at {best['envs']:,} envs"


def jax_rate(d: Data, cores, envs) -> str:
    """The twin's env-steps/s on ``cores`` at ``envs`` envs (jax_env.json)."""
    for r in d.bench("jax_env.json")["rows"]:
        if r["backend"] == "jax" and r["cores"] == int(cores) and r["envs"] == int(envs):
            return f"{r['steps_per_s']:,.0f}"
    raise GenerateError(f"jax_env.json has no JAX row of {cores} cores and {envs} envs")


def jax_need(d: Data, cores, target: float = 3.0) -> str:
    """How many times its best throughput the twin needs to reach ``target`` x numba's."""
    return f"{target / _jax_best_over_numba(d, cores):.0f}"


def _jax_best_over_numba(d: Data, cores) -> float:
    def best(backend):
        rows = d.bench("jax_env.json")["rows"]
        rates = [
            r["steps_per_s"] for r in rows if r["backend"] == backend and r["cores"] == int(cores)
        ]
        if not rates:
            raise GenerateError(f"jax_env.json has no {backend} rows on {cores} cores")
        return max(rates)

    return best("jax") / best("numba")


def jax_best_ratio(d: Data, cores) -> str:
    """The twin's best env-steps/s on ``cores`` over the numba env's best there."""
    return f"{_jax_best_over_numba(d, cores):.2f}"


def jax_agreement_table(d: Data, name: str = "jax_agreement.json") -> str:
    """The twin's largest differences from the numba env (``tests/jax_twin_helpers.py``)."""
    a = d.bench(name)
    rows = [
        ["a step's reward", f"{fmt(a['reward'], '~.1e')}", JAX_TARGETS["reward"]],
        ["an episode's return", fmt(a["episode_reward"], "~.1e"), JAX_TARGETS["episode_reward"]],
        ["zone margin", fmt(a["margin"], "~.1e") + " dB", JAX_TARGETS["margin"]],
        [
            f"observations, at {fmt(a['obs_within_1e-6'], '%.1f')} of the steps",
            "≤ 1e-6",
            JAX_TARGETS["obs"],
        ],
        [
            f"observations, at the other {a['steps_beyond_1e-6']:,} of {a['steps']:,} steps",
            fmt(a["obs"], "~.1e"),
            JAX_TARGETS["obs_all"],
        ],
    ]
    return md_table(["", "largest difference", "test's tolerance"], rows, "lrr")


def jax_combos_table(d: Data, name: str = "jax_agreement.json") -> str:
    """The agreement per setting and policy: largest differences, steps beyond 1e-6."""
    rows = [
        [
            k.replace("/", ", "),
            c["episodes"],
            f"{fmt(c['reward'], '~.1e')}",
            f"{fmt(c['margin'], '~.1e')} dB",
            f"{fmt(c['obs'], '~.1e')}",
            c["steps_beyond_1e-6"],
        ]
        for k, c in d.bench(name)["combos"].items()
    ]
    head = ["setting, policy", "episodes", "reward", "zone margin", "observations"]
    return md_table([*head, "steps with observations beyond 1e-6"], rows, "lrrrrr")


def speed_spread_table(d: Data) -> str:
    """``bench_spread.py``: each env's vector step with the plant spread off and on."""
    doc = d.bench("spread.json")
    rows = [
        [
            f"`{ENV_IDS[k]}`",
            f"{v['off']:,.0f}",
            f"{v['on']:,.0f}",
            f"{doc['ratio_on_off'][k]:.3f}",
            f"{doc['target_env_steps_per_s']:,.0f}",
        ]
        for k, v in doc["env_steps_per_s"].items()
    ]
    head = ["env", "spread off, env-steps/s", "spread on", "on / off", "target (on)"]
    return md_table(head, rows, "lrrrr")


ENV_IDS = {"tuning": ENV_ID, "tracking": TRACKING_ID}  # bench_spread.py's keys


def speed_tracking_table(d: Data) -> str:
    doc = d.bench("tracking.json")
    rows = []
    for k, v in doc["median"].items():
        target = f"{doc['target']:.0f}" if k.startswith("tracking") else "-"
        rows.append([k, f"{v:.0f}", _range(doc["rounds"][k], ".0f"), target])
    return md_table(["env", "env-steps/s (median)", "rounds", "target"], rows, "lrrr")


def _bench_value(d, name, key, spec="", scale="1"):
    return fmt(float(_dig(d.bench(name), key)) * float(scale), spec)


def _bench_range(d, name, key, spec="", scale="1"):
    return _range([float(x) * float(scale) for x in _dig(d.bench(name), key)], spec)


def _bench_ratio(d, name, num, den, spec=".1f"):
    doc = d.bench(name)
    return fmt(float(_dig(doc, num)) / float(_dig(doc, den)), spec)


def _bench_change(d, name, new, old, spec=".1f"):
    """``new`` relative to ``old`` in per cent, signed."""
    doc = d.bench(name)
    return format(100 * (float(_dig(doc, new)) / float(_dig(doc, old)) - 1), "+" + spec) + " %"


def jax_seeds_table(d: Data) -> str:
    """JAX PPO's seeds: seed 1 (``jax_ppo.json``) and the others (``jax_ppo_seeds.json``).

    Per seed its last and best validation return, its wall time and, where evaluated,
    its test episode reward with the 95 % half-width.
    """
    first = d.bench("jax_ppo.json")
    rows = [{**first, "seed": 1, "test": (first.get("test") or {}).get("jax-ppo")}]
    rows += d.bench("jax_ppo_seeds.json")["seeds"]
    out = []
    for r in rows:
        test = r.get("test")
        out.append(
            [
                f"s{r['seed']}",
                f"{r['jax_last_return']:.2f}",
                f"{r['jax_best_return']:.2f}",
                f"{r['jax_seconds']:,.0f} s",
                f"{test['episode_reward']:.2f} ± {test['episode_reward_ci95']:.2f}"
                if test
                else "-",
            ]
        )
    head = ["JAX PPO seed", "last validation", "best validation", "wall time", "test reward"]
    return md_table(head, out, "lrrrr")


def jax_seed_range(d: Data, key: str = "jax_last_return") -> str:
    """The range of ``key`` over JAX PPO's seeds (seed 1's and ``jax_ppo_seeds.json``'s)."""
    xs = [d.bench("jax_ppo.json")[key]] + [r[key] for r in d.bench("jax_ppo_seeds.json")["seeds"]]
    return _range(xs, ".2f")


def speed_tracking_tuners_table(d: Data) -> str:
    """``bench_tracking_tuners.py``: each ServoTracking tuner's microseconds a control step."""
    doc = d.bench("tracking_tuners.json")
    rounds = doc["seconds_per_env_step"]
    rows = [
        [f"`{k}`", f"{1e6 * v:,.1f}", _range([1e6 * x for x in rounds[k]], ",.1f")]
        for k, v in doc["median"].items()
    ]
    return md_table(["tuner", "us per env-step (median)", "rounds"], rows, "lrr")

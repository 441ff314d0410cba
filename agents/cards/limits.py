"""The known limits a card names: what docs/findings.md and docs/benchmark.md record."""

from __future__ import annotations

from agents.cards.markdown import fraction, link
from agents.cards.sources import COARSE_ATLAS_RUNS, SECTIONS, Run


def against_base(run: Run) -> list[str]:
    """A residual policy's paired episode reward against the tuner it corrects, if any."""
    if not run.info.resolved.residual:
        return []
    base = run.info.resolved.residual["base"]
    d = run.bench.paired(run.policy, base, "all", "episode_reward")
    return [
        f"Against its base, `{base}`, its episode reward differs by "
        f"{d['difference']} (Wilcoxon p {d['p']}; won / tied / lost "
        f"{d['won_tied_lost']}) over the same episodes."
    ]


def limits(run: Run) -> list[str]:
    """What docs/findings.md and docs/benchmark.md record against this kind of policy."""
    b = run.bench
    findings, bench_doc = link(run, "docs/findings.md"), link(run, "docs/benchmark.md")
    out = []
    t_target, m_target = b.targets()
    t, m = b.oracle_fraction(run.policy, "all")
    x0_limit, x0 = b.x0_limit(run.label)
    _, oracle_x0 = b.x0_limit("zone-oracle")
    coarse = run.rel.removeprefix("agents/data/") in COARSE_ATLAS_RUNS
    if b.setting in SECTIONS:
        bench_part, findings_part = SECTIONS[b.setting]
        oracle = b.row("zone-oracle", "all")
        runs = b.row(run.policy, "all")["runs"]
        seeds = (
            f"It is one training seed (runs: {runs} in `docs/data/{b.csv_name}`)"
            if runs == "1"
            else f"Its benchmark figures are those of the {runs} seeds pooled"
        )
        if coarse:
            # Seeds trained before and after the finer atlas can pool into one row: the
            # atlas is this seed's fact, not the row's.
            seeds += (
                ", trained against the earlier coarse atlas and evaluated with the shipped one"
                if runs == "1"
                else "; this seed was trained against the earlier coarse atlas"
            )
        out += [
            seeds + f" ([Benchmark]({bench_doc}#{bench_part})).",
            f"The greedy oracle is no yardstick for the margin here: with the rate limits it "
            f"falls to {float(oracle['time_in_zone_pct']):.1f} % in zone and "
            f"{float(oracle['zone_margin_db']):.2f} dB (the motorised valves reach the tuning "
            f"it asks for only seconds later). This policy has "
            f"{fraction(t, 'time in zone', t_target)}; {fraction(m, 'margin', m_target)}. "
            f"The yardstick is the planner, which plans through the rate limits: `{run.policy}` "
            f"closes {b.gap(run.policy, 'all')} of the gap from the table to it "
            f"([Findings]({findings}#{findings_part})).",
            f"It does not pin `x0` in this setting ({x0} % of the steps at {x0_limit}); why "
            "has not been measured.",
            f"It was benchmarked in the {b.setting} setting only.",
        ]
        return out + against_base(run)
    vs = "zone-adaptive"
    dt = b.paired(run.policy, vs, "all", "time_in_zone_pct")
    dm = b.paired(run.policy, vs, "all", "zone_margin_db")
    pair = (
        f"Against `{vs}`, the thesis's on-line computer without learning, `{run.policy}`'s "
        f"time in zone differs by {dt['difference']} points (Wilcoxon p {dt['p']}) and its "
        f"margin by {dm['difference']} dB (p {dm['p']}) over the same episodes."
    )
    targets = (
        f"Against the oracle's targets ([Findings]({findings}#against-the-oracles-targets)), "
        f"`{run.policy}` has {fraction(t, 'time in zone', t_target)} and "
        f"{fraction(m, 'margin', m_target)}."
    )
    pooled = (
        f"Its benchmark figures are those of the {len(run.pooled)} seeds pooled; no "
        "per-seed figures are committed."
    )
    if run.dagger:
        out += [
            f"`x0` sits at its upper limit ({x0_limit}) on {x0} % of this seed's steps "
            f"(the oracle: {oracle_x0} %; [Benchmark]({bench_doc}#against-the-oracle)).",
            targets,
            pair,
            *against_base(run),
            pooled,
        ]
        return out
    out += [
        f"It pins `x0` at its upper limit ({x0_limit}) on {x0} % of the test steps (the "
        f"oracle: {oracle_x0} %). [Findings]({findings}#towards-the-oracle-what-each-step-bought) "
        "traces this to the clipped Gaussian: the mean for `x0` drifts past the action "
        "box, where every sample clips to the same action and the advantage carries no "
        "gradient for `x0`; an exploration failure, not a reward artefact.",
        *(
            [
                "It was trained against the earlier coarse atlas and is evaluated with the "
                f"shipped one ([Benchmark]({bench_doc}#the-tuners))."
            ]
            if coarse
            else []
        ),
        targets,
        pair,
    ]
    if run.pooled:
        out.append(pooled)
    return out

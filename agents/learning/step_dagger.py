"""``python -m agents.learning.step_dagger``: train a ``step-student`` by DAgger on ``step-oracle``.

    python -m agents.learning.step_dagger --seed 1 --out runs/step_student_spread_s1

Each round runs ``episodes`` training episodes of ServoTracking-v0 (env seeds
``seed * SEED_STRIDE + i``, a run's own, disjoint from the validation and test seeds of
``agents.common.tracking_episodes``) and labels every visited state with the next
interval's reward of every grid tuning, ``TrackingCore.preview`` from the true state:
the teacher's whole row of scores, not only its choice.  Round 0 follows ``step-oracle``
(the labels' argmax); every later round follows the student of the round before
(DAgger: the states the student itself visits), the rounds' samples aggregated.  After
each round :func:`fit` regresses the scorer (``agents.learning.step_student``) on the
aggregate, warm-started, by the squared error of the centred scores

    L = mean_{b, j} ((s_j - mean_i s_i) - (r_j - mean_i r_i) / sigma)^2,

``sigma`` the centred labels' std (a fixed unit); with ``label_floor`` ``c`` the labels
are first clipped to within ``c`` of their row's best, ``r_j <- max(r_j, max_i r_i - c)``,
so that the fit spends itself on the ranking near the top rather than on how bad the
worst tunings are.  Then the student runs the
``eval_episodes`` validation episodes; the round of best validation return is the run's
model (``model.npz``, ``model.json``).

Hyperparameters: the ``servo_env/ServoTracking-v0`` entry of
``agents/hyperparams/step_student_spread.yml`` (``--conf-file`` for another), in rl-zoo3's
layout: ``env_kwargs``, ``frames``, ``width``, ``layers``, ``rounds``, ``episodes``,
``epochs`` (the first fit's; later fits ``refit_epochs``), ``batch_size``,
``learning_rate``, ``eval_episodes``, and optionally ``label_floor``.  TensorBoard
logs go to ``OUT/tb`` (``train/loss``, ``rollout/return`` of the round's behaviour,
``eval/mean_reward``, against the env steps run); a progress bar shows the rounds.
``train_stats.json`` holds the rounds' figures and seconds, ``args.yml`` the command
line.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from agents.baselines.tracking import GRID, grid_actions, previewed_rewards
from agents.common.arguments import nonneg_int
from agents.common.tracking_episodes import HORIZON, VAL_SEED0
from agents.learning.step_student import FrameStack, GridScorer, StepStudent
from agents.runs import zoo_yaml
from servo_env import TRACKING_ID
from servo_env.common.fileio import atomic_write_text

CONF = Path(__file__).resolve().parent.parent / "hyperparams" / "step_student_spread.yml"
SEED_STRIDE = 100_000  # run seed K trains on env seeds K * 1e5 + i: below VAL_SEED0 for K < 60
MAX_SEED = VAL_SEED0 // SEED_STRIDE - 1
KEYS = {
    "env_kwargs": dict,
    "frames": int,
    "width": int,
    "layers": int,
    "rounds": int,
    "episodes": int,
    "epochs": int,
    "refit_epochs": int,
    "batch_size": int,
    "learning_rate": float,
    "eval_episodes": int,
}
OPTIONAL = {"label_floor": float}


def load_config(path: Path = CONF) -> dict:
    """The run's hyperparameters: the YAML's ServoTracking entry, every key of :data:`KEYS`."""
    raw = zoo_yaml.read_yaml(path)  # bounded: an alias bomb is refused before it expands
    if not isinstance(raw, dict) or TRACKING_ID not in raw:
        raise ValueError(f"{path}: no {TRACKING_ID} entry")
    cfg = dict(raw[TRACKING_ID])
    missing = set(KEYS) - set(cfg)
    unknown = set(cfg) - set(KEYS) - set(OPTIONAL)
    if missing or unknown:
        raise ValueError(f"{path}: missing {sorted(missing)}, unknown {sorted(unknown)}")
    for k, kind in {**KEYS, **OPTIONAL}.items():
        if k not in cfg:
            continue
        if not isinstance(cfg[k], kind) or (kind is not dict and not cfg[k] > 0):
            raise ValueError(f"{path}: {k} must be a positive {kind.__name__}; got {cfg[k]!r}")
    return cfg


def label_episodes(seeds, env_kwargs: dict, student: StepStudent | None, frames: int):
    """One round: the visited states' stacks ``(N, inputs)``, labels ``(N, cells)``, returns.

    The behaviour is ``step-oracle`` (``student`` None) or the student; each label row
    is ``preview`` of every grid tuning at that state (module docstring).
    """
    from servo_env.envs.tracking.envs import ServoTrackingVectorEnv

    seeds = [int(s) for s in seeds]
    n = len(seeds)
    env = ServoTrackingVectorEnv(
        n, max_episode_steps=HORIZON, autoreset_mode="Disabled", **env_kwargs
    )
    obs, _ = env.reset(seed=seeds)
    cands = grid_actions(env.interface, GRID if student is None else student.grid)
    stack = FrameStack(frames)
    xs, ys, ret = [], [], np.zeros(n)
    x = stack.push(obs)
    for _ in range(HORIZON):
        r = previewed_rewards(env.core, cands)
        xs.append(x)
        ys.append(r.astype(np.float32))
        choice = r.argmax(axis=1) if student is None else student.choose(x)
        obs, rew, _, _, _ = env.step(cands[choice].astype(np.float32))
        ret += rew
        x = stack.push(obs, np.zeros(n, bool))
    return np.concatenate(xs), np.concatenate(ys), ret


def fit(
    scorer: GridScorer,
    x,
    y,
    epochs: int,
    batch: int,
    lr: float,
    seed: int,
    label_floor: float | None = None,
) -> float:
    """Regress ``scorer`` on ``(x, y)`` by the centred squared error (module docstring).

    ``label_floor``: clip each row's labels to within it of the row's best first.  The
    labels' unit ``sigma`` is that of the centred labels; returns the last epoch's mean
    loss.
    """
    if label_floor is not None:
        y = np.maximum(y, y.max(axis=1, keepdims=True) - label_floor)
    yc = y - y.mean(axis=1, keepdims=True)
    xt = torch.as_tensor(x)
    yt = torch.as_tensor(yc / max(float(yc.std()), 1e-12))
    opt = torch.optim.Adam(scorer.parameters(), lr=lr)
    gen = torch.Generator().manual_seed(seed)
    scorer.train()
    loss_sum = 0.0
    for _ in range(epochs):
        perm = torch.randperm(len(xt), generator=gen)
        loss_sum, batches = 0.0, 0
        for i in range(0, len(xt), batch):
            b = perm[i : i + batch]
            s = scorer(xt[b])
            loss = ((s - s.mean(dim=1, keepdim=True) - yt[b]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            loss_sum, batches = loss_sum + loss.item(), batches + 1
        loss_sum /= batches
    scorer.eval()
    return loss_sum


def validate(student: StepStudent, env_kwargs: dict, episodes: int) -> float:
    """The student's mean return on the first ``episodes`` validation episodes."""
    from agents.common.tracking_episodes import run_tuner

    seeds = range(VAL_SEED0, VAL_SEED0 + episodes)
    return float(run_tuner(student, seeds, env_kwargs)["return"].mean())


def train(cfg: dict, seed: int, out: Path, progress: bool = True) -> dict:
    """The DAgger rounds of the module docstring; the run folder ``out``; its stats."""
    from torch.utils.tensorboard import SummaryWriter
    from tqdm.auto import tqdm

    torch.manual_seed(seed)
    out.mkdir(parents=True, exist_ok=True)
    writer = SummaryWriter(str(out / "tb"))
    env_kwargs, frames = dict(cfg["env_kwargs"]), cfg["frames"]
    t0 = time.perf_counter()
    student: StepStudent | None = None
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    rounds, best = [], -np.inf
    for k in tqdm(range(cfg["rounds"]), desc="DAgger rounds", disable=not progress):
        first = seed * SEED_STRIDE + k * cfg["episodes"]
        x, y, ret = label_episodes(
            range(first, first + cfg["episodes"]), env_kwargs, student, frames
        )
        xs.append(x)
        ys.append(y)
        if student is None:
            scorer = GridScorer(x.shape[1], y.shape[1], cfg["width"], cfg["layers"])
            scorer.set_scaling(x)
            student = StepStudent(scorer, frames)
        epochs = cfg["epochs"] if k == 0 else cfg["refit_epochs"]
        loss = fit(
            student.scorer,
            np.concatenate(xs),
            np.concatenate(ys),
            epochs,
            cfg["batch_size"],
            cfg["learning_rate"],
            seed * 1000 + k,
            cfg.get("label_floor"),
        )
        val = validate(student, env_kwargs, cfg["eval_episodes"])
        rounds.append(
            {
                "round": k,
                "samples": int(sum(len(a) for a in xs)),
                "behaviour_return": float(ret.mean()),
                "loss": loss,
                "validation_return": val,
                "seconds": round(time.perf_counter() - t0, 1),
            }
        )
        steps = rounds[-1]["samples"]  # env steps run so far, TensorBoard's x
        for tag, v in (("train/loss", loss), ("rollout/return", ret.mean())):
            writer.add_scalar(tag, v, steps)
        writer.add_scalar("eval/mean_reward", val, steps)
        if val > best:
            best = val
            student.save(out)
    writer.close()
    stats = {
        "seconds": round(time.perf_counter() - t0, 1),
        "seed": seed,
        "best_round": int(np.argmax([r["validation_return"] for r in rounds])),
        "rounds": rounds,
    }
    atomic_write_text(out / "train_stats.json", json.dumps(stats, indent=1) + "\n")
    atomic_write_text(out / "config.yml", yaml.safe_dump({TRACKING_ID: cfg}, sort_keys=False))
    return stats


def write_args(out: Path, args: argparse.Namespace) -> None:
    """``out/args.yml``: the command line the run was started with (its parsed arguments)."""
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "args.yml", yaml.safe_dump(vars(args), sort_keys=True))


def build_parser() -> argparse.ArgumentParser:
    """The command line of the module docstring."""
    ap = argparse.ArgumentParser(
        prog="python -m agents.learning.step_dagger",
        description="Train a step-student of ServoTracking-v0 by DAgger on step-oracle.",
    )
    ap.add_argument("--seed", type=nonneg_int, default=1, help=f"in [1, {MAX_SEED}]; default 1")
    ap.add_argument("--out", required=True, help="run folder (new, or without a model)")
    ap.add_argument(
        "--conf-file", default=None, help="hyperparameter YAML (default step_student_spread.yml)"
    )
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    return ap


def main(argv=None) -> int:
    """Train one run (module docstring); 0."""
    ap = build_parser()
    args = ap.parse_args(argv)
    if not 1 <= args.seed <= MAX_SEED:
        ap.error(f"--seed must be in [1, {MAX_SEED}]; got {args.seed}")
    out = Path(args.out)
    if (out / "model.npz").exists():
        ap.error(f"--out: {out} already holds a model")
    try:
        cfg = load_config(Path(args.conf_file) if args.conf_file else CONF)
    except (OSError, ValueError, yaml.YAMLError) as e:
        ap.error(f"--conf-file: {e}")
    write_args(out, args)
    stats = train(cfg, args.seed, out, progress=not args.no_progress)
    best = stats["rounds"][stats["best_round"]]
    print(
        f"{out}: best round {stats['best_round']}, validation return "
        f"{best['validation_return']:.1f}, {stats['seconds']:.0f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

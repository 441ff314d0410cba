"""A learned tuner taught by the oracle: DAgger on servo_env/ServoTuning-v1, then optional RL.

The tuning problem is nearly a contextual bandit with a privileged simulator: the
oracle (``agents.baselines.controllers.ZoneTableController(oracle=True)``) knows the true
condition and takes the atlas's best tuning at it, and the student sees only what a
deployed tuner sees, the stacked observations.  Behaviour cloning of the oracle
alone trains on the oracle's own state distribution; DAgger (Ross, Gordon and
Bagnell, AISTATS 2011) instead rolls out a mixture ``beta_i`` teacher / ``1 - beta_i``
student (``beta`` 1, 0.5, 0.25, 0, ... over the rounds), labels *every* visited
observation with the teacher's action, aggregates all rounds and refits, so the
student learns to act on the states its own mistakes lead to.

The student is the policy network of an SB3 model (the same class, features
extractor and network as ``train.py`` builds from the YAML), fitted by minimising
the squared error between its Gaussian's mean and the teacher's action,
``L = mean ||mu(o) - a*||^2`` -- the targets lie in ``[-1, 1]``, so the mean stays
inside the action box, unlike PPO's, which drifts past the ``x0`` bound where the
clipped action no longer carries a gradient (README, "Training").  Observations
are stored raw (as ``VecNormalize.get_original_obs`` gives them) and normalised at
fit time with the final statistics, so early rounds are not scored with stale ones.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from agents.baselines.search import TuningSearch, margin_torch
from agents.common.paths import HYPERPARAMS
from agents.learning.teachers import (
    TEACHERS,
    CausalTeacher,
    ConditionTeacher,
    OracleTeacher,
    make_teacher,
)
from servo_env.atlas.quantities import zone_quantities
from servo_env.envs.interface import info_conditions, interface_of, layers


def residual_of(venv):
    """The :class:`agents.learning.residual.ResidualTuning` in ``venv``'s stack, or ``None``."""
    from agents.learning.residual import ResidualTuning

    return next((obj for obj in layers(venv) if isinstance(obj, ResidualTuning)), None)


def collect(
    model,
    venv,
    teacher,
    n_steps: int,
    beta: float,
    rng: np.random.Generator,
    state: dict,
    noise: float = 0.0,
) -> dict:
    """Roll out ``n_steps`` vector steps of the ``beta`` teacher / student mixture.

    The student acts on its mean plus Gaussian ``noise`` (action units).  Returns per
    visited sample: ``obs`` the raw stacked observation, ``teacher`` the teacher's
    action for it, ``cond`` ``(4,)`` the true condition of the interval the action then
    faced (``v_off, v_amp, t_l, T``: what the reward scores it against) and ``u_prev``
    the set-points applied before it.  ``state`` carries the episode across calls.
    """
    base = venv.unwrapped
    resid = residual_of(venv)
    extras = resid.observation_space.shape[0] - teacher.layout.frame_size if resid else 0
    if "obs" not in state:
        state["obs"] = venv.reset()
        state["infos"] = base.reset_infos
        state["starts"] = np.ones(venv.num_envs, dtype=bool)
    size = teacher.layout.frame_size
    out: dict[str, list[np.ndarray]] = {
        "obs": [],
        "teacher": [],
        "cond": [],
        "u_prev": [],
        "base": [],
    }
    for _ in range(n_steps):
        raw = venv.get_original_obs() if hasattr(venv, "get_original_obs") else state["obs"]
        # The newest raw frame, without a residual wrapper's extras: the env's observation.
        first = raw.shape[1] - size - extras
        target = teacher(state["infos"], raw[:, first : first + size], state["starts"])
        out["obs"].append(np.array(raw, dtype=np.float32))
        out["teacher"].append(target)
        j = first + teacher.layout.setpoints.start  # the newest frame's set-points
        out["u_prev"].append(np.array(raw[:, j : j + 2], np.float32))
        out["base"].append(np.array(resid.proposal if resid else np.zeros_like(target), np.float32))
        student, _ = model.predict(state["obs"], deterministic=True)
        if noise > 0:
            student = np.clip(student + rng.normal(0.0, noise, student.shape), -1, 1)
        if resid is not None:  # the teacher's as the wrapper's correction
            target = resid.correction(target)
        use_teacher = rng.random(len(target)) < beta
        action = np.where(use_teacher[:, None], target, student).astype(np.float32)
        state["obs"], _, dones, infos = venv.step(action)
        state["starts"] = np.asarray(dones, bool)
        out["cond"].append(info_conditions(infos))
        # After an auto-reset the next action's condition is the new episode's.
        state["infos"] = [
            base.reset_infos[i] if d else info
            for i, (d, info) in enumerate(zip(dones, infos, strict=True))
        ]
    return {k: np.concatenate(v) for k, v in out.items()}


def _fit_loop(
    model,
    venv,
    data: dict,
    loss_fn,
    *,
    epochs: int,
    batch_size: int,
    lr: float,
    rng: np.random.Generator,
) -> float:
    policy = model.policy
    obs = data["obs"]
    norm = venv.normalize_obs(obs) if hasattr(venv, "normalize_obs") else obs
    x = torch.as_tensor(np.asarray(norm, np.float32))
    params = [p for n, p in policy.named_parameters() if not n.startswith(("value_net", "log_std"))]
    opt = torch.optim.Adam(params, lr=lr)
    policy.set_training_mode(True)
    loss_v = float("nan")
    for _ in range(epochs):
        perm = rng.permutation(len(x))
        total, count = 0.0, 0
        for s in range(0, len(x), batch_size):
            idx = perm[s : s + batch_size]
            mu = policy.get_distribution(x[torch.as_tensor(idx)]).distribution.mean
            loss = loss_fn(mu, idx)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
            count += len(idx)
        loss_v = total / count
    policy.set_training_mode(False)
    return loss_v


def imitation_targets(venv, data: dict) -> np.ndarray:
    """What the policy's mean is fitted to: the teacher's actions ``(n, 2)``.

    Under a residual wrapper (``agents.learning.residual``) the mean is a correction,
    so the target is the one that turns the recorded proposal into the teacher's
    (``ResidualTuning.residual``): ``clip((a_teacher - u_base) / scale, -1, 1)``, or
    for a condition-correcting student ``clip((c_true - c_identified) / (scale UNITS),
    -1, 1)``.
    """
    y = np.asarray(data["teacher"], np.float64)
    resid = residual_of(venv)
    if resid is not None:
        y = resid.residual(y, np.asarray(data["base"], np.float64))
    return np.asarray(y, np.float32)


def fit_imitation(
    model,
    venv,
    data: dict,
    *,
    epochs: int,
    batch_size: int = 1024,
    lr: float = 1e-3,
    rng: np.random.Generator,
) -> float:
    """Behaviour cloning: ``mean ||mu(o) - y||^2`` to :func:`imitation_targets`.

    Returns the last epoch's loss.
    """
    y = torch.as_tensor(imitation_targets(venv, data))

    def loss(mu, idx):
        return ((mu - y[torch.as_tensor(idx)]) ** 2).sum(dim=1).mean()

    return _fit_loop(model, venv, data, loss, epochs=epochs, batch_size=batch_size, lr=lr, rng=rng)


class MarginObjective:
    """The env's own reward as a differentiable function of the action, for the true condition.

    ``loss(mu) = mean(-R(q(mu), travel(mu)) + (|mu| - 1)_+^2)`` with ``R`` the env's
    reward object (``EnvInterface.reward``: its clip, weights and form, whatever the
    env was made with), ``q`` the atlas's interpolant (``A``, ``B`` and ``min(A, B)``)
    at the set-points ``mu`` maps to through the env's ``ActionMap`` (``x0``
    log-uniform, ``p_r`` linear, the relief sag where the condition's ``v_amp > 0``)
    and the condition the action faced, and ``travel = (|u_x0 - u_x0'| + |u_pr -
    u_pr'|) / 2`` (``ActionMap.sag_factor`` and ``travel``, the env's own); the box term keeps
    the mean inside the action box (the env clips there, and past it the reward has
    no gradient).  The privileged part -- the true condition -- is used only to
    train; the student acts on observations.  A reward that is not
    ``differentiable`` is refused.

    ``horizon`` ``H``: the travel term is ``travel / H``, a move's cost shared by the ``H``
    steps its tuning is then held if the condition persists -- the objective of
    ``zone-mpc``'s ``H``-step plan at a persisting condition where no rate limit binds
    (move once, then hold).  ``H = 1`` is the env's own one-step reward.
    """

    def __init__(self, base_env, horizon: int = 1):
        if not (isinstance(horizon, (int, np.integer)) and horizon >= 1):
            raise ValueError(f"horizon must be an integer >= 1; got {horizon!r}")
        self.horizon = int(horizon)
        iface = interface_of(base_env)
        if not getattr(iface.reward, "differentiable", False):
            raise ValueError(
                f"the student's margin objective differentiates the env's reward, and "
                f"{type(iface.reward).__name__} ({iface.reward.name!r}) is not "
                "differentiable: use objective='imitation', or a RewardFunction with "
                "differentiable = True whose __call__ takes torch tensors"
            )
        self.reward = iface.reward
        self.actions = iface.actions
        self.search = TuningSearch(iface.atlas)

    def slices(self, cond: np.ndarray, dtype=torch.float32, chunk: int = 4096) -> torch.Tensor:
        """The atlas's 2-D tuning spline at each condition ``cond`` ``(n, 4)``.

        ``TuningSearch.slices`` in chunks, cast to ``dtype``: what :meth:`__call__`
        evaluates, fixed per sample, so a fit computes it once rather than every epoch.
        """
        parts = [self.search.slices(*cond[i : i + chunk].T) for i in range(0, len(cond), chunk)]
        return torch.as_tensor(np.concatenate(parts), dtype=dtype)

    def __call__(self, mu, cond: np.ndarray, u_prev, slices=None):
        """The loss of the class docstring, a scalar tensor.

        For means ``mu`` ``(b, 2)``, true conditions ``cond`` ``(b, 4)`` and the set-points
        applied before, ``u_prev``; ``slices`` (:meth:`slices` of ``cond``) if computed.
        """
        s = (self.slices(cond, mu.dtype) if slices is None else slices).to(mu.dtype)
        u = mu.clamp(-1.0, 1.0)
        lx = self.actions.log_x0(u[:, 0])
        v_amp = torch.as_tensor(cond[:, 1], dtype=mu.dtype)
        pr = self.actions.p_r(u[:, 1]) * self.actions.sag_factor(v_amp)
        a, b = margin_torch(self.search, s, lx, pr)
        travel = self.actions.travel(u, u_prev) / self.horizon
        reward = self.reward(zone_quantities(a, b), travel)
        box = torch.relu(mu.abs() - 1.0).pow(2).sum(dim=1)
        return (-reward + box).mean()


def fit_margin(
    model,
    venv,
    data: dict,
    objective: MarginObjective,
    *,
    epochs: int,
    batch_size: int = 1024,
    lr: float = 3e-4,
    rng: np.random.Generator,
) -> float:
    """Maximise the reward model :class:`MarginObjective` over the visited observations.

    Under a residual wrapper (``agents.learning.residual``) the policy's mean is a
    correction: the objective scores the set-points it applies,
    ``u_base + scale clip(mu, -1, 1)``, and a box term keeps ``mu`` itself inside.
    """
    u_prev = torch.as_tensor(data["u_prev"])
    resid = residual_of(venv)
    base = torch.as_tensor(data["base"])
    slices = data["slices"] if "slices" in data else objective.slices(data["cond"])

    def loss(mu, idx):
        t = torch.as_tensor(idx)
        if resid is None:
            return objective(mu, data["cond"][idx], u_prev[t], slices[t])
        applied = base[t] + resid.scale * mu.clamp(-1.0, 1.0)
        box = torch.relu(mu.abs() - 1.0).pow(2).sum(dim=1).mean()
        return objective(applied, data["cond"][idx], u_prev[t], slices[t]) + box

    return _fit_loop(model, venv, data, loss, epochs=epochs, batch_size=batch_size, lr=lr, rng=rng)


def train_student(
    model,
    venv,
    *,
    objective: str = "margin",
    rounds: int = 6,
    steps_per_round: int = 800,
    epochs: int = 8,
    betas=(1.0, 0.5, 0.25),
    noise: float = 0.1,
    seed: int = 0,
    teacher: str = "zone-oracle",
    horizon: int = 1,
    log=print,
) -> list[dict]:
    """DAgger rounds on ``model``'s policy over ``venv`` (the training stack).

    ``objective``: ``"imitate"`` (squared error to the oracle's action) or ``"margin"``
    (the reward model, :class:`MarginObjective`); ``teacher`` the privileged policy
    whose actions ``"imitate"`` fits and whose mixture rolls out
    (:func:`make_teacher`); ``horizon`` the margin objective's (:class:`MarginObjective`).
    Returns per-round statistics.
    """
    if objective not in ("imitate", "margin"):
        raise ValueError(f"objective must be 'imitate' or 'margin'; got {objective!r}")
    rng = np.random.default_rng(seed)
    base = venv.unwrapped
    resid = residual_of(venv)
    oracle: OracleTeacher | CausalTeacher | ConditionTeacher
    if resid is not None and resid.corrects == "condition":
        if objective != "imitate":
            raise ValueError(
                "a student that corrects the identified condition is fitted to the true "
                f"condition: use objective='imitate'; got {objective!r}"
            )
        oracle = ConditionTeacher(base)
    else:
        oracle = make_teacher(base, teacher)
    reward_model = MarginObjective(base, horizon) if objective == "margin" else None
    state: dict = {}
    parts, history = [], []
    if hasattr(venv, "training"):
        venv.training = True  # the statistics follow the data the student will see
    for r in range(rounds):
        t0 = time.perf_counter()
        beta = betas[r] if r < len(betas) else 0.0
        parts.append(collect(model, venv, oracle, steps_per_round, beta, rng, state, noise=noise))
        if reward_model is not None:  # each sample's spline, once
            parts[-1]["slices"] = reward_model.slices(parts[-1]["cond"])
        data = {
            k: (torch.cat if k == "slices" else np.concatenate)([p[k] for p in parts])
            for k in parts[0]
        }
        if reward_model is None:
            loss = fit_imitation(model, venv, data, epochs=epochs, rng=rng)
        else:
            loss = fit_margin(model, venv, data, reward_model, epochs=epochs, rng=rng)
        history.append(
            {
                "round": r,
                "beta": beta,
                "samples": len(data["obs"]),
                "loss": round(loss, 5),
                "seconds": round(time.perf_counter() - t0, 1),
            }
        )
        log(
            f"{objective} round {r}: beta {beta:.2f}, {len(data['obs'])} samples, "
            f"loss {loss:.4f} ({history[-1]['seconds']} s)"
        )
    return history


def main(argv=None) -> int:
    """``python -m agents.learning.imitation``: train a student of the oracle into a run folder.

    The folder has the layout of ``servo-train``'s (``agents/runs/model_set.py``): ``model.zip``
    with its ``vecnormalize.npz``, ``config.yml`` (the PPO YAML the student's network
    comes from, with the env options) and ``args.yml``, so ``servo-evaluate`` and
    ``servo-train --resume`` (RL fine-tuning from the student) take it as they take any
    PPO run.
    """
    import argparse
    import json
    from pathlib import Path

    from agents.common.arguments import StoreDict, positive_int, writable_dir
    from agents.learning.rl import algo_class, make_vec_env
    from agents.runs import errors, hyperparams, model_set, zoo_yaml
    from servo_env import ENV_ID
    from servo_env.common.fileio import atomic_write_text

    ap = argparse.ArgumentParser(
        prog="python -m agents.learning.imitation",
        description="DAgger student of the oracle (module docstring).",
    )
    ap.add_argument("--out", required=True, help="run folder to write")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--objective", choices=("margin", "imitate"), default="margin")
    ap.add_argument("--rounds", type=positive_int, default=6)
    ap.add_argument(
        "--steps-per-round",
        type=positive_int,
        default=800,
        help="vector steps per DAgger round (x n_envs samples)",
    )
    ap.add_argument("--epochs", type=positive_int, default=8)
    ap.add_argument(
        "--teacher",
        choices=TEACHERS,
        default="zone-oracle",
        help="teacher: privileged (OracleTeacher: greedy, or receding-horizon) or causal "
        "(CausalTeacher: zone-mpc, zone-adaptive)",
    )
    ap.add_argument(
        "--horizon",
        type=positive_int,
        default=1,
        help="the margin objective's travel shared over this many steps (MarginObjective)",
    )
    ap.add_argument(
        "--conf-file", default=None, help="PPO YAML (default agents/hyperparams/ppo.yml)"
    )
    ap.add_argument("--env-kwargs", nargs="+", action=StoreDict, default={}, metavar="KEY:VALUE")
    args = ap.parse_args(argv)
    if args.seed < 0:
        ap.error(f"--seed must be >= 0; got {args.seed}")
    out = Path(args.out)
    if why := writable_dir(out):
        ap.error(f"--out: {why}")
    if out.is_dir() and any(out.glob("*.zip")):
        ap.error(f"--out: {out} already holds a model")
    conf = Path(args.conf_file) if args.conf_file else HYPERPARAMS / "ppo.yml"
    try:
        raw = hyperparams.read_hyperparams(conf)
        if args.env_kwargs:
            raw["env_kwargs"] = {**(raw.get("env_kwargs") or {}), **args.env_kwargs}
        res = hyperparams.resolve(raw)
    except errors.RunError as e:
        ap.error(str(e))
    torch.set_num_threads(1)
    venv = make_vec_env(
        res.n_envs,
        args.seed,
        frame_stack=res.frame_stack,
        normalize=res.normalize,
        env_kwargs=res.env_kwargs,
        residual=res.residual,
    )
    model = algo_class("ppo")(
        res.policy, venv, seed=args.seed, device="cpu", verbose=0, **res.model_kwargs
    )
    if res.residual is not None:
        from agents.learning.start import zero_mean_action

        zero_mean_action(model)  # the student starts at its base's tuning
    t0 = time.perf_counter()
    history = train_student(
        model,
        venv,
        objective=args.objective,
        rounds=args.rounds,
        steps_per_round=args.steps_per_round,
        epochs=args.epochs,
        seed=args.seed,
        teacher=args.teacher,
        horizon=args.horizon,
    )
    out.mkdir(parents=True, exist_ok=True)
    model_set.save_model_set(model, model_set.model_set(out / "model.zip"), replay_buffer=False)
    atomic_write_text(out / "config.yml", zoo_yaml.dump_yaml({ENV_ID: raw}))
    atomic_write_text(out / "args.yml", zoo_yaml.dump_yaml({**vars(args), "algo": "ppo"}))
    atomic_write_text(
        out / "train_stats.json",
        json.dumps({"seconds": round(time.perf_counter() - t0, 1), "rounds": history}, indent=1),
    )
    print(f"wrote {out / 'model.zip'} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

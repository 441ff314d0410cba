"""Offline tuners trained from a Minari dataset only: behaviour cloning and IQL.

``python -m agents.learning.offline --dataset ID --algo bc|iql --out FILE.pt`` reads a
dataset of ``python -m agents.datasets`` (``MINARI_DATASETS_PATH`` or ``--root``) and
trains, without a single env step:

* **bc**: ``a = pi(s)``, an MLP with a ``tanh`` output, fitted by mean squared error
  to the dataset's actions;
* **iql** (Kostrikov et al., 2021, implicit Q-learning): ``Q1, Q2`` fitted to
  ``r + gamma V(s')`` (``V(s')`` bootstraps through a truncation, the episodes never
  terminate), ``V`` to ``min(Q1, Q2)(s, a)`` by the expectile loss
  ``|tau - 1(u < 0)| u^2``, ``u = Q - V``; the policy by advantage-weighted regression,
  weights ``min(exp(beta (Q - V)), 100)`` on ``||pi(s) - a||^2``.

The state ``s`` is the last :data:`FRAMES` observations of the episode, stacked (zeros
before its start, as SB3's ``VecFrameStack``) and standardised by the dataset's mean and
standard deviation.  ``gamma`` defaults to the PPO runs' 0.3: the reward is the zone
margin of the tuning just applied, so the horizon that matters is short.

The file holds tensors and numbers only and is read with ``torch.load(weights_only=True)``:
loading it runs no code.  ``servo-evaluate --policies NAME=offline:FILE`` benchmarks it.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from pickle import UnpicklingError

import numpy as np
import torch
from torch import nn

FRAMES = 4
HIDDEN = (256, 256)


@dataclass
class Transitions:
    """A dataset's transitions as arrays: ``s (N, F d)``, ``a (N, 2)``, ``r``, ``s2``."""

    s: np.ndarray
    a: np.ndarray
    r: np.ndarray
    s2: np.ndarray
    episodes: int


def stack_frames(obs: np.ndarray, frames: int = FRAMES) -> np.ndarray:
    """``(T, d)`` observations -> ``(T, frames d)``: each row the last ``frames``, oldest first."""
    t, d = obs.shape
    padded = np.concatenate([np.zeros((frames - 1, d), obs.dtype), obs])
    return np.concatenate([padded[k : k + t] for k in range(frames)], axis=1)


def load_transitions(dataset_id: str, frames: int = FRAMES, episodes: int | None = None):
    """The transitions of the Minari dataset ``dataset_id`` (its first ``episodes``)."""
    import minari

    ds = minari.load_dataset(dataset_id)
    s, a, r, s2 = [], [], [], []
    n = 0
    for ep in ds.iterate_episodes():
        if episodes is not None and n >= episodes:
            break
        st = stack_frames(np.asarray(ep.observations, dtype=np.float32), frames)
        s.append(st[:-1])
        s2.append(st[1:])
        a.append(np.asarray(ep.actions, dtype=np.float32))
        r.append(np.asarray(ep.rewards, dtype=np.float32))
        n += 1
    if not n:
        raise ValueError(f"dataset {dataset_id} holds no episode")
    return Transitions(
        np.concatenate(s), np.concatenate(a), np.concatenate(r), np.concatenate(s2), n
    )


def mlp(n_in: int, n_out: int, hidden=HIDDEN, out=None) -> nn.Sequential:
    """``Linear-ReLU`` layers of ``hidden`` widths, then ``Linear(n_out)`` (and ``out``)."""
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(n_in, h), nn.ReLU()]
        n_in = h
    layers.append(nn.Linear(n_in, n_out))
    if out is not None:
        layers.append(out)
    return nn.Sequential(*layers)


def train(
    data: Transitions,
    algo: str,
    *,
    steps: int = 20_000,
    batch: int = 256,
    lr: float = 3e-4,
    gamma: float = 0.3,
    tau: float = 0.7,
    beta: float = 3.0,
    seed: int = 0,
    log=None,
) -> dict:
    """Train ``algo`` (``bc`` or ``iql``) on ``data`` for ``steps`` minibatches; its file's dict."""
    if algo not in ("bc", "iql"):
        raise ValueError(f"algo must be 'bc' or 'iql'; got {algo!r}")
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    mean = data.s.mean(axis=0)
    std = data.s.std(axis=0) + 1e-6
    s = torch.as_tensor((data.s - mean) / std)
    s2 = torch.as_tensor((data.s2 - mean) / std)
    a, r = torch.as_tensor(data.a), torch.as_tensor(data.r)
    d = s.shape[1]
    pi = mlp(d, 2, out=nn.Tanh())
    opt_pi = torch.optim.Adam(pi.parameters(), lr=lr)
    if algo == "iql":
        q1, q2, v = mlp(d + 2, 1), mlp(d + 2, 1), mlp(d, 1)
        q1_t, q2_t = mlp(d + 2, 1), mlp(d + 2, 1)
        q1_t.load_state_dict(q1.state_dict())
        q2_t.load_state_dict(q2.state_dict())
        opt_q = torch.optim.Adam([*q1.parameters(), *q2.parameters()], lr=lr)
        opt_v = torch.optim.Adam(v.parameters(), lr=lr)
    t0 = time.perf_counter()
    losses = []
    for step in range(steps):
        idx = torch.as_tensor(rng.integers(0, len(s), batch))
        sb, ab = s[idx], a[idx]
        if algo == "bc":
            loss = ((pi(sb) - ab) ** 2).sum(dim=1).mean()
        else:
            sa = torch.cat([sb, ab], dim=1)
            with torch.no_grad():
                q_t = torch.min(q1_t(sa), q2_t(sa))
            u = q_t - v(sb)
            v_loss = (torch.abs(tau - (u < 0).float()) * u**2).mean()
            opt_v.zero_grad()
            v_loss.backward()
            opt_v.step()
            with torch.no_grad():
                target = r[idx, None] + gamma * v(s2[idx])
            q_loss = ((q1(sa) - target) ** 2).mean() + ((q2(sa) - target) ** 2).mean()
            opt_q.zero_grad()
            q_loss.backward()
            opt_q.step()
            with torch.no_grad():
                for net, tgt in ((q1, q1_t), (q2, q2_t)):
                    for p, pt in zip(net.parameters(), tgt.parameters(), strict=True):
                        pt.mul_(0.995).add_(0.005 * p)
                w = torch.clamp(torch.exp(beta * (q_t - v(sb))), max=100.0)
            loss = (w[:, 0] * ((pi(sb) - ab) ** 2).sum(dim=1)).mean()
        opt_pi.zero_grad()
        loss.backward()
        opt_pi.step()
        losses.append(loss.item())
        if log is not None and (step + 1) % max(steps // 10, 1) == 0:
            log(f"{algo} step {step + 1}/{steps}: policy loss {np.mean(losses[-100:]):.4f}")
    return {
        "algo": algo,
        "frames": FRAMES,
        "hidden": list(HIDDEN),
        "obs_mean": torch.as_tensor(mean),
        "obs_std": torch.as_tensor(std),
        "policy": pi.state_dict(),
        "steps": steps,
        "seed": seed,
        "seconds": round(time.perf_counter() - t0, 1),
        "transitions": len(s),
        "episodes": data.episodes,
        "hyperparameters": {"batch": batch, "lr": lr}
        | ({"gamma": gamma, "tau": tau, "beta": beta} if algo == "iql" else {}),
    }


MAX_FRAMES = 64  # far past the 4 trained; a bound on the stack a file may ask for
MAX_WIDTH = 65_536  # of a hidden layer
_META = ("episodes", "steps", "seconds")  # the benchmark's notes cite them


def _real_vector(saved: dict, key: str) -> np.ndarray:
    v = saved.get(key)
    if not isinstance(v, torch.Tensor) or v.ndim != 1 or not v.dtype.is_floating_point:
        what = f"{v.dtype} tensor of shape {tuple(v.shape)}" if isinstance(v, torch.Tensor) else v
        raise ValueError(f"{key} must be a 1-D tensor of real floats; got {what!r}"[:300])
    arr = v.numpy()
    if not np.isfinite(arr).all():
        raise ValueError(f"{key} holds NaN or inf")
    return arr


def check_saved(saved: object) -> dict:
    """``saved`` (a tuner file's contents) if every key the policy reads is sound.

    A ``ValueError`` names the first key that is not: ``algo`` ``bc`` or ``iql``;
    ``frames`` an integer in ``[1, MAX_FRAMES]``; ``hidden`` a non-empty list of widths;
    ``obs_mean`` and ``obs_std`` 1-D tensors of real, finite floats of one length, a
    multiple of ``frames``, with ``obs_std > 0`` (the policy divides by it); ``policy``
    the state of the MLP those give (every name and shape, checked before the MLP is
    built), every tensor finite; ``episodes``, ``steps`` and
    ``seconds`` numbers.  The frame's width against an env's is
    :meth:`OfflinePolicy.check_frame`.
    """
    if not isinstance(saved, dict):
        raise ValueError(f"the file holds a {type(saved).__name__}, not a tuner's dict")
    if saved.get("algo") not in ("bc", "iql"):
        raise ValueError(f"algo must be 'bc' or 'iql'; got {saved.get('algo')!r}"[:300])
    frames = saved.get("frames")
    if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= MAX_FRAMES:
        raise ValueError(f"frames must be an integer in [1, {MAX_FRAMES}]; got {frames!r}"[:300])
    hidden = saved.get("hidden")
    if (
        not isinstance(hidden, list | tuple)
        or not hidden
        or any(
            isinstance(h, bool) or not isinstance(h, int) or not 1 <= h <= MAX_WIDTH for h in hidden
        )
    ):
        raise ValueError(
            f"hidden must be a list of widths in [1, {MAX_WIDTH}]; got {hidden!r}"[:300]
        )
    mean, std = _real_vector(saved, "obs_mean"), _real_vector(saved, "obs_std")
    if len(std) != len(mean):
        raise ValueError(f"obs_std has {len(std)} values, obs_mean {len(mean)}")
    if len(mean) % frames:
        raise ValueError(f"obs_mean has {len(mean)} values, not a stack of frames {frames}")
    if not (std > 0).all():
        raise ValueError(
            f"obs_std must be > 0 (the policy divides by it); its least is {std.min():g}"
        )
    state = saved.get("policy")
    if not isinstance(state, dict) or not all(isinstance(t, torch.Tensor) for t in state.values()):
        raise ValueError(
            f"policy must be a dict of tensors (a state_dict); got {type(state).__name__}"
        )
    bad = [
        k for k, t in state.items() if not (t.dtype.is_floating_point and torch.isfinite(t).all())
    ]
    if bad:
        raise ValueError(f"policy: {bad[0]} is not a tensor of finite real floats")
    # The shapes mlp(len(mean), 2, hidden) has, compared before that network is built.
    want: dict[str, tuple[int, ...]] = {}
    n_in = len(mean)
    for i, h in enumerate([*hidden, 2]):
        want |= {f"{2 * i}.weight": (h, n_in), f"{2 * i}.bias": (h,)}
        n_in = h
    have = {k: tuple(t.shape) for k, t in state.items()}
    if have != want:
        diff = sorted(k for k in want.keys() | have.keys() if want.get(k) != have.get(k))
        raise ValueError(
            f"policy does not fit hidden {list(hidden)} and obs_mean's {len(mean)} values: "
            f"{', '.join(f'{k} {have.get(k)} (wants {want.get(k)})' for k in diff[:4])}"
        )
    for key in _META:
        v = saved.get(key)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
            raise ValueError(f"{key} must be a number >= 0; got {v!r}"[:300])
    return saved


class OfflinePolicy:
    """A trained offline tuner as a policy of the benchmark (``predict`` as SB3's).

    The saved dict is checked first (:func:`check_saved`, ``ValueError`` naming the key).
    """

    def __init__(self, saved: dict, path: Path | None = None):
        self.saved = check_saved(saved)
        self.frames = int(saved["frames"])
        self.mean = saved["obs_mean"].numpy()
        self.std = saved["obs_std"].numpy()
        d = len(self.mean)
        self.pi = mlp(d, 2, tuple(saved["hidden"]), out=nn.Tanh())
        self.pi.load_state_dict(saved["policy"])  # its names and shapes: check_saved
        self.pi.eval()
        self.path = path
        self.algo = str(saved["algo"])
        self._stack: np.ndarray | None = None

    @classmethod
    def load(cls, path) -> OfflinePolicy:
        """The tuner saved at ``path`` (``torch.load(weights_only=True)``: no code runs)."""
        path = Path(path)
        try:
            saved = torch.load(path, map_location="cpu", weights_only=True)
            return cls(saved, path)
        except (
            OSError,
            EOFError,
            RuntimeError,
            KeyError,
            TypeError,
            ValueError,
            UnpicklingError,
        ) as e:
            raise ValueError(f"{path} is not an offline tuner ({type(e).__name__}: {e})") from None

    def check_frame(self, width: int) -> None:
        """A ``ValueError`` unless the tuner reads frames of ``width`` values (an env's)."""
        if self.frames * width != len(self.mean):
            raise ValueError(
                f"frames: its obs_mean holds {len(self.mean)} values, {self.frames} frames of "
                f"{len(self.mean) // self.frames}; this env's frames hold {width}"
            )

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        """``(actions (n, 2), None)`` from the raw observations ``(n, d)``, frames kept here."""
        obs = np.asarray(obs, dtype=np.float32)
        n, d = obs.shape
        self.check_frame(d)
        if self._stack is None or self._stack.shape[0] != n:
            self._stack = np.zeros((n, self.frames, d), np.float32)
        if episode_start is not None:
            self._stack[np.asarray(episode_start, dtype=bool)] = 0.0
        self._stack = np.roll(self._stack, -1, axis=1)
        self._stack[:, -1] = obs
        x = (self._stack.reshape(n, -1) - self.mean) / self.std
        with torch.no_grad():
            act = self.pi(torch.as_tensor(x, dtype=torch.float32)).numpy()
        return act, None


def main(argv=None) -> int:
    """Train one offline tuner from a dataset and save it (``--out``); 0."""
    import os

    from agents.common.arguments import int_at_most, writable_dir
    from servo_env.common.fileio import atomic_write

    ap = argparse.ArgumentParser(prog="python -m agents.learning.offline", description=__doc__)
    ap.add_argument(
        "--dataset", required=True, help="Minari id, e.g. servo_env/ServoTuning/oracle-v0"
    )
    ap.add_argument("--root", default=None, help="datasets root (default MINARI_DATASETS_PATH)")
    ap.add_argument("--algo", choices=("bc", "iql"), default="bc")
    ap.add_argument("--out", required=True, help="the tuner's file (.pt)")
    ap.add_argument("--steps", type=int_at_most(10**7), default=20_000, help="minibatches")
    ap.add_argument("--episodes", type=int_at_most(10**7), default=None, help="first N episodes")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if why := writable_dir(Path(args.out).parent):
        ap.error(f"--out: {why}")
    if args.root:
        os.environ["MINARI_DATASETS_PATH"] = str(Path(args.root).resolve())
    torch.set_num_threads(1)
    try:
        data = load_transitions(args.dataset, episodes=args.episodes)
    except Exception as e:  # minari's errors for a missing or unreadable dataset
        ap.error(f"--dataset {args.dataset}: {type(e).__name__}: {e}")
    print(f"{args.dataset}: {data.episodes} episodes, {len(data.s)} transitions")
    saved = train(data, args.algo, steps=args.steps, seed=args.seed, log=print)
    saved["dataset"] = args.dataset
    with atomic_write(args.out) as tmp:
        torch.save(saved, tmp)
    meta = {k: v for k, v in saved.items() if not isinstance(v, dict | torch.Tensor)}
    print(f"saved {args.out}: {json.dumps(meta)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

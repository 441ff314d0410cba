"""Hyperparameters in rl-zoo3's format: schedules, ``policy_kwargs`` and the env stack.

A hyperparameter file maps an env id to one dict, as rl-zoo3's ``hyperparams/*.yml``;
:func:`resolve` splits it into the model's constructor arguments and the env stack the
way ``rl_zoo3.exp_manager`` does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from agents.common import registry
from agents.runs.errors import RunError
from agents.runs.expressions import parse_expression
from agents.runs.zoo_yaml import read_yaml
from servo_env import ENV_ID, LEGACY_ENV_ID


def schedule(value, key: str):
    """rl-zoo3's schedule strings, as SB3 objects.

    ``lin_X`` -> ``LinearSchedule(X, 0, 1)`` (what zoo's ``SimpleLinearSchedule(X)``
    computes: ``X`` times the remaining progress); numbers are left to SB3, which makes
    them constant schedules itself.
    """
    if not isinstance(value, str):
        return value
    kind, _, x = value.partition("_")
    if kind != "lin":
        raise RunError(f"{key}: {value!r} is not a schedule rl-zoo3 knows (lin_X)")
    try:
        start = float(x)
    except ValueError:
        raise RunError(f"{key}: {value!r}: {x!r} is not a number") from None
    from stable_baselines3.common.utils import LinearSchedule

    return LinearSchedule(start, 0.0, 1.0)


@dataclass
class Resolved:
    """Hyperparameters split as rl-zoo3 splits them.

    What goes to the model's constructor, and what builds the env stack around it.
    """

    raw: dict  # as given (strings kept), for config.yml
    model_kwargs: dict  # for ALGO(policy, env, **model_kwargs)
    policy: str = "MlpPolicy"
    n_envs: int = 8
    n_timesteps: int = 0
    frame_stack: int = 1
    normalize: dict | None = None
    env_kwargs: dict = field(default_factory=dict)
    residual: dict | None = None  # agents.learning.residual's options, or no residual
    critic_warmup: int = 0  # rollouts that fit the critic alone first (agents.learning.warmup)


# The registered tuners (agents.common.registry) a residual policy may correct.
RESIDUAL_BASES = ("zone-adaptive", "zone-mpc", "zone-mpc-valves")
# A base that is another one plus an identification of what its model gets wrong:
# its proposal means the same thing (u_base, the identified condition), so a policy
# trained on the other may start a run on it (servo-train --init-policy).
RESIDUAL_REFINES = {"zone-mpc-valves": "zone-mpc"}
# What the policy corrects: the base's action, or the condition it identified (the base
# then tunes at the corrected condition).
RESIDUAL_TARGETS = ("action", "condition")
# The base's identification options (agents.baselines.identification): the base is the
# registered tuner, so a flag may be named only as that tuner has it.
RESIDUAL_IDENT_FLAGS = ("input_fit", "load_ramp")
RESIDUAL_SCALE_MAX = 2.0  # a correction of 2 spans the whole action box from any base


def same_correction(src: dict | None, new: dict | None) -> bool:
    """Whether a policy trained with residual ``src`` means the same action on ``new``.

    The same options, except that ``new``'s base may refine ``src``'s
    (:data:`RESIDUAL_REFINES`); no residual matches only no residual.
    """
    if src is None or new is None:
        return src is new
    base = str(new.get("base"))
    return src == new or {**new, "base": RESIDUAL_REFINES.get(base, base)} == src


def check_base_flags(base: str, flags: dict) -> None:
    """``ValueError`` unless each named identification flag is ``base``'s registered one.

    ``base`` is the registered tuner of that name (``agents.common.registry``), so
    ``input_fit`` / ``load_ramp`` are descriptions of it, never switches.
    """
    registered = registry.spec(base).kwargs
    for name, v in flags.items():
        if not isinstance(v, bool):
            raise ValueError(f"residual {name} must be True or False; got {v!r}")
        if v != registered.get(name, False):
            raise ValueError(
                f"residual base {base!r} is the registered tuner, whose {name} is "
                f"{registered.get(name, False)}; got {name}={v}"
            )


def check_residual_scale(scale) -> float:
    """A residual run's ``scale`` as a float in (0, 2]; ``ValueError`` naming it otherwise."""
    ok = isinstance(scale, int | float) and not isinstance(scale, bool)
    if not (ok and 0.0 < float(scale) <= RESIDUAL_SCALE_MAX):
        raise ValueError(
            f"residual scale must be a number in (0, {RESIDUAL_SCALE_MAX:g}]; got {scale!r}"
        )
    return float(scale)


MAX_COUNT = 10**15  # no n_envs or n_timesteps comes near it

MODEL_KEYS_WITH_SCHEDULES = ("learning_rate", "clip_range", "clip_range_vf")
ENV_KEYS = (
    "n_envs",
    "n_timesteps",
    "policy",
    "frame_stack",
    "normalize",
    "env_kwargs",
    "residual",
    "critic_warmup",
)
ZOO_ONLY = (
    "env_wrapper",
    "vec_env_wrapper",
    "callback",
    "monitor_kwargs",
    "noise_type",
    "noise_std",
)


def resolve(raw: dict) -> Resolved:
    """Turn one env's hyperparameters (a dict of an rl-zoo3 YAML) into objects.

    The way ``rl_zoo3.exp_manager`` does; raises :class:`RunError` naming the key on any
    problem.
    """
    raw = dict(raw)
    unsupported = sorted(set(raw) & set(ZOO_ONLY))
    if unsupported:
        raise RunError(
            f"{', '.join(unsupported)}: rl-zoo3 keys servo-train does not apply "
            f"(train such a config with python -m rl_zoo3.train)"
        )
    hp = {k: v for k, v in raw.items() if k not in ENV_KEYS}
    for key in MODEL_KEYS_WITH_SCHEDULES:
        if key in hp:
            hp[key] = schedule(hp[key], key)
    if isinstance(hp.get("policy_kwargs"), str):
        hp["policy_kwargs"] = parse_expression(hp["policy_kwargs"], "policy_kwargs")
    if "policy_kwargs" in hp and not isinstance(hp["policy_kwargs"], dict):
        raise RunError(
            f"policy_kwargs must be a mapping or a dict(...) string; got {raw['policy_kwargs']!r}"
        )
    if "train_freq" in hp and isinstance(hp["train_freq"], list):
        hp["train_freq"] = tuple(hp["train_freq"])  # as zoo does: YAML has no tuples
    norm = raw.get("normalize")
    if isinstance(norm, str):
        norm = parse_expression(norm, "normalize", classes=False)
    if norm is True:
        norm = {}
    if norm is False:
        norm = None
    if norm is not None and not isinstance(norm, dict):
        raise RunError(f"normalize must be a bool, a dict or a dict(...) string; got {norm!r}")
    if norm is not None and "gamma" in raw:
        norm = {**norm, "gamma": raw["gamma"]}  # zoo: the normaliser discounts as the algo
    residual = raw.get("residual")
    if isinstance(residual, str):
        residual = parse_expression(residual, "residual", classes=False)
    if residual is not None:
        if not (
            isinstance(residual, dict)
            and set(residual) <= {"scale", "base", "corrects", *RESIDUAL_IDENT_FLAGS}
        ):
            raise RunError(
                "residual must be a mapping of scale (and base, corrects, "
                f"{', '.join(RESIDUAL_IDENT_FLAGS)}); got {raw['residual']!r}"
            )
        base = residual.get("base", "zone-adaptive")
        if base not in RESIDUAL_BASES:
            raise RunError(f"residual base must be one of {RESIDUAL_BASES}; got {base!r}")
        corrects = residual.get("corrects", "action")
        if corrects not in RESIDUAL_TARGETS:
            raise RunError(f"residual corrects must be one of {RESIDUAL_TARGETS}; got {corrects!r}")
        flags = {f: residual[f] for f in RESIDUAL_IDENT_FLAGS if f in residual}
        try:
            check_base_flags(base, flags)
        except ValueError as e:
            raise RunError(str(e)) from None
        try:
            residual = {"scale": check_residual_scale(residual.get("scale", 0.25)), "base": base}
        except ValueError as e:
            raise RunError(str(e)) from None
        if corrects != "action":  # the default stays out: older runs resolve as they did
            residual["corrects"] = corrects
        residual.update(flags)  # as named: a run's config resolves as it was written
    env_kwargs = raw.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise RunError(f"env_kwargs must be a mapping; got {env_kwargs!r}")
    out = Resolved(
        raw=raw,
        model_kwargs=hp,
        policy=str(raw.get("policy", "MlpPolicy")),
        frame_stack=_frame_stack(raw.get("frame_stack")),
        normalize=norm,
        env_kwargs=dict(env_kwargs),
        residual=residual,
    )
    for key in ("n_envs", "n_timesteps"):
        if key in raw:
            v = raw[key]
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not math.isfinite(v)
                or v != int(v)
                or not 1 <= v <= MAX_COUNT
            ):
                raise RunError(f"{key} must be an integer in [1, {MAX_COUNT:g}]; got {v!r}")
            setattr(out, key, int(v))
    warm = raw.get("critic_warmup", 0)
    if isinstance(warm, bool) or not isinstance(warm, int) or not 0 <= warm <= 1000:
        raise RunError(f"critic_warmup must be an integer in [0, 1000] (rollouts); got {warm!r}")
    out.critic_warmup = warm
    return out


MAX_FRAME_STACK = 64  # 6.4 s of observations; the runs stack 4


def _frame_stack(v) -> int:
    """``frame_stack`` as an int in ``[1, MAX_FRAME_STACK]``; absent, null or 0: 1 (zoo's)."""
    if v is None or v == 0:
        return 1
    if isinstance(v, bool) or not isinstance(v, int | float) or v != v or v != int(v):
        raise RunError(f"frame_stack must be an integer in [1, {MAX_FRAME_STACK}]; got {v!r}")
    if not 1 <= v <= MAX_FRAME_STACK:
        raise RunError(f"frame_stack must be an integer in [1, {MAX_FRAME_STACK}]; got {v!r}")
    return int(v)


def read_hyperparams(path, env_id: str = ENV_ID) -> dict:
    """The entry for ``env_id`` of an rl-zoo3-style YAML (or of a run's ``config.yml``).

    A file keyed by the pre-0.2 id ``ServoTuning-v0`` is read as the same env's.
    """
    path = Path(path)
    try:
        doc = read_yaml(path)
    except (OSError, yaml.YAMLError) as e:
        raise RunError(f"cannot read hyperparameters {path}: {e}") from None
    if isinstance(doc, dict) and env_id == ENV_ID and env_id not in doc:
        env_id = LEGACY_ENV_ID  # a file written before 0.2, keyed by the old id
    if not isinstance(doc, dict) or env_id not in doc or not isinstance(doc[env_id], dict):
        raise RunError(f"{path} has no entry for {env_id}")
    return dict(doc[env_id])

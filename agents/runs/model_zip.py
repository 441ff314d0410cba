"""SB3 model zips loaded without unpickling: every pickled entry comes from ``config.yml``.

An SB3 ``model.zip`` holds ``data`` (JSON; the entries JSON cannot hold are cloudpickled
into it as ``{":serialized:": base64}``: the spaces, the policy's class and kwargs, the
schedules, the last observations, the episode buffers) and the tensors (``policy.pth``,
``policy.optimizer.pth``, ``pytorch_variables.pth``), which SB3 >= 2.x reads with
``torch.load(weights_only=True)``.  SB3's own remedy for the pickles is ``custom_objects``:
an entry named there is taken from it and not deserialised (``json_to_data``).
:func:`custom_objects` names every pickled entry of a zip, each from what the run folder
says in text, and refuses a zip with an entry it cannot supply:

==========================================  =============================================
``policy_class``                            ``config.yml``'s ``policy``, by the algorithm's
                                            ``policy_aliases``
``policy_kwargs``                           ``config.yml``'s ``policy_kwargs``
``observation_space``, ``action_space``     the env stack ``config.yml`` describes (the
                                            caller builds it)
a constructor argument (``learning_rate``,  ``config.yml``'s value, else the algorithm's
``clip_range``, ``*_buffer_class``, ...)    default
``lr_schedule``, ``_last_obs``, ...         nothing: SB3 rebuilds them (``_setup_model``,
                                            the first ``reset``)
``ep_info_buffer``, ``ep_success_buffer``   empty (the episode statistics of the log)
==========================================  =============================================

The zip itself stays SB3's (``model.save``): plain SB3 still loads it, trusting it.
"""

from __future__ import annotations

import hashlib
import inspect
import io
import json
from collections import deque
from typing import Any

from agents.runs.errors import RunError

# Entries that SB3 rebuilds on load or at the first reset (``None`` is what a fresh model has).
REBUILT = ("lr_schedule", "_last_obs", "_last_original_obs", "_last_episode_starts",
           "_last_lstm_states")  # fmt: skip
EPISODE_BUFFERS = ("ep_info_buffer", "ep_success_buffer")


def zip_data(raw: bytes, what: str) -> dict:
    """The ``data`` JSON of the SB3 zip ``raw``; :class:`RunError` naming ``what`` if unreadable."""
    import zipfile

    try:
        with zipfile.ZipFile(io.BytesIO(raw)) as z:
            doc = json.loads(z.read("data"))
    except (zipfile.BadZipFile, KeyError, ValueError, OSError, EOFError) as e:
        raise RunError(
            f"{what} is not a readable SB3 model zip ({type(e).__name__}: {e})"
        ) from None
    if not isinstance(doc, dict):
        raise RunError(f"{what}: its data is not a JSON object")
    return doc


def pickled_entries(data: dict) -> list[str]:
    """The entries of a zip's ``data`` that SB3 would unpickle (``:serialized:``)."""
    return sorted(k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v)


def custom_objects(data: dict, info, algo_cls, observation_space, action_space) -> dict:
    """Every pickled entry of ``data`` (and the policy's definition), from the run's text.

    ``info``: the run's ``agents.runs.model_set.RunInfo``; the spaces: those of the env
    stack its ``config.yml`` describes.  :class:`RunError` naming an entry that cannot be
    supplied (the table of the module docstring).
    """
    res = info.resolved
    aliases = getattr(algo_cls, "policy_aliases", {})
    if res.policy not in aliases:
        raise RunError(
            f"{info.run}: policy {res.policy!r} is not one of {algo_cls.__name__}'s "
            f"{sorted(aliases)} (a class path would have to be imported from the zip)"
        )
    kwargs = dict(res.model_kwargs.get("policy_kwargs") or {})
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    params = inspect.signature(algo_cls.__init__).parameters
    if issubclass(algo_cls, OffPolicyAlgorithm) and "use_sde" in params:  # SB3 adds it there
        kwargs.setdefault("use_sde", bool(res.model_kwargs.get("use_sde", False)))
    out: dict[str, Any] = {
        "policy_class": aliases[res.policy],
        "policy_kwargs": kwargs,
        "observation_space": observation_space,
        "action_space": action_space,
    }
    window = data.get("_stats_window_size", 100)
    if not isinstance(window, int) or not 1 <= window <= 1_000_000:
        raise RunError(f"{info.run}: the zip's _stats_window_size {window!r} is not in [1, 1e6]")
    for key in pickled_entries(data):
        if key in out:
            continue
        if key in REBUILT:
            out[key] = None
        elif key in EPISODE_BUFFERS:
            out[key] = deque(maxlen=window)
        elif key in params and key not in ("policy", "env"):
            default = params[key].default
            if key in res.model_kwargs:
                out[key] = res.model_kwargs[key]
            elif default is not inspect.Parameter.empty:
                out[key] = default
            else:
                raise RunError(f"{info.run}: config.yml gives no {key} (a required argument)")
        else:
            raise RunError(
                f"{info.run}: the model zip pickles {key!r}, which config.yml does not "
                "give; it is refused rather than unpickled"
            )
    return out


def load_model(checked, algo_cls, *, observation_space, action_space, env=None, **kwargs):
    """The model of the checked set ``checked``, loaded without unpickling anything.

    Its zip's bytes are read once and must be the ones its manifest lists (if it has
    one); the pickled entries come from :func:`custom_objects`, the tensors are read with
    ``torch.load(weights_only=True)`` (SB3's ``load_from_zip_file``).  With ``env``, the
    spaces are the env's.  :class:`RunError` if the model does not load.
    """
    path = checked.ms.model
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise RunError(f"cannot read {path}: {e}") from None
    _check_manifest(checked, raw)
    data = zip_data(raw, str(path))
    if env is not None:
        observation_space, action_space = env.observation_space, env.action_space
    objs = custom_objects(data, checked.info, algo_cls, observation_space, action_space)
    try:
        return algo_cls.load(io.BytesIO(raw), env=env, device="cpu", custom_objects=objs, **kwargs)
    except Exception as e:
        raise RunError(
            f"cannot load {path} as {algo_cls.__name__}: {type(e).__name__}: {e}"
        ) from None


def _check_manifest(checked, raw: bytes) -> None:
    """The bytes read must be those the manifest lists (check_set hashed the file earlier)."""
    from agents.runs.manifest import listed_sha256

    want = listed_sha256(checked.ms.manifest, "model")
    if want is not None and hashlib.sha256(raw).hexdigest() != want:
        raise RunError(f"{checked.ms.model} changed after it was checked against its manifest")


def policy_state(path) -> dict:
    """The policy's ``state_dict`` saved in the SB3 zip ``path``, tensors only.

    Read as SB3's ``load_parameters`` reads it (``load_data=False``: ``data`` and its
    pickles are not read; ``torch.load(weights_only=True)``).  :class:`RunError` if the zip
    holds no readable ``policy.pth``.
    """
    from stable_baselines3.common.save_util import load_from_zip_file

    try:
        _, params, _ = load_from_zip_file(str(path), load_data=False, device="cpu")
    except Exception as e:
        raise RunError(f"cannot read the policy of {path}: {type(e).__name__}: {e}") from None
    state = params.get("policy") if params else None
    if not isinstance(state, dict):
        raise RunError(f"{path} holds no policy.pth state_dict")
    return state


def rewrite_pickles(raw: bytes, objs: dict, what: str) -> bytes:
    """The SB3 zip ``raw`` with ``data``'s pickled entries written anew from ``objs``.

    Every member but ``data`` (the weights among them) is copied byte for byte; in
    ``data``, each entry of ``objs`` is replaced by ``data_to_json``'s form of it (a
    pickle this process wrote, of an object built from the run's text), so no pickle of
    the source zip survives.  For ``zoo-export``.
    """
    import zipfile

    from stable_baselines3.common.save_util import data_to_json

    doc = zip_data(raw, what)
    fresh = json.loads(data_to_json(objs))
    left = sorted(set(pickled_entries(doc)) - set(fresh))
    if left:  # custom_objects() supplies every one; a safeguard for rl-zoo3's reader
        raise RunError(f"{what}: no value to write for its pickled entries {left}")
    doc.update(fresh)
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(raw)) as zin, zipfile.ZipFile(out, "w") as zout:
        for member in zin.infolist():
            if member.filename == "data":
                zout.writestr(member, json.dumps(doc, indent=4).encode())
            else:
                zout.writestr(member, zin.read(member))
    return out.getvalue()

"""Write a run's :class:`~agents.export.graph.ControllerGraph` as ``policy.onnx`` + ``policy.json``.

``policy.onnx`` (opset :data:`OPSET`, one dynamic batch axis ``batch``)::

    inputs   obs        float32 (batch, F)      the env's raw observation, one frame
             stack      float32 (batch, k F)    zeros at an episode's start, else the
                                                last call's stack_out
    outputs  action     float32 (batch, 2)      the action, in the env's box
             stack_out  float32 (batch, k F)    to pass as stack at the next step

``policy.json`` (the sidecar) says what the numbers mean: the tensors above, the
observation's layout and scaling (``servo_env.envs.interface.ObservationLayout``), the
action's map to the set-points (``ActionMap``), the env id and options the run was
trained with, the source run and the opset.  Both are checked before they are
written (``onnx.checker`` on the graph), through ``servo_env.common.fileio.atomic_write``.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from agents.export.graph import ControllerGraph
from servo_env import TRACKING_ID
from servo_env.common.fileio import atomic_write
from servo_env.envs import interface

if TYPE_CHECKING:
    from agents.learning.rl import LearnedPolicy

OPSET = 17  # an opset of 2022: runtimes older than the newest read it too
GRAPH, SIDECAR = "policy.onnx", "policy.json"
INPUTS, OUTPUTS = ("obs", "stack"), ("action", "stack_out")
# Options of the env's constructor that are not EnvConfig's.
NOT_CONFIG = ("num_envs", "max_episode_steps", "atlas", "render_mode")


def onnx_bytes(graph: ControllerGraph, opset: int = OPSET) -> bytes:
    """``graph`` exported by torch's TorchScript-based exporter and checked by ``onnx.checker``."""
    import onnx

    obs = torch.zeros(1, graph.frame)
    stack = torch.zeros(1, graph.k * graph.frame)
    batch = {0: "batch"}
    with tempfile.TemporaryDirectory() as tmp, torch.no_grad(), warnings.catch_warnings():
        path = Path(tmp) / GRAPH
        # dynamo=False: the TorchScript exporter, which needs no onnxscript (the dynamo
        # exporter does); torch 2.9+ warns that it is deprecated, still there in torch 2.x.
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            graph,
            (obs, stack),
            path,
            input_names=list(INPUTS),
            output_names=list(OUTPUTS),
            dynamic_axes=dict.fromkeys(INPUTS + OUTPUTS, batch),
            opset_version=opset,
            dynamo=False,
        )
        data = path.read_bytes()
    onnx.checker.check_model(onnx.load_from_string(data), full_check=True)
    return data


def _env_config(env_id: str, env_kwargs: dict):
    from servo_env.envs.config import EnvConfig
    from servo_env.envs.tracking.config import TrackingConfig

    cls = TrackingConfig if env_id == TRACKING_ID else EnvConfig
    return cls(**{k: v for k, v in env_kwargs.items() if k not in NOT_CONFIG})


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, str | int | float | bool) or v is None:
        return v
    return repr(v)


def sidecar(policy: LearnedPolicy, graph: ControllerGraph, opset: int = OPSET) -> dict:
    """The sidecar's content for ``policy`` exported as ``graph`` (module docstring)."""
    env_id = policy.checked.info.env_id
    cfg = _env_config(env_id, policy.env_kwargs)
    layout = interface.ObservationLayout.from_config(cfg)
    actions = interface.ActionMap.from_config(cfg)
    f, k = graph.frame, graph.k
    if layout.frame_size != f:
        raise ValueError(
            f"the run's frames hold {f} values but its env options give {layout.frame_size}"
        )
    m = layout.n_samples
    signals = {
        "phi": ("speed", interface.PHI_CENTRE, interface.PHI_SCALE),
        "p1": ("pressure p1", interface.P_CENTRE, interface.P_SCALE),
        "p2": ("pressure p2", interface.P_CENTRE, interface.P_SCALE),
        "cmd": ("command v_i", interface.CMD_CENTRE, interface.CMD_SCALE),
    }
    elements = {
        name: {
            "what": what,
            "slice": [q * m, (q + 1) * m],
            "value": f"element * {scale} + {centre}",
        }
        for q, (name, (what, centre, scale)) in enumerate(signals.items())
    }
    elements["u"] = {
        "what": "the applied set-points (u_x0, u_p_r), in action units",
        "slice": [4 * m, 4 * m + 2],
        "value": "element",
    }
    if layout.observe_temperature:
        elements["temperature"] = {
            "what": "oil temperature",
            "slice": [4 * m + 2, 4 * m + 3],
            "value": f"element * {interface.T_SCALE} + {interface.T_NOMINAL}",
        }
    ms = policy.checked.ms
    tensor = {"dtype": "float32"}
    return {
        "graph": GRAPH,
        "opset": opset,
        "inputs": {
            "obs": {**tensor, "shape": ["batch", f], "what": "the env's raw observation"},
            "stack": {
                **tensor,
                "shape": ["batch", k * f],
                "what": "zeros at an episode's start, else the last call's stack_out",
            },
        },
        "outputs": {
            "action": {
                **tensor,
                "shape": ["batch", 2],
                "what": "the deterministic action, in [low, high]",
            },
            "stack_out": {**tensor, "shape": ["batch", k * f], "what": "feed back as stack"},
        },
        "observation": {
            "frame_size": f,
            "n_samples": m,
            "elements": elements,
            "clipped_to": [-interface.OBS_BOUND, interface.OBS_BOUND],
            "frame_stack": k,
            "normalisation": None
            if not graph.normalise
            else {
                "order": "stack, then normalise" if graph.stack_first else "normalise, then stack",
                "clip_obs": graph.clip_obs,
                "in_graph": True,
            },
        },
        "action": {
            "low": np.asarray(graph.low).tolist(),
            "high": np.asarray(graph.high).tolist(),
            "u_x0": f"x0 = exp(l0 + (u + 1)/2 (l1 - l0)), l = log {list(actions.x0_range)}",
            "u_p_r": f"p_r dial = a + (u + 1)/2 (b - a), (a, b) = {list(actions.p_r_range)}",
            "relief_sag": actions.relief_sag,
            "rate_limits_per_s": _jsonable(cfg.rate_limits),
            "control_interval_s": cfg.control_interval,
        },
        "env": {"id": env_id, "options": _jsonable(policy.env_kwargs)},
        "source": {
            "model": str(ms.model),
            "run": str(ms.run),
            "kind": ms.kind,
            "algo": policy.algo,
            "timesteps": policy.checked.timesteps,
            "model_sha256": hashlib.sha256(ms.model.read_bytes()).hexdigest(),
            "caveat": policy.caveat,  # rl-zoo3's best model with its later statistics
        },
    }


def export(policy: LearnedPolicy, out: Path, opset: int = OPSET) -> tuple[Path, Path]:
    """Write ``out/policy.onnx`` and ``out/policy.json`` for ``policy``; their paths.

    ``ValueError`` (the reason) if the run cannot be one graph (``graph.refusal``).
    """
    graph = ControllerGraph.of(policy)
    data = onnx_bytes(graph, opset)
    side = sidecar(policy, graph, opset)
    out.mkdir(parents=True, exist_ok=True)
    paths = out / GRAPH, out / SIDECAR
    with atomic_write(paths[0]) as tmp:
        Path(tmp).write_bytes(data)
    with atomic_write(paths[1]) as tmp:
        Path(tmp).write_text(json.dumps(side, indent=2) + "\n", encoding="utf-8")
    return paths

"""An exported servo-tune policy as a rig's controller: numpy and onnxruntime, nothing else.

    python docs/examples/onnx_controller.py DIR OBS.npz

DIR holds ``policy.onnx`` and ``policy.json`` (``python -m agents.export onnx RUN --out
DIR``); OBS.npz holds observations recorded from the env with the actions the torch
policy took (``python -m agents.export record RUN --out OBS.npz``).  The script runs
the controller over them as a rig would, one control step at a time, and prints how
far its actions are from torch's; it exits 1 if any differs by more than 1e-5.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import onnxruntime as ort

TOLERANCE = 1e-5


class Controller:
    """One exported policy on one core: ``step(obs) -> action``; ``reset`` at episode starts."""

    def __init__(self, folder: Path, n: int = 1):
        self.spec = json.loads((folder / "policy.json").read_text(encoding="utf-8"))
        options = ort.SessionOptions()
        options.intra_op_num_threads = options.inter_op_num_threads = 1
        self.session = ort.InferenceSession(
            str(folder / self.spec["graph"]), options, providers=["CPUExecutionProvider"]
        )
        self.stack_size = self.spec["inputs"]["stack"]["shape"][1]
        self.stack = np.zeros((n, self.stack_size), np.float32)

    def reset(self, rows=slice(None)) -> None:
        """Forget the past frames of ``rows`` (all by default): a new episode starts there."""
        self.stack[rows] = 0.0

    def step(self, obs: np.ndarray) -> np.ndarray:
        """The action ``(n, 2)`` for the raw observations ``obs`` ``(n, frame_size)``."""
        action, self.stack = self.session.run(
            ["action", "stack_out"], {"obs": obs.astype(np.float32), "stack": self.stack}
        )
        return action


def main(folder: Path, recorded: Path) -> int:
    rec = np.load(recorded)
    obs, starts, torch_actions = rec["obs"], rec["episode_start"], rec["action"]
    steps, n, _ = obs.shape
    controller = Controller(folder, n)
    worst = 0.0
    for t in range(steps):
        controller.reset(starts[t])
        action = controller.step(obs[t])
        worst = max(worst, float(np.abs(action - torch_actions[t]).max()))
    print(
        f"{steps * n} observations ({n} envs x {steps} steps, {int(starts.sum())} episode "
        f"starts): max |onnx - torch| = {worst:.2e}"
    )
    return 0 if worst <= TOLERANCE else 1


if __name__ == "__main__":
    if len(sys.argv) != 3:
        print("usage: " + __doc__.split("\n\n")[1].strip(), file=sys.stderr)
        sys.exit(2)
    sys.exit(main(Path(sys.argv[1]), Path(sys.argv[2])))

"""Running an exported ONNX controller with onnxruntime and numpy only: what a robot without torch runs.

This module imports neither torch nor the rest of snakerl (``tests/test_export.py`` runs it in a process where
torch is never imported). The file's metadata (``metadata_props["snakerl"]``, JSON) names the inputs in order
with their widths, which of them are policy state and the state's reset values, the action layout, the CPG
the actions drive and the run the networks came from (docs/export.md).
"""

from __future__ import annotations

import json

import numpy as np

METADATA_KEY = "snakerl"  # ONNX metadata_props key; in a .pt2 package the extra file ``snakerl.json``


class OnnxController:
    """One exported controller: ``initial_state(batch)`` gives its state at a reset, ``step(observations,
    state)`` one control step, returning the action and the next state (numpy arrays [batch, width])."""

    def __init__(self, path, threads: int = 1):
        import onnxruntime as ort

        options = ort.SessionOptions()
        options.intra_op_num_threads = threads  # the robot's one core: no thread pool spinning beside the CPG
        options.inter_op_num_threads = 1
        self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        props = self.session.get_modelmeta().custom_metadata_map
        if METADATA_KEY not in props:
            raise ValueError(f"{path} has no {METADATA_KEY!r} metadata: allowed a file written by "
                             "experiments/export.py")
        self.metadata = json.loads(props[METADATA_KEY])
        self.inputs = self.metadata["inputs"]
        self.outputs = [out["name"] for out in self.metadata["outputs"]]
        self.state_of = {out["name"]: out["state"] for out in self.metadata["outputs"] if "state" in out}

    def initial_state(self, batch: int = 1) -> dict[str, np.ndarray]:
        return {entry["name"]: np.full((batch, entry["width"]), entry["reset"], dtype=entry["dtype"])
                for entry in self.inputs if entry["role"] == "state"}

    def run(self, feeds: dict[str, np.ndarray]) -> list[np.ndarray]:
        """The raw outputs (``metadata["outputs"]`` order) for every input by name."""
        return self.session.run(self.outputs, feeds)

    def step(self, observations: dict[str, np.ndarray], state: dict[str, np.ndarray]
             ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        outputs = dict(zip(self.outputs, self.run(observations | state)))
        return outputs["action"], {self.state_of[name]: value for name, value in outputs.items()
                                   if name in self.state_of}


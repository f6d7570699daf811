"""Exported controllers (snakerl.export): the ONNX and .pt2 files of Table I's seed-0 C1 + R2 + mixer take the
eager policy's actions on the recorded rollout of tests/fixtures/reference_actions.pt, the ONNX file runs
in onnxruntime in a process that never imports torch, and a .pt2 that could unpickle is refused. Bad export
requests are among the entry points' bad inputs (tests/test_validation.py)."""

from __future__ import annotations

import io
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch
from tensordict import TensorDict

from snakerl.controllers.r2 import zeta_entries
from snakerl.evaluation.runner import stage_policy
from snakerl.export import TOLERANCE, ExportedPolicy, check_pt2, export_stage, load_pt2
from snakerl.training.checkpoint import CheckpointError
from test_safety import Payload

ROOT = Path(__file__).resolve().parent.parent
STAGE = ROOT / "results" / "paper" / "seed0" / "fictitious_play"
FIXTURE = ROOT / "tests" / "fixtures" / "reference_actions.pt"
RANDOM_OPS = ("rand", "bernoulli", "multinomial", "normal", "Random")  # torch targets and ONNX op types
N = 4


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("export")
    paths = {"onnx": out / "aware.onnx", "pt2": out / "aware.pt2"}
    export_stage(STAGE, paths)
    return paths


@pytest.fixture(scope="module")
def recorded() -> dict[str, torch.Tensor]:
    """The recorded deterministic rollout [steps, tests, ...]: zeta's named entries, the event flags, is_init on
    the first step, and the actions recorded with it."""
    ref = torch.load(FIXTURE, weights_only=True)["fictitious_play/det"]
    is_init = torch.zeros_like(ref["event"])
    is_init[0] = True
    return zeta_entries(ref["zeta"], N) | {"event": ref["event"], "is_init": is_init, "action": ref["action"],
                                           "option": ref["option"]}


def steps_as_batch(recorded) -> TensorDict:
    """Every recorded step of every test as one batch (the file's batch is dynamic)."""
    return TensorDict({k: v.flatten(0, 1) for k, v in recorded.items() if k not in ("action", "option")},
                      batch_size=[recorded["event"].numel()])


@pytest.mark.parametrize("fmt", ["onnx", "pt2"])
def test_exported_file_acts_as_the_eager_policy(exported, recorded, fmt):
    eager = stage_policy(STAGE)
    with torch.no_grad():
        want = eager(steps_as_batch(recorded))
    got = ExportedPolicy(exported[fmt])(steps_as_batch(recorded))
    assert (got["action"] - want["action"]).abs().max() <= TOLERANCE
    assert (want["action"] - recorded["action"].flatten(0, 1)).abs().max() <= TOLERANCE  # the recorded actions too
    for key in ("c1_prev_action", "c1_prev_option", "c1_prev_beta"):
        assert (got["next", key] - want["next", key]).abs().max() <= TOLERANCE, key
    assert torch.equal(got["next", "c1_prev_option"], want["next", "c1_prev_option"])  # the same options


def test_exported_graphs_are_deterministic_and_described(exported):
    """No random op in either graph (the option is the argmax, the tonic action the mean), and the metadata
    names the inputs in the policy's order, the state's reset values, the action, the CPG and the run."""
    program, meta = load_pt2(exported["pt2"])
    targets = [str(node.target) for node in program.graph.nodes if node.op == "call_function"]
    assert targets and not [t for t in targets if any(op in t for op in RANDOM_OPS)]
    model = onnx.load(str(exported["onnx"]))
    assert not [n.op_type for n in model.graph.node if any(op in n.op_type for op in RANDOM_OPS)]
    assert json.loads({p.key: p.value for p in model.metadata_props}["snakerl"]) == meta
    assert [e["name"] for e in meta["inputs"]] == stage_policy(STAGE).in_keys
    assert [i.name for i in model.graph.input] == [e["name"] for e in meta["inputs"]]
    state = {e["name"]: e["reset"] for e in meta["inputs"] if e["role"] == "state"}
    assert state == {"c1_prev_action": [0.0] * N, "c1_prev_option": [-1.0], "c1_prev_beta": [0.0]}
    assert meta["action"]["names"] == ["u_1", "u_2", "u_3", "u_4", "K_f"] and meta["action"]["high"][-1] == 1.0
    assert meta["cpg"]["substeps"] == 10 and meta["cpg"]["tau_r"] == 0.7696
    run = json.loads((STAGE / "run.json").read_text())
    assert meta["source"]["stage"] == "fictitious_play" and meta["source"]["trained_commits"] == run["git_commits"]


ONNX_ONLY = """
import sys
import numpy as np
from snakerl.runtime import OnnxController

data = np.load(sys.argv[2])
controller = OnnxController(sys.argv[1])
state = controller.initial_state(data["event"].shape[1])
actions = []
for t in range(data["event"].shape[0]):  # step by step, the state fed back as a robot would
    observations = {e["name"]: data[e["name"]][t] for e in controller.inputs if e["role"] != "state"}
    action, state = controller.step(observations, state)
    actions.append(action)
np.save(sys.argv[3], np.stack(actions))
assert "torch" not in sys.modules, "torch was imported"
"""


def test_onnx_runs_without_torch(exported, recorded, tmp_path):
    """The ONNX file, its state fed back step by step, in a process that never imports torch: the recorded
    actions."""
    np.savez(tmp_path / "obs.npz", **{k: v.numpy() for k, v in recorded.items()})
    done = subprocess.run([sys.executable, "-c", ONNX_ONLY, str(exported["onnx"]), str(tmp_path / "obs.npz"),
                           str(tmp_path / "actions.npy")], cwd=ROOT, capture_output=True, text=True, timeout=120,
                          env={"PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr
    assert np.abs(np.load(tmp_path / "actions.npy") - recorded["action"].numpy()).max() <= TOLERANCE


@pytest.mark.parametrize("plant", ["pickled_weight", "pickled_sample_inputs"])
def test_pt2_that_could_unpickle_is_refused(exported, tmp_path, plant):
    """torch.export.load would unpickle a payload flagged use_pickle, and retry a .pt member the restricted
    unpickler refuses with the unrestricted one: such a file is refused before torch.export.load sees it."""
    bad = tmp_path / "bad.pt2"
    with zipfile.ZipFile(exported["pt2"]) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if plant == "pickled_weight" and item.filename.endswith("model_weights_config.json"):
                config = json.loads(data)
                next(iter(config["config"].values()))["use_pickle"] = True
                data = json.dumps(config).encode()
            elif plant == "pickled_sample_inputs" and item.filename.endswith(".pt"):
                buffer = io.BytesIO()
                torch.save({"inputs": Payload(tmp_path / "payload_ran")}, buffer)
                data = buffer.getvalue()
            dst.writestr(item, data)
    with pytest.raises(CheckpointError, match="is refused"):
        check_pt2(bad)
    assert not (tmp_path / "payload_ran").exists()
    check_pt2(exported["pt2"])  # the file as written passes

"""A trained controller as one self-contained file (ONNX or a torch.export ``.pt2``), and its closed-loop check.

The exported function is the stage's deterministic policy, the one :func:`snakerl.load_controller` returns (C1's
most likely option, switching where beta > 0.5, mean tonic actions; R2's mean), traced by ``torch.export`` over
plain tensors: the real modules, observation scaling included, with a dynamic batch. Its policy state (C1's
memory ``c1_prev_*``) is explicit: an input per state key and an output ``next.<key>`` to feed back on the next
step. The file records (JSON: ONNX ``metadata_props["snakerl"]``, the ``.pt2`` package's extra file
``snakerl.json``) the inputs in order with their widths and roles, the state's reset values, the action layout,
the CPG the action drives and the run the networks came from. docs/export.md has the layout and the figures.
"""

from __future__ import annotations

import io
import json
import logging
import pickle
import warnings
import zipfile
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase
from torch import nn

from snakerl.config import EXPORT_FORMATS, ConfigError, EnvConfig
from snakerl.env.snake_env import observation_layout
from snakerl.runtime import METADATA_KEY, OnnxController
from snakerl.training.checkpoint import CheckpointError, write_bytes_atomic

PT2_METADATA = f"{METADATA_KEY}.json"
TOLERANCE = 1e-5  # the largest action difference the closed-loop check accepts
# torch's own export internals (2.13), on every export: nothing of ours to change
warnings.filterwarnings("ignore", message=r".*isinstance\(treespec, LeafSpec\)", category=FutureWarning)


def key_name(key) -> str:
    """A TensorDict key as an input/output name: ``("next", "c1_prev_action")`` -> ``next.c1_prev_action``."""
    return ".".join(key) if isinstance(key, tuple) else key


def name_key(name: str):
    """The inverse of :func:`key_name`."""
    return tuple(name.split(".")) if "." in name else name


class TensorPolicy(nn.Module):
    """The TensorDict policy over tensors: its inputs in ``in_keys`` order, its ``out_keys`` as a tuple (what
    torch.export traces)."""

    def __init__(self, policy: TensorDictModuleBase, in_keys: list[str], out_keys: list):
        super().__init__()
        self.policy, self.in_keys, self.out_keys = policy, in_keys, out_keys

    def forward(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        td = self.policy(TensorDict(dict(zip(self.in_keys, inputs)), batch_size=inputs[0].shape[:1]))
        return tuple(td.get(key) for key in self.out_keys)


def interface(policy: TensorDictModuleBase, reset: TensorDict, action_width: int) -> tuple[list[dict], list[dict]]:
    """The inputs (name, width, dtype, role; state with its reset value) and outputs of ``policy``, from a reset
    TensorDict of its env. State is what the policy reads and writes back under ``("next", key)``."""
    layout = observation_layout(reset.get("curvature").shape[-1])
    inputs = []
    for key in policy.in_keys:
        value = reset.get(key)
        entry = {"name": key, "width": value.shape[-1], "dtype": str(value.dtype).removeprefix("torch.")}
        if ("next", key) in policy.out_keys:
            entry |= {"role": "state", "reset": value[0].tolist()}
        elif value.dtype == torch.bool:
            entry["role"] = "flag"
        else:
            entry |= {"role": "observation"} | ({"scale": layout[key]} if key in layout else {})
        inputs.append(entry)
    state = [{"name": f"next.{e['name']}", "width": e["width"], "dtype": e["dtype"], "state": e["name"]}
             for e in inputs if e["role"] == "state"]
    return inputs, [{"name": "action", "width": action_width, "dtype": "float32"}, *state]


def describe(cfg: EnvConfig, action_spec, inputs: list[dict], outputs: list[dict], source: dict) -> dict:
    """The file's metadata: everything a robot needs to feed it and to run its action."""
    n, space = cfg.robot.n_links, action_spec.space
    names = [f"u_{i + 1}" for i in range(n)] + ["K_f"] if cfg.actuation == "cpg" else [
        f"command_{i + 1}" for i in range(n)]
    return {
        "format_version": 1,
        "inputs": inputs, "outputs": outputs,
        "action": {"actuation": cfg.actuation, "names": names, "low": space.low[0].tolist(),
                   "high": space.high[0].tolist()},
        "cpg": None if cfg.actuation != "cpg" else asdict(cfg.cpg) | {
            "n_links": n, "physics_dt": cfg.physics_dt, "control_dt": cfg.control_dt, "substeps": cfg.substeps,
            "integration": "Euler steps of eq. (2) at physics_dt, the action held for control_dt "
                           "(snakerl/cpg.py); the chambers get output_gain * psi"},
        "observations": {"scenario": cfg.scenario, "contact_scale": cfg.contact_scale,
                         "obstacle_sensing_range": cfg.obstacle_sensing_range,
                         "event_detection_distance": cfg.event.detection_distance,
                         "is_init": "true on the first step of a task: the state inputs count as their reset values"},
        "source": source,
    }


def stage_source(stage_dir: Path, row: str) -> dict:
    """Where the networks came from: the run, the stage, its row, and what the stage's run.json recorded."""
    from snakerl.training.loop import git_commit

    info_path = stage_dir / "run.json"
    info = json.loads(info_path.read_text()) if info_path.exists() else {}
    return {"run_dir": str(stage_dir.parent), "stage": stage_dir.name, "row": row,
            "trained_commits": info.get("git_commits"), "trained_command": info.get("command"),
            "exported_commit": git_commit(), "torch": torch.__version__}


def export_policy(policy: TensorDictModuleBase, env_cfg: EnvConfig, outs: dict[str, Path], source: dict) -> dict:
    """Write ``policy`` (deterministic) acting in ``env_cfg``'s robot to each ``outs`` file (format -> path),
    all from one trace; returns the metadata written with them."""
    from snakerl import make_env

    for fmt in outs:
        if fmt not in EXPORT_FORMATS:
            raise ConfigError(f"format={fmt!r} is invalid: allowed {'|'.join(EXPORT_FORMATS)}")
    env = make_env(replace(env_cfg, num_threads=1), num_envs=2, seed=0, policy=policy)  # batch 2: not specialised
    reset = env.reset()
    inputs, outputs = interface(policy, reset, env.action_spec.shape[-1])
    metadata = describe(env_cfg, env.action_spec, inputs, outputs, source)
    env.close()
    module = TensorPolicy(policy, [e["name"] for e in inputs], [name_key(o["name"]) for o in outputs]).eval()
    args = tuple(reset.get(e["name"]) for e in inputs)
    batch = torch.export.Dim("batch", min=1)
    with torch.no_grad():
        program = torch.export.export(module, args, dynamic_shapes=(({0: batch},) * len(args),))
        for fmt, out in outs.items():
            write_bytes_atomic(pt2_bytes(program, metadata) if fmt == "pt2" else onnx_bytes(program, metadata), out)
    return metadata


def pt2_bytes(program, metadata: dict) -> bytes:
    """The ExportedProgram as a ``torch.export.save`` package, its metadata the extra file ``snakerl.json``."""
    buffer = io.BytesIO()
    torch.export.save(program, buffer, extra_files={PT2_METADATA: json.dumps(metadata)})
    return buffer.getvalue()


def onnx_bytes(program, metadata: dict) -> bytes:
    """The ExportedProgram as an ONNX model (torch's dynamo exporter, weights inside) with its metadata."""
    for name in ("torch.onnx", "onnxscript", "onnx_ir"):  # each pass's INFO lines; "torchvision is not installed"
        logging.getLogger(name).setLevel(logging.ERROR)
    onnx_program = torch.onnx.export(program, dynamo=True, verbose=False, optimize=True,
                                     input_names=[e["name"] for e in metadata["inputs"]],
                                     output_names=[o["name"] for o in metadata["outputs"]])
    proto = onnx_program.model_proto
    proto.metadata_props.add(key=METADATA_KEY, value=json.dumps(metadata))
    return proto.SerializeToString()


def export_stage(stage_dir: Path, outs: dict[str, Path]) -> dict:
    """Export the deterministic policy of a trained stage directory (``runs/a/fictitious_play``) to ``outs``."""
    from snakerl.evaluation.runner import stage_setup

    policy, env_cfg, row = stage_setup(stage_dir)
    return export_policy(policy, env_cfg, outs, stage_source(Path(stage_dir), row))


def check_pt2(path: Path) -> None:
    """Refuse a ``.pt2`` whose loading could run code. ``torch.export.load`` unpickles weights and constants
    flagged ``use_pickle``, custom and opaque objects, and retries a ``.pt`` member (the sample inputs) with
    the unrestricted unpickler where the restricted one refuses it: a file with none of these loads as data."""
    try:
        with zipfile.ZipFile(path) as archive:
            for name in archive.namelist():
                if name.endswith("_config.json"):  # the weights' and constants' payload configs
                    payloads = json.loads(archive.read(name))["config"].values()
                    if any(p["use_pickle"] or not p["path_name"].startswith(("weight_", "tensor_")) for p in payloads):
                        raise pickle.UnpicklingError(name)
                elif name.endswith(".pt"):
                    torch.load(io.BytesIO(archive.read(name)), weights_only=True)
    except pickle.UnpicklingError:
        raise CheckpointError(f"{path} is refused: it holds pickled Python objects, and loading it could run code; "
                              "allowed a file written by experiments/export.py") from None
    except (zipfile.BadZipFile, OSError, ValueError, KeyError, TypeError) as err:
        raise CheckpointError(f"{path} cannot be loaded ({type(err).__name__}); allowed a complete .pt2 written by "
                              "experiments/export.py") from None


def load_pt2(path: Path) -> tuple[torch.export.ExportedProgram, dict]:
    """An exported ``.pt2`` (checked by :func:`check_pt2` first) and its metadata."""
    check_pt2(path)
    extra = {PT2_METADATA: ""}
    program = torch.export.load(str(path), extra_files=extra)
    if not extra[PT2_METADATA]:
        raise CheckpointError(f"{path} has no {PT2_METADATA}: allowed a file written by experiments/export.py")
    return program, json.loads(extra[PT2_METADATA])


class ExportedPolicy(TensorDictModuleBase):
    """An exported file acting in a SnakeEnv as the eager policy does: its inputs read by name from the step's
    TensorDict, ``action`` and the next state written under ``("next", key)``. ONNX runs in onnxruntime
    (``threads`` intra-op threads), ``.pt2`` as the loaded ExportedProgram's module."""

    def __init__(self, path, threads: int = 1):
        super().__init__()
        path = Path(path)
        if path.suffix == ".onnx":
            controller = OnnxController(path, threads)
            self.metadata = controller.metadata
            self.run = lambda xs: [torch.from_numpy(x) for x in controller.run(
                {e["name"]: x.numpy() for e, x in zip(self.metadata["inputs"], xs)})]
        else:
            program, self.metadata = load_pt2(path)
            module = program.module()
            self.run = lambda xs: module(*xs)
        self.in_keys = [e["name"] for e in self.metadata["inputs"]]
        self.out_keys = [name_key(o["name"]) for o in self.metadata["outputs"]]

    def forward(self, td):
        with torch.no_grad():
            outputs = self.run([td.get(key) for key in self.in_keys])
        for key, value in zip(self.out_keys, outputs):
            td.set(key, value)
        return td


class Lockstep(TensorDictModuleBase):
    """Acts with ``exported`` and runs ``eager`` on the same inputs, keeping each output's largest absolute
    difference over every step (the eager policy's primers reach the env through it)."""

    def __init__(self, exported: ExportedPolicy, eager: TensorDictModuleBase):
        super().__init__()
        self.exported, self.eager = exported, eager
        self.in_keys, self.out_keys = exported.in_keys, exported.out_keys
        self.max_diff = dict.fromkeys(map(key_name, self.out_keys), 0.0)
        self.steps = 0

    def forward(self, td):
        reference = self.eager(td.select(*self.eager.in_keys).copy())
        td = self.exported(td)
        for key in self.out_keys:
            diff = float((td.get(key).double() - reference.get(key).double()).abs().max())
            self.max_diff[key_name(key)] = max(self.max_diff[key_name(key)], diff)
        self.steps += 1
        return td


def closed_loop(paths: dict[str, Path], eager: TensorDictModuleBase, env_cfg: EnvConfig, tests: int, max_steps: int,
                seed: int) -> dict:
    """Each exported file (format -> path) driving the env on the seeded test tasks, the eager policy beside it
    on the same observations: the largest output differences over every step, and Table I's metrics against
    the eager policy's own run of the same tasks (a paired difference: a last-bit difference sends a chaotic
    rollout down another path, so only the file that matches to the bit keeps every task's path)."""
    from snakerl.evaluation.metrics import paired_difference
    from snakerl.evaluation.runner import run_tests

    base = run_tests(env_cfg, eager, tests, max_steps, seed)
    result = {"eager": {"success_rate": float(np.mean(base["success"]))}}
    for fmt, path in paths.items():
        lockstep = Lockstep(ExportedPolicy(path), eager)
        record = run_tests(env_cfg, lockstep, tests, max_steps, seed)
        same_path = (record["duration_s"] == base["duration_s"]) & (record["head_path_m"] == base["head_path_m"])
        result[fmt] = {"success_rate": float(np.mean(record["success"])), "max_abs_diff": lockstep.max_diff,
                       "policy_steps": lockstep.steps,
                       "same_outcome_tests": int((record["success"] == base["success"]).sum()),
                       "same_path_tests": int(same_path.sum()),
                       "minus_eager": paired_difference(record, base, seed)}
    return result


def passed(result: dict) -> bool:
    """Every file's actions within ``TOLERANCE`` of the eager policy's, and its success rate's paired interval
    against the eager run holding 0."""
    files = [r for name, r in result.items() if name in EXPORT_FORMATS]
    return all(r["max_abs_diff"]["action"] <= TOLERANCE and r["minus_eager"]["ci95"]["success_rate"][0] <= 0
               <= r["minus_eager"]["ci95"]["success_rate"][1] for r in files)

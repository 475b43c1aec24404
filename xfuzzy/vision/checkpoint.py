"""Training checkpoints: safetensors for every tensor (weights, best weights, Adam's state), JSON for
the rest; written atomically, ``state.json`` last (it names the tensor file)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch
from torch import nn

from xfuzzy.bundle import save_tensors_atomic, write_json_atomic

STATE: Final = "state.json"


def _state_tensors(prefix: str, state: Mapping[str, torch.Tensor]) -> dict[str, np.ndarray]:
    return {f"{prefix}.{k}": v.detach().cpu().contiguous().numpy() for k, v in state.items()}


def _optimizer_to_data(opt: torch.optim.Optimizer) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Adam's state as flat tensors ``optim.<param>.<key>`` plus JSON-able hyper-parameters."""
    sd = opt.state_dict()
    tensors, keys = {}, {}
    for pid, st in sd["state"].items():
        keys[str(pid)] = sorted(st)
        for key, value in st.items():
            tensors[f"optim.{pid}.{key}"] = torch.as_tensor(value).detach().cpu().contiguous().numpy()
    groups = [{k: list(v) if isinstance(v, tuple) else v for k, v in g.items()} for g in sd["param_groups"]]
    return tensors, {"param_groups": groups, "state_keys": keys}


def optimizer_from_data(opt: torch.optim.Optimizer, tensors: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> None:
    state = {
        int(pid): {key: torch.from_numpy(np.array(tensors[f"optim.{pid}.{key}"])) for key in keys}
        for pid, keys in meta["state_keys"].items()
    }
    groups = [{k: tuple(v) if k == "betas" else v for k, v in g.items()} for g in meta["param_groups"]]
    opt.load_state_dict({"state": state, "param_groups": groups})


def load_state(net: nn.Module, tensors: Mapping[str, np.ndarray], prefix: str) -> dict[str, torch.Tensor]:
    n = len(prefix) + 1
    return {k[n:]: torch.from_numpy(np.array(v)) for k, v in tensors.items() if k.startswith(prefix + ".")}


def save_checkpoint(
    folder: Path, epoch: int, net: nn.Module, best: Mapping[str, torch.Tensor], opt: torch.optim.Optimizer, state: dict
) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    name = f"epoch-{epoch:04d}.safetensors"
    optim_tensors, optim_meta = _optimizer_to_data(opt)
    tensors = {**_state_tensors("model", net.state_dict()), **_state_tensors("best", best), **optim_tensors}
    save_tensors_atomic(folder / name, tensors)
    write_json_atomic(folder / STATE, {**state, "epochs_done": epoch, "tensors": name, "optim": optim_meta})
    for old in folder.glob("epoch-*.safetensors"):
        if old.name != name:
            old.unlink(missing_ok=True)

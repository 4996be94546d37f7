"""Policies as plain weights: export from stable-baselines3, load without unpickling.

An SB3 ``.zip`` is a cloudpickle and runs code when loaded, so what is flown is only the
actor's (or Q-network's) linear layers in safetensors, evaluated here in numpy
(:class:`Mlp`).  :func:`read_stored_policy` reads a verified registry version's weights and
checks they fit its task; the tasks' own policies (:mod:`cfrl.rl.hover.policy`,
:mod:`cfrl.rl.hover.lowlevel_policy`) build on it.  Nothing here knows a task.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, Protocol, TypeVar

import numpy as np

from cfrl.errors import ArtifactError
from cfrl.rl.common.registry import Version

WEIGHTS_FILE = "actor.safetensors"
FORMAT = "cfrl-mlp-v1"
"""Weights ``l{i}.weight`` (out, in) and ``l{i}.bias`` (out,) for layers i = 0, 1, …, the
hidden activation (ReLU or tanh) between them; the output is tanh (TD3 actor) or linear
Q-values (DQN, argmax acts)."""
HIDDEN = ("relu", "tanh")


@dataclass(frozen=True)
class Mlp:
    """A multilayer perceptron in numpy (float32)."""

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    output: str
    """``tanh`` or ``linear``."""
    hidden: str = "relu"
    """Activation between layers: ``relu`` or ``tanh``."""

    @property
    def in_dim(self) -> int:
        return int(self.weights[0].shape[1])

    @property
    def out_dim(self) -> int:
        return int(self.weights[-1].shape[0])

    def __call__(self, x: np.ndarray) -> np.ndarray:
        # float64 arithmetic: a float32 matmul rounds differently with the batch size
        # (measured 6e-8), which a closed-loop rollout amplified into centimetres, so an
        # episode's result depended on which other episodes shared its batch
        h = np.asarray(x, dtype=np.float64)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = h @ w.T + b
            if i < last:
                h = np.maximum(h, 0.0) if self.hidden == "relu" else np.tanh(h)
        return np.tanh(h) if self.output == "tanh" else h

    def tensors(self) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            out[f"l{i}.weight"] = np.ascontiguousarray(w, dtype=np.float32)
            out[f"l{i}.bias"] = np.ascontiguousarray(b, dtype=np.float32)
        return out

    @classmethod
    def from_tensors(cls, t: dict[str, np.ndarray], output: str, hidden: str = "relu") -> Mlp:
        n = len(t) // 2
        if n < 1 or set(t) != {f"l{i}.{k}" for i in range(n) for k in ("weight", "bias")}:
            raise ArtifactError(f"weights are not in the {FORMAT} layout: {sorted(t)[:6]}")
        ws = tuple(np.asarray(t[f"l{i}.weight"], np.float32) for i in range(n))
        bs = tuple(np.asarray(t[f"l{i}.bias"], np.float32) for i in range(n))
        for i in range(n):
            if ws[i].ndim != 2 or bs[i].shape != (ws[i].shape[0],):
                raise ArtifactError(f"layer {i} has inconsistent shapes")
            if i and ws[i].shape[1] != ws[i - 1].shape[0]:
                raise ArtifactError(f"layer {i} does not fit layer {i - 1}")
            if not (np.isfinite(ws[i]).all() and np.isfinite(bs[i]).all()):
                raise ArtifactError(f"layer {i} holds non-finite weights")
        if hidden not in HIDDEN or output not in ("tanh", "linear"):
            raise ArtifactError(f"unknown activations: hidden {hidden!r}, output {output!r}")
        return cls(ws, bs, output, hidden)

    def to_bytes(self) -> bytes:
        """The weights as a safetensors file, byte for byte the same for the same weights.

        safetensors' own writer orders the metadata keys as a hash map iterates them (five
        different byte strings in 20 exports of one network), which would give the same
        weights a different sha256 and version id on every export; this writes the same
        layout (8-byte little-endian header length, JSON header padded with spaces to a
        multiple of 8, tensors back to back) with every key sorted."""
        tensors = dict(sorted(self.tensors().items()))
        header: dict[str, Any] = {"__metadata__": {"format": FORMAT, "hidden": self.hidden,
                                                   "output": self.output}}
        blobs, offset = [], 0
        for name, t in tensors.items():
            data = t.astype("<f4").tobytes()
            header[name] = {"dtype": "F32", "shape": list(t.shape),
                            "data_offsets": [offset, offset + len(data)]}
            blobs.append(data)
            offset += len(data)
        text = json.dumps(header, sort_keys=True, separators=(",", ":")).encode()
        text += b" " * (-len(text) % 8)
        return struct.pack("<Q", len(text)) + text + b"".join(blobs)


def sb3_network(model: Any, target: bool = False) -> tuple[Any, str]:
    """The torch ``Sequential`` that acts (TD3 actor or DQN Q-network; with ``target`` its
    Polyak-averaged target copy) and its output kind."""
    if getattr(model, "actor", None) is not None:
        return (model.actor_target if target else model.actor).mu, "tanh"
    if getattr(model, "q_net", None) is not None:
        return (model.q_net_target if target else model.q_net).q_net, "linear"
    raise ArtifactError(f"cannot export a {type(model).__name__}: no actor or Q-network")


def mlp_from_sb3(model: Any, target: bool = False) -> Mlp:
    """The deterministic actor of an SB3 TD3 model (or the Q-network of a DQN) as an Mlp."""
    import torch.nn as nn

    seq, output = sb3_network(model, target)
    ws, bs, acts = [], [], []
    for m in seq:
        if isinstance(m, nn.Linear):
            ws.append(m.weight.detach().cpu().numpy().astype(np.float32).copy())
            bs.append(m.bias.detach().cpu().numpy().astype(np.float32).copy())
        elif isinstance(m, nn.ReLU | nn.Tanh):
            acts.append("relu" if isinstance(m, nn.ReLU) else "tanh")
        else:
            raise ArtifactError(f"cannot export a network with a {type(m).__name__} layer")
    # between the linear layers: one hidden activation; a TD3 actor ends in one more tanh
    hidden = acts[: len(ws) - 1]
    if len(set(hidden)) > 1:
        raise ArtifactError(f"cannot export mixed hidden activations {hidden}")
    return Mlp(tuple(ws), tuple(bs), output, hidden[0] if hidden else "relu")


class _HasApproach(Protocol):
    approach: str


EnvT = TypeVar("EnvT", bound=_HasApproach)


@dataclass(frozen=True)
class StoredPolicy(Generic[EnvT]):
    """A version's policy as stored: its manifest section, env config and network, read and
    checked by :func:`read_stored_policy`."""

    version: Version
    section: dict[str, Any]
    """The manifest's ``policy`` section."""
    env: EnvT
    net: Mlp
    weights_path: Path

    @property
    def weights_sha256(self) -> str:
        """The weights file's sha256, as the manifest lists it (the registry checked it)."""
        return str(self.version.manifest["files"][self.section["file"]])


def read_stored_policy(v: Version, fmt: str, parse_env: Callable[[dict[str, Any]], EnvT],
                       fits: Callable[[EnvT], tuple[int, int, str]],
                       env_what: str = "env config") -> StoredPolicy[EnvT]:
    """The weights of a verified version whose manifest's ``policy.format`` is ``fmt``.

    ``parse_env`` builds the env config from the manifest's ``config.env``; ``fits`` gives the
    network the approach needs, ``(inputs, outputs, output activation)``.  Raises
    :class:`ArtifactError` if the policy section is not ``fmt``, the weights are not listed in
    the manifest, the env config or the safetensors file cannot be read, or the network does
    not fit.
    """
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    m = v.manifest
    pol = m.get("policy")
    if not isinstance(pol, dict) or pol.get("format") != fmt:
        raise ArtifactError(f"{v.path}: manifest has no {fmt} policy section")
    fname = pol.get("file")
    if fname not in m.get("files", {}):
        raise ArtifactError(f"{v.path}: the weights file {fname!r} is not covered by the manifest's hashes")
    try:
        env = parse_env(m["config"]["env"])
    except (KeyError, TypeError) as exc:
        raise ArtifactError(f"{v.path}: manifest has no usable {env_what} ({exc})") from exc
    path = v.path / fname
    try:
        tensors = load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise ArtifactError(f"{path}: not a readable safetensors file ({exc})") from exc
    net = Mlp.from_tensors(tensors, str(pol.get("output")), str(pol.get("hidden_activation", "relu")))
    want_in, want_out, want_output = fits(env)
    if net.in_dim != want_in or net.out_dim != want_out or net.output != want_output:
        raise ArtifactError(f"{path}: a {net.in_dim}→{net.out_dim} {net.output} network does not fit "
                            f"the {env.approach} approach ({want_in}→{want_out} {want_output})")
    return StoredPolicy(v, pol, env, net, path)

"""Checkpoints of a training run: written atomically, read only when they are whole and ours.

A run is resumed from its last checkpoint, so a checkpoint must never be half written: it is
saved to a temporary file in the same folder, flushed to disk, and renamed over the old one
(`os.replace` is atomic on POSIX and Windows), so a crash leaves the previous checkpoint intact.

Reading is the other half. `torch.load(..., weights_only=True)` never runs code from the file,
but it happily returns a file whose tensor bytes were damaged, so each checkpoint carries a
SHA-256 digest of its content. A file is refused with a `DataError` naming it when it cannot be
read (truncated, garbage), its digest does not match, it is not an stlkit critic checkpoint, its
format version is another, or it was made for other features or another architecture.
"""

from __future__ import annotations

import hashlib
import os
import random
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from stlkit.errors import DataError
from stlkit.learning.critic import Critic
from stlkit.learning.graph import EDGE_FEATURES, EGO_FEATURES, NODE_FEATURES

FORMAT = 1  # bump whenever the content below changes meaning
KIND = "stlkit-critic"
KEYS = ("kind", "format", "features", "critic", "model", "optimizer", "step", "rng", "config", "digest")


def features() -> dict[str, list[str]]:
    """The feature layout a critic was trained on; a checkpoint for another layout is refused."""
    return {"node": list(NODE_FEATURES), "edge": list(EDGE_FEATURES), "ego": list(EGO_FEATURES)}


def rng_state(generator: np.random.Generator | None = None) -> dict[str, Any]:
    """The state of Python's, NumPy's and torch's random generators (and of `generator`, if given)."""
    name, keys, pos, has_gauss, gauss = np.random.get_state()
    return {"python": random.getstate(),
            "numpy": [name, torch.from_numpy(np.asarray(keys, dtype=np.int64)), pos, has_gauss, gauss],
            "torch": torch.get_rng_state(),
            "generator": generator.bit_generator.state if generator is not None else None}


def set_rng_state(state: dict[str, Any], generator: np.random.Generator | None = None) -> None:
    """Restore what `rng_state` captured, so a resumed run draws what the uninterrupted one would."""
    random.setstate(state["python"])
    name, keys, pos, has_gauss, gauss = state["numpy"]
    np.random.set_state((name, keys.numpy().astype(np.uint32), pos, has_gauss, gauss))
    torch.set_rng_state(state["torch"])
    if generator is not None and state["generator"] is not None:
        generator.bit_generator.state = state["generator"]


def _digest(obj: Any, h: Any = None) -> str:
    """SHA-256 of a nested structure of dicts, sequences, tensors and scalars, by content."""
    h = h if h is not None else hashlib.sha256()
    if isinstance(obj, dict):
        h.update(b"{")
        for k in sorted(obj, key=repr):
            h.update(repr(k).encode())
            _digest(obj[k], h)
        h.update(b"}")
    elif isinstance(obj, (list, tuple)):
        h.update(b"[")
        for v in obj:
            _digest(v, h)
        h.update(b"]")
    elif isinstance(obj, torch.Tensor):
        t = obj.detach().cpu().contiguous()
        h.update(f"{t.dtype}{tuple(t.shape)}".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    else:
        h.update(repr(obj).encode())
    return h.hexdigest()


def save_checkpoint(path: str | os.PathLike, critic: Critic, optimizer: torch.optim.Optimizer | None = None, *,
                    step: int = 0, config: dict[str, Any] | None = None,
                    rng: dict[str, Any] | None = None) -> Path:
    """Write the critic, the optimizer, the step counter, RNG states and the run configuration.

    `config` must hold plain values (numbers, strings, lists, dicts); `rng` defaults to the
    current `rng_state()`. Returns the path written.
    """
    path = Path(path)
    payload = {"kind": KIND, "format": FORMAT, "features": features(), "critic": dict(critic.config),
               "model": critic.state_dict(), "optimizer": optimizer.state_dict() if optimizer is not None else None,
               "step": int(step), "rng": rng if rng is not None else rng_state(), "config": dict(config or {})}
    payload["digest"] = _digest(payload)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(payload, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """The checkpoint's content, after checking that it is whole, ours, and of this format."""
    path = Path(path)

    def refuse(why: str) -> DataError:
        return DataError(why, file=str(path))

    if not path.is_file():
        raise refuse("no such checkpoint file")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises RuntimeError, EOFError, UnpicklingError, ... on damage
        raise refuse(f"not a readable checkpoint, the file is truncated or corrupt "
                     f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'no detail'})") from None
    if not isinstance(ck, dict) or ck.get("kind") != KIND:
        raise refuse(f"not an stlkit critic checkpoint (expected kind {KIND!r})")
    if ck.get("format") != FORMAT:
        raise refuse(f"checkpoint format version {ck.get('format')!r}, this stlkit reads version {FORMAT}")
    missing = [k for k in KEYS if k not in ck]
    if missing:
        raise refuse(f"checkpoint lacks {', '.join(missing)}")
    if ck["digest"] != _digest({k: v for k, v in ck.items() if k != "digest"}):
        raise refuse("checkpoint content does not match its digest: the file is corrupt")
    if ck["features"] != features():
        raise refuse(f"checkpoint was made for the features {ck['features']}, this stlkit uses {features()}")
    return ck


def restore(ck: dict[str, Any] | str | os.PathLike, critic: Critic,
            optimizer: torch.optim.Optimizer | None = None) -> dict[str, Any]:
    """Load a checkpoint (or its path) into a critic of the same architecture and its optimizer.

    Returns the checkpoint, whose "step", "rng" and "config" the caller resumes from.
    """
    if not isinstance(ck, dict):
        path, ck = str(ck), load_checkpoint(ck)
    else:
        path = None
    if ck["critic"] != critic.config:
        diff = {k: (ck["critic"].get(k), v) for k, v in critic.config.items() if ck["critic"].get(k) != v}
        raise DataError(f"checkpoint is for another critic architecture (checkpoint vs. this critic: {diff})",
                        file=path)
    try:
        critic.load_state_dict(ck["model"])
        if optimizer is not None:
            if ck["optimizer"] is None:
                raise ValueError("the checkpoint holds no optimizer state")
            optimizer.load_state_dict(ck["optimizer"])
    except (RuntimeError, ValueError, KeyError) as exc:
        raise DataError(f"checkpoint does not fit the critic: {str(exc).splitlines()[0]}", file=path) from None
    return ck


def load_critic(path: str | os.PathLike, device: torch.device | str = "cpu", ck: dict | None = None) -> Critic:
    """A critic rebuilt from a checkpoint (or from `ck`, that checkpoint already loaded), ready to
    evaluate: what a planner loads."""
    ck = load_checkpoint(path) if ck is None else ck
    try:
        critic = Critic(**ck["critic"])
    except TypeError as exc:
        raise DataError(f"checkpoint holds an unknown critic configuration ({exc})", file=str(path)) from None
    restore(ck, critic)
    return critic.to(device).eval()

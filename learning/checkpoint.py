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

FORMAT = 2  # bump whenever the content below changes meaning (2: the sign is seen 250 m ahead)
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
    problem = _content_problem(ck)
    if problem:
        raise refuse(f"checkpoint {problem}")
    return ck


#: Bounds of a critic a checkpoint may ask for: the shipped one is width 80, 3 layers, head
#: (256, 128, 64); these leave room for experiments and refuse a file that asks for gigabytes.
MAX_WIDTH, MAX_LAYERS, MAX_HEAD = 1024, 8, (8, 4096)


def _content_problem(ck: dict[str, Any]) -> str | None:
    """What is wrong with a checkpoint whose digest matches (a crafted or foreign file), or None.

    The digest proves only that the content is what its writer meant; these checks make sure that
    what it asks for is something this stlkit can build and resume, before anything is allocated.
    """
    step = ck["step"]
    if type(step) is not int or step < 0:
        return f"step {step!r} is not a whole number of steps >= 0"
    if not isinstance(ck["config"], dict):
        return f"run configuration is a {type(ck['config']).__name__}, expected a mapping"
    if ck["optimizer"] is not None and not isinstance(ck["optimizer"], dict):
        return f"optimizer state is a {type(ck['optimizer']).__name__}, expected a mapping"
    problem = _architecture_problem(ck["critic"])
    if problem:
        return problem
    with torch.device("meta"):  # shapes only: nothing is allocated
        expected = {k: tuple(v.shape) for k, v in Critic(**ck["critic"]).state_dict().items()}
    model = ck["model"]
    if not isinstance(model, dict) or not all(isinstance(v, torch.Tensor) for v in model.values()):
        return "weights are not a mapping of names to tensors"
    got = {k: tuple(v.shape) for k, v in model.items()}
    if got != expected:
        wrong = sorted(set(got) ^ set(expected)) or sorted(k for k in got if got[k] != expected[k])
        return f"weights do not fit its critic configuration (first difference: {wrong[0]})"
    try:
        _try_rng_state(ck["rng"])
    except (TypeError, ValueError, KeyError, IndexError, RuntimeError, AttributeError) as exc:
        return f"holds an unusable random state ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else '-'})"
    return None


def _architecture_problem(cfg: Any) -> str | None:
    """Why a critic configuration is not one this stlkit builds, or None."""
    if not isinstance(cfg, dict) or set(cfg) != set(Critic().config):
        return f"holds an unknown critic configuration (expected the keys {sorted(Critic().config)})"
    counts = {"node_dim": len(NODE_FEATURES), "edge_dim": len(EDGE_FEATURES), "ego_dim": len(EGO_FEATURES)}
    for key, n in counts.items():
        if cfg[key] != n or type(cfg[key]) is not int:
            return f"critic {key} is {cfg[key]!r}, the features have {n}"
    whole = lambda v, hi: type(v) is int and 1 <= v <= hi
    if not whole(cfg["width"], MAX_WIDTH) or not whole(cfg["layers"], MAX_LAYERS):
        return (f"critic width {cfg['width']!r} or layers {cfg['layers']!r} lie outside 1..{MAX_WIDTH} and "
                f"1..{MAX_LAYERS}")
    head = cfg["head"]
    if not isinstance(head, list) or len(head) > MAX_HEAD[0] or not all(whole(h, MAX_HEAD[1]) for h in head):
        return f"critic head {head!r} is not at most {MAX_HEAD[0]} layer sizes in 1..{MAX_HEAD[1]}"
    v = cfg["value_scale"]
    if type(v) is not float or not (np.isfinite(v) and v > 0):
        return f"critic value_scale {v!r} is not a positive number"
    return None


def _try_rng_state(state: Any) -> None:
    """Set the states on throw-away generators: raises where any of them is not a valid state."""
    if not isinstance(state, dict) or set(state) != {"python", "numpy", "torch", "generator"}:
        raise KeyError("expected the states python, numpy, torch and generator")
    random.Random().setstate(state["python"])
    name, keys, pos, has_gauss, gauss = state["numpy"]
    if not isinstance(keys, torch.Tensor) or keys.dtype != torch.int64:
        raise TypeError("numpy keys are not an int64 tensor")
    np.random.RandomState().set_state((name, keys.numpy().astype(np.uint32), pos, has_gauss, gauss))
    if not isinstance(state["torch"], torch.Tensor):
        raise TypeError("the torch state is not a tensor")
    torch.Generator().set_state(state["torch"])
    if state["generator"] is not None:
        np.random.default_rng().bit_generator.state = state["generator"]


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

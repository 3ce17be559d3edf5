"""One-file model artefact for the velocity network: safetensors tensors + verified JSON metadata.

File layout (a plain ``.safetensors`` file, no pickle):

* tensors (float64): ``W1`` (h, 3), ``b1`` (h,), ``W2`` (1, h), ``b2`` (1,), ``x_mean`` (3,),
  ``x_std`` (3,), ``y_mean`` (1,), ``y_std`` (1,) — see :class:`app.nn.velocity_net.NumpyMLP`;
* safetensors string metadata, two keys:

  - ``"driftguard"``: a JSON document with ``format`` (:data:`FORMAT`), ``architecture``
    (inputs with names and units, hidden units, activation, output), ``hyperparameters`` (when
    saved from a :class:`VelocityNet`), ``fit`` (iterations, stop reason, loss history),
    ``training`` (the caller's metadata: data hashes, CV scores, campaign …), ``versions``
    (torch, numpy, safetensors, driftguard), ``created_at`` (UTC ISO 8601) and
    ``tensors_sha256`` (:func:`tensors_sha256`);
  - ``"driftguard_sha256"``: SHA-256 (hex) of the exact UTF-8 bytes of that JSON document, so an
    edited document is detected too (integrity against corruption and casual edits, not an
    authenticity signature).

:func:`load_model` verifies all of it and raises :class:`ModelArtefactError` on any problem.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import safetensors
from safetensors import safe_open
from safetensors.numpy import save_file

import app

from .velocity_net import (
    INPUT_NAMES,
    INPUT_UNITS,
    N_FEATURES,
    OUTPUT_NAME,
    OUTPUT_UNIT,
    NumpyMLP,
    VelocityNet,
)


def _torch_version() -> str:
    """torch's version without importing torch (the artefact is written by training, which
    imported it already; reading the metadata costs nothing either way)."""
    import sys
    from importlib.metadata import PackageNotFoundError, version

    if "torch" in sys.modules:
        return str(sys.modules["torch"].__version__)
    try:
        return version("torch")
    except PackageNotFoundError:  # pragma: no cover - torch is a dependency
        return "unknown"


FORMAT = "driftguard-velocitynet/1"
"""Format string of the artefact's JSON document; anything else is rejected."""
METADATA_KEY = "driftguard"
DIGEST_KEY = "driftguard_sha256"
TENSOR_NAMES: tuple[str, ...] = ("W1", "b1", "W2", "b2", "x_mean", "x_std", "y_mean", "y_std")
"""Tensors in the file, in hashing order."""


class ModelArtefactError(ValueError):
    """A model artefact is missing, unreadable, of the wrong format, or fails verification."""


def _expected_shapes(hidden_units: int) -> dict[str, tuple[int, ...]]:
    h = hidden_units
    return {
        "W1": (h, N_FEATURES),
        "b1": (h,),
        "W2": (1, h),
        "b2": (1,),
        "x_mean": (N_FEATURES,),
        "x_std": (N_FEATURES,),
        "y_mean": (1,),
        "y_std": (1,),
    }


def tensors_sha256(tensors: dict[str, np.ndarray]) -> str:
    """SHA-256 (hex) over the model tensors in :data:`TENSOR_NAMES` order.

    Per tensor: name (ASCII), NUL, shape as text (e.g. ``"(10, 3)"``), NUL, then the values as
    little-endian float64 in C order.
    """
    h = hashlib.sha256()
    for name in TENSOR_NAMES:
        arr = np.ascontiguousarray(tensors[name], dtype="<f8")
        h.update(name.encode("ascii") + b"\0")
        h.update(str(tuple(arr.shape)).encode("ascii") + b"\0")
        h.update(arr.tobytes(order="C"))
    return h.hexdigest()


def data_sha256(X: Any, y: Any) -> str:
    """SHA-256 (hex) identifying a training set (X, y), for the artefact's training metadata.

    Hashes ``"X"``, X's shape, X as little-endian float64 C-order bytes, then the same for ``y``;
    the shapes are included so that a reshaped array never collides with the original.
    """
    h = hashlib.sha256()
    for label, value in (("X", X), ("y", y)):
        arr = np.ascontiguousarray(np.asarray(value, dtype=np.float64), dtype="<f8")
        h.update(label.encode("ascii") + b"\0")
        h.update(str(tuple(arr.shape)).encode("ascii") + b"\0")
        h.update(arr.tobytes(order="C"))
    return h.hexdigest()


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serialisable")


def _architecture(hidden_units: int) -> dict[str, Any]:
    return {
        "inputs": [
            {"name": name, "unit": unit}
            for name, unit in zip(INPUT_NAMES, INPUT_UNITS, strict=True)
        ],
        "hidden_units": int(hidden_units),
        "activation": "relu",
        "output": {"name": OUTPUT_NAME, "unit": OUTPUT_UNIT, "activation": "linear"},
        "standardisation": "inputs and output z-scored with the stored means/stds",
    }


def save_model(
    net: VelocityNet | NumpyMLP,
    path: str | os.PathLike[str],
    metadata: dict[str, Any] | None = None,
) -> Path:
    """Write the fitted ``net`` and ``metadata`` to one safetensors file at ``path``.

    ``metadata`` (training description: data hashes from :func:`data_sha256`, CV scores, the
    campaign …) must be JSON-serialisable (numpy scalars/arrays are converted; NaN/inf are not
    allowed). The file is written atomically (temporary file + rename). Returns the path.
    """
    if isinstance(net, VelocityNet):
        mlp = net.to_numpy()
        hyper: dict[str, Any] | None = net.get_params()
        fit: dict[str, Any] | None = {
            "n_iter": int(net.n_iter_),
            "stop_reason": str(net.stop_reason_),
            "history_iterations": [int(i) for i in net.history_iterations_],
            "loss_history_rad2_s2": [float(v) for v in net.loss_history_],
        }
    elif isinstance(net, NumpyMLP):
        mlp, hyper, fit = net, None, None
    else:
        raise TypeError(f"net must be a VelocityNet or NumpyMLP, got {type(net).__name__}")
    if metadata is None:
        metadata = {}
    if not isinstance(metadata, dict):
        raise TypeError(f"metadata must be a dict, got {type(metadata).__name__}")

    tensors = {name: np.ascontiguousarray(arr) for name, arr in mlp.params().items()}
    doc: dict[str, Any] = {
        "format": FORMAT,
        "architecture": _architecture(mlp.hidden_units),
        "hyperparameters": hyper,
        "fit": fit,
        "training": metadata,
        "versions": {
            "driftguard": app.__version__,
            "torch": _torch_version(),
            "numpy": np.__version__,
            "safetensors": safetensors.__version__,
        },
        "created_at": datetime.now(UTC).isoformat(),
        "tensors_sha256": tensors_sha256(tensors),
    }
    try:
        doc_json = json.dumps(doc, default=_json_default, allow_nan=False, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"metadata is not JSON-serialisable: {exc}") from exc
    st_meta = {
        METADATA_KEY: doc_json,
        DIGEST_KEY: hashlib.sha256(doc_json.encode("utf-8")).hexdigest(),
    }

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        save_file(tensors, tmp, metadata=st_meta)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _read_verified(path: str | os.PathLike[str]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Tensors and JSON document of an artefact, after every check; ModelArtefactError otherwise."""
    path = Path(path)

    def fail(what: str) -> ModelArtefactError:
        return ModelArtefactError(f"model artefact {str(path)!r}: {what}")

    if not path.is_file():
        raise fail("file not found")
    try:
        with safe_open(str(path), framework="numpy") as f:
            st_meta = f.metadata() or {}
            keys = set(f.keys())
            tensors = {name: f.get_tensor(name) for name in keys}
    except Exception as exc:  # safetensors raises its own error types for corrupt headers
        raise fail(f"not a readable safetensors file ({type(exc).__name__}: {exc})") from exc

    doc_json = st_meta.get(METADATA_KEY)
    if doc_json is None:
        raise fail(f"no {METADATA_KEY!r} metadata document (not a DriftGuard model)")
    digest = st_meta.get(DIGEST_KEY)
    if digest is None:
        raise fail(f"no {DIGEST_KEY!r} metadata digest")
    try:
        doc = json.loads(doc_json)
    except json.JSONDecodeError as exc:
        raise fail(f"metadata document is not valid JSON ({exc})") from exc
    if not isinstance(doc, dict):
        raise fail("metadata document is not a JSON object")
    fmt = doc.get("format")
    if fmt != FORMAT:
        raise fail(f"unsupported format {fmt!r} (expected {FORMAT!r})")
    if hashlib.sha256(doc_json.encode("utf-8")).hexdigest() != digest:
        raise fail("metadata SHA-256 mismatch: the metadata document was modified or corrupted")

    arch = doc.get("architecture")
    h = arch.get("hidden_units") if isinstance(arch, dict) else None
    if not isinstance(h, int) or isinstance(h, bool) or h < 1:
        raise fail(f"architecture.hidden_units is missing or invalid ({h!r})")
    expected = _expected_shapes(h)
    missing = [name for name in TENSOR_NAMES if name not in keys]
    if missing:
        raise fail(f"missing tensor(s) {missing}")
    extra = sorted(keys - set(TENSOR_NAMES))
    if extra:
        raise fail(f"unexpected tensor(s) {extra}")
    for name in TENSOR_NAMES:
        arr = tensors[name]
        if arr.dtype != np.float64:
            raise fail(f"tensor {name!r} has dtype {arr.dtype}, expected float64")
        if tuple(arr.shape) != expected[name]:
            raise fail(f"tensor {name!r} has shape {tuple(arr.shape)}, expected {expected[name]}")
        if not np.isfinite(arr).all():
            raise fail(f"tensor {name!r} contains non-finite values")
    if tensors_sha256(tensors) != doc.get("tensors_sha256"):
        raise fail("tensor SHA-256 mismatch: the weights were modified or corrupted")
    for name in ("x_std", "y_std"):
        if not (tensors[name] > 0).all():
            raise fail(f"tensor {name!r} must be strictly positive")
    return tensors, doc


def load_model(path: str | os.PathLike[str]) -> tuple[NumpyMLP, dict[str, Any]]:
    """Verified load: ``(NumpyMLP, metadata document)``; :class:`ModelArtefactError` on failure.

    Checks the format string, the metadata digest, every tensor's presence, dtype, shape and
    finiteness, and the tensor SHA-256. The returned dict is the whole JSON document; the
    caller's training metadata is under ``"training"``.
    """
    tensors, doc = _read_verified(path)
    return NumpyMLP(**{name: tensors[name] for name in TENSOR_NAMES}), doc


def load_velocity_net(path: str | os.PathLike[str]) -> VelocityNet:
    """Verified load as a fitted :class:`VelocityNet` (hyperparameters and loss history restored
    when the file was saved from a VelocityNet; ``val_loss_history_`` is not stored → None)."""
    tensors, doc = _read_verified(path)
    h = int(doc["architecture"]["hidden_units"])
    hyper = doc.get("hyperparameters") or {}
    valid = set(VelocityNet().get_params())
    net = VelocityNet(**{k: v for k, v in hyper.items() if k in valid})
    net.hidden_units = h
    fit = doc.get("fit") or {}
    net.x_mean_ = tensors["x_mean"].copy()
    net.x_std_ = tensors["x_std"].copy()
    net.y_mean_ = float(tensors["y_mean"][0])
    net.y_std_ = float(tensors["y_std"][0])
    net.W1_ = tensors["W1"].copy()
    net.b1_ = tensors["b1"].copy()
    net.W2_ = tensors["W2"].copy()
    net.b2_ = tensors["b2"].copy()
    net.history_iterations_ = [int(i) for i in fit.get("history_iterations", [])]
    net.loss_history_ = [float(v) for v in fit.get("loss_history_rad2_s2", [])]
    net.val_loss_history_ = None
    net.n_iter_ = int(fit.get("n_iter", 0))
    net.stop_reason_ = str(fit.get("stop_reason", "unknown"))
    net.n_features_in_ = N_FEATURES
    return net

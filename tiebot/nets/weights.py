"""Learned plug-ins load their weights from local disk only: nothing is downloaded at run time."""

from __future__ import annotations

from pathlib import Path


def local_weights(value: str | None, key: str, model: str, default: str, error: type[Exception] = ValueError) -> Path:
    """The checkpoint path set at params key ``key``, which must exist.

    Args:
        value: the path as set in params (``None`` when unset).
        key: the params key, e.g. ``"segment.weights"``, named in the error.
        model: what the checkpoint is, e.g. ``"SAM"``.
        default: the method to use instead, suggested in the error.
        error: exception class to raise.
    """
    method_key = key.rsplit(".", 1)[0] + ".method"
    if not value:
        raise error(f"{key} is not set: {model} needs the path of a local checkpoint (or use {method_key}: {default})")
    path = Path(value)
    if not path.is_file():
        raise error(
            f"{key}: {model} checkpoint {path} not found (no weights are downloaded at run time; "
            f"put the file there, or use {method_key}: {default})"
        )
    return path

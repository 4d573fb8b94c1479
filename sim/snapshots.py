"""Snapshots checked whole before anything is written: a scene signature and every array's shape, kind and
finiteness, against the simulation's own snapshot as the template (:func:`check_snapshot`).

A failed check raises ValueError naming the array and what is wrong, and the simulation is left as it was: the
restore methods write only after the check passed.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["SIGNATURE_KEY", "check_snapshot", "scene_signature"]

#: The snapshot key of the scene signature
SIGNATURE_KEY = "scene_signature"


def scene_signature(*parts: Any) -> str:
    """A hex digest of a scene's description: arrays by dtype, shape and bytes, anything else by its repr (frozen
    config dataclasses have a deterministic one). Two simulations built from the same scene, config and world
    count have the same signature; a snapshot of one restores into the other."""
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, np.ndarray):
            h.update(f"{p.dtype.str}{p.shape}".encode())
            h.update(np.ascontiguousarray(p).tobytes())
        else:
            h.update(repr(p).encode())
        h.update(b"|")
    return h.hexdigest()


def check_snapshot(snap: Mapping, template: Mapping[str, Any], signature: str, what: str = "snapshot") -> dict:
    """The arrays of ``snap`` checked against ``template`` (the restoring simulation's own snapshot): the same
    scene signature, every template key present with the template's shape and kind (float, integer, bool),
    floats finite. Returns them as arrays of the template's dtypes; raises ValueError on the first problem."""
    if not isinstance(snap, Mapping) and not hasattr(snap, "files"):
        raise ValueError(f"{what} must be a dict of arrays (Simulation.snapshot) or its np.load, got "
                         f"{type(snap).__name__}")
    keys = set(snap.files if hasattr(snap, "files") else snap.keys())
    if SIGNATURE_KEY not in keys:
        raise ValueError(f"{what} has no {SIGNATURE_KEY!r}: it was not taken by this version's snapshot()")
    if str(np.asarray(snap[SIGNATURE_KEY])) != signature:
        raise ValueError(f"{what} was taken from another scene (its geometry, media, config or world count differ: "
                         f"scene signatures {str(np.asarray(snap[SIGNATURE_KEY]))[:12]}... and {signature[:12]}...)")
    out = {}
    for key, ref in template.items():
        if key == SIGNATURE_KEY:
            continue
        if key not in keys:
            raise ValueError(f"{what} has no array {key!r}")
        ref = np.asarray(ref)
        a = np.asarray(snap[key])
        if a.shape != ref.shape:
            raise ValueError(f"{what} array {key!r} has shape {a.shape}, this simulation's is {ref.shape}")
        kind = {"f": "f", "i": "i", "u": "i", "b": "b"}
        if kind.get(a.dtype.kind) != kind.get(ref.dtype.kind):
            raise ValueError(f"{what} array {key!r} has dtype {a.dtype}, this simulation's is {ref.dtype}")
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise ValueError(f"{what} array {key!r} holds NaN or inf")
        out[key] = a.astype(ref.dtype, copy=False)
    return out

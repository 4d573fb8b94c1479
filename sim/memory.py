"""A limit on what one call may allocate, checked before it allocates: a mistyped size fails in a second with
the memory it would have needed, instead of filling the machine or being killed.

The limit is 4 GiB by default (for a scene built on a CUDA device: that device's memory);
``ICECARVE_MEMORY_LIMIT`` (GiB, a number) or :func:`set_memory_limit` sets it for every device.
"""

from __future__ import annotations

import os

__all__ = ["BYTES_PER_PARTICLE", "DEFAULT_LIMIT_GIB", "check_memory", "memory_limit", "set_memory_limit"]

DEFAULT_LIMIT_GIB = 4.0
#: What a built particle costs, with its neighbour lists and stored pair geometry [bytes]: an upper bound over the
#: presets (measured on the CPU: 1,360 at surface_flux, 801 at sph_air, 779 at paper)
BYTES_PER_PARTICLE = 1536
_limit: float | None = None


def memory_limit(device=None) -> float:
    """The limit [bytes]: set_memory_limit's, else ICECARVE_MEMORY_LIMIT's (GiB), else for a CUDA ``device`` its
    memory, else DEFAULT_LIMIT_GIB."""
    if _limit is not None:
        return _limit
    text = os.environ.get("ICECARVE_MEMORY_LIMIT", "")
    if not text and device is not None and str(device).startswith("cuda"):
        import warp as wp

        return float(wp.get_device(device).total_memory)
    try:
        gib = float(text) if text else DEFAULT_LIMIT_GIB
    except ValueError:
        raise ValueError(f"ICECARVE_MEMORY_LIMIT must be a number of GiB, got {text!r}") from None
    if not gib > 0:
        raise ValueError(f"ICECARVE_MEMORY_LIMIT must be > 0 GiB, got {text!r}")
    return gib * 2**30


def set_memory_limit(gib: float | None) -> None:
    """Set the limit to ``gib`` GiB (None: back to the environment variable or the default)."""
    global _limit
    if gib is not None and not (isinstance(gib, (int, float)) and gib > 0):
        raise ValueError(f"memory limit must be a number of GiB > 0 or None, got {gib!r}")
    _limit = None if gib is None else float(gib) * 2**30


def check_memory(need_bytes: float, what: str, device=None) -> None:
    """ValueError if ``what`` would need more than the limit (of ``device``), stating both."""
    limit = memory_limit(device)
    if need_bytes > limit:
        raise ValueError(f"{what} would need about {need_bytes / 2**30:.1f} GiB, more than the memory limit of "
                         f"{limit / 2**30:.1f} GiB (raise it with ICECARVE_MEMORY_LIMIT=<GiB> or "
                         f"sim.set_memory_limit)")

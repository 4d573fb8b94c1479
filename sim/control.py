"""The emitters' control (Sec 7) as the user sets it: host buffer, checks, and the one upload per step.

World w owns emitters [w ne, (w + 1) ne) of the device :class:`~sim.types.Control`. The control lives in one
float32 buffer, [positions | directions | powers], on the host and on the device, so that a step uploads it in
one copy, not three (each a small pageable copy on CUDA). The host arrays are views of the host buffer and are
only ever written in place; Control's arrays are views of the device buffer (``Control.packed``, which keeps
their memory alive; CUDA graphs capture their fixed addresses).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from .types import Control


class EmitterControl:
    """Every world's emitter positions [m], unit directions and powers in [0, 1], and their device copy."""

    def __init__(self, emitters, n_worlds: int, tank_lo, tank_hi, device: str):
        ne, W = len(emitters), n_worlds
        self.n_emitters, self.n_worlds = ne, W
        self.tank_lo, self.tank_hi = tank_lo, tank_hi
        one = lambda attr: np.array([getattr(e, attr) for e in emitters], dtype=np.float32)  # noqa: E731
        k = max(W * ne, 1)
        self.host = np.zeros(7 * k, dtype=np.float32)
        #: (n_worlds, n_emitters, 3) positions [m], views of ``host``
        self.position = self.host[:3 * W * ne].reshape(W, ne, 3)
        #: (n_worlds, n_emitters, 3) unit directions
        self.direction = self.host[3 * k:3 * k + 3 * W * ne].reshape(W, ne, 3)
        #: (n_worlds, n_emitters) power levels in [0, 1]
        self.power = self.host[6 * k:6 * k + W * ne].reshape(W, ne)
        self.position[:] = one("position").reshape(1, -1, 3)
        self.direction[:] = one("direction").reshape(1, -1, 3)
        self.power[:] = one("power").reshape(1, -1)
        for i in range(ne):
            self.check_position(i, self.position[0, i])
        # On the CPU the device buffer is the host buffer (no upload at all); elsewhere the host buffer as a Warp
        # array without a copy, so that an upload is one wp.copy and no temporary array.
        self._host_view = wp.array(self.host, dtype=wp.float32, device="cpu", copy=False)
        self._aliased = wp.get_device(device).is_cpu
        packed = self._host_view if self._aliased else wp.zeros(7 * k, dtype=wp.float32, device=device)
        ptr = packed.ptr
        #: the device Control the kernels read
        self.device = Control(emitter_position=wp.array(ptr=ptr, dtype=wp.vec3, shape=(k,), device=device),
                              emitter_direction=wp.array(ptr=ptr + 12 * k, dtype=wp.vec3, shape=(k,), device=device),
                              emitter_power=wp.array(ptr=ptr + 24 * k, dtype=wp.float32, shape=(k,), device=device),
                              packed=packed)
        self.initial = (self.position.copy(), self.direction.copy(), self.power.copy())
        self.dirty = True

    def check_position(self, i: int, p) -> None:
        """A nozzle must be finite and inside the tank [m]."""
        lo, hi = self.tank_lo, self.tank_hi
        if not all(math.isfinite(float(c)) for c in p) or any(not (lo[k] <= p[k] <= hi[k]) for k in range(3)):
            raise ValueError(f"emitter {i} position {tuple(float(c) for c in p)} must be finite and inside the tank "
                             f"{lo}..{hi}")

    def set_one(self, index: int, world: int, position=None, direction=None, power=None) -> None:
        """One emitter of one world (``world`` already checked); each argument checked, None keeps the value."""
        if not (0 <= index < self.n_emitters):
            raise ValueError(f"emitter index must be in [0, {self.n_emitters}), got {index!r}")
        if position is not None:
            p = np.asarray(position, dtype=np.float64).reshape(3)
            self.check_position(index, p)
            self.position[world, index] = p
        if direction is not None:
            d = np.asarray(direction, dtype=np.float64).reshape(3)
            nd = float(np.linalg.norm(d))
            if not math.isfinite(nd) or nd < 1e-9:
                raise ValueError(f"emitter direction must be a finite non-zero vector, got {direction!r}")
            self.direction[world, index] = d / nd
        if power is not None:
            if not (isinstance(power, (int, float, np.floating)) and 0.0 <= float(power) <= 1.0):
                raise ValueError(f"emitter power must be in [0, 1], got {power!r}")
            self.power[world, index] = float(power)
        self.dirty = True

    def set_all(self, position=None, direction=None, power=None) -> None:
        """Every world's emitters at once, each argument of shape (n_worlds, n_emitters[, 3])."""
        shape = (self.n_worlds, self.n_emitters)
        if position is not None:
            p = np.asarray(position, dtype=np.float64)
            if p.shape != shape + (3,):
                raise ValueError(f"position must have shape {shape + (3,)}, got {p.shape}")
            lo, hi = np.array(self.tank_lo), np.array(self.tank_hi)
            bad = ~(np.isfinite(p).all(-1) & (p >= lo).all(-1) & (p <= hi).all(-1))
            if bad.any():
                w, e = map(int, np.argwhere(bad)[0])
                raise ValueError(f"emitter {e} of world {w} position {tuple(p[w, e])} must be finite and inside "
                                 f"the tank {self.tank_lo}..{self.tank_hi}")
            self.position[:] = p
        if direction is not None:
            d = np.asarray(direction, dtype=np.float64)
            if d.shape != shape + (3,):
                raise ValueError(f"direction must have shape {shape + (3,)}, got {d.shape}")
            nd = np.linalg.norm(d, axis=-1)
            if not (np.isfinite(nd) & (nd >= 1e-9)).all():
                raise ValueError("emitter directions must be finite non-zero vectors")
            self.direction[:] = d / nd[..., None]
        if power is not None:
            q = np.asarray(power, dtype=np.float64)
            if q.shape != shape:
                raise ValueError(f"power must have shape {shape}, got {q.shape}")
            if not (np.isfinite(q) & (q >= 0.0) & (q <= 1.0)).all():
                raise ValueError("emitter power must be in [0, 1]")
            self.power[:] = q
        self.dirty = True

    def reset(self, sel: np.ndarray) -> None:
        """The selected worlds' emitters as built."""
        for cur, init in zip((self.position, self.direction, self.power), self.initial, strict=True):
            cur[sel] = init[sel]
        self.dirty = True

    def upload(self) -> None:
        """Copy the host buffer to the device if anything changed since the last upload (one copy; none on the
        CPU, where they are one buffer)."""
        if self.dirty and self.n_emitters and not self._aliased:
            wp.copy(self.device.packed, self._host_view)
        self.dirty = False

    def snapshot(self) -> dict[str, np.ndarray]:
        """Host copies under the snapshot keys ``emit_pos``, ``emit_dir``, ``emit_pow``."""
        return dict(emit_pos=self.position.copy(), emit_dir=self.direction.copy(), emit_pow=self.power.copy())

    def restore(self, snap) -> None:
        """Put back what :meth:`snapshot` saved."""
        self.position[:], self.direction[:], self.power[:] = snap["emit_pos"], snap["emit_dir"], snap["emit_pow"]
        self.dirty = True


class EmitterAccess:
    """The emitter and world methods every simulation front end shares (:class:`sim.Simulation`, the column
    level's ``ColumnSimulation``): it needs ``self.emitters`` (an :class:`EmitterControl`) and ``self.n_worlds``."""

    emitters: EmitterControl
    n_worlds: int

    @property
    def n_emitters(self) -> int:
        """Emitters per world."""
        return self.emitters.n_emitters

    def _check_world(self, world) -> int:
        if isinstance(world, bool) or not isinstance(world, (int, np.integer)) or not 0 <= world < self.n_worlds:
            raise ValueError(f"world must be an integer in [0, {self.n_worlds}), got {world!r}")
        return int(world)

    def set_emitter(self, index: int, position=None, direction=None, power: float | None = None,
                    world: int = 0) -> None:
        """Change an emitter's pose or power between steps (uploaded once at the next step)."""
        if not (0 <= index < self.n_emitters):
            raise ValueError(f"emitter index must be in [0, {self.n_emitters}), got {index!r}")
        self.emitters.set_one(index, self._check_world(world), position, direction, power)

    def set_emitters(self, position=None, direction=None, power=None) -> None:
        """Set every world's emitters at once: position (n_worlds, n_emitters, 3) [m], direction (same shape,
        normalised here), power (n_worlds, n_emitters) in [0, 1]. Checked like :meth:`set_emitter`."""
        self.emitters.set_all(position, direction, power)

    def emitter_state(self, world: int = 0) -> dict[str, np.ndarray]:
        """Host copies of one world's emitter positions [m], directions and power levels."""
        w = self._check_world(world)
        e = self.emitters
        return dict(position=e.position[w].copy(), direction=e.direction[w].copy(), power=e.power[w].copy())

"""SPH smoothing kernels as small Warp functions. All take the support radius h [m] (W = 0 for r >= h).

Constants that depend only on h are cheap to recompute per call; they are written out here once with
their formula so every kernel agrees.
"""

from __future__ import annotations

import math
import os

import numpy as np
import warp as wp

PI = wp.constant(math.pi)

#: Warp module options of every simulator module that holds kernels (each sets them on itself at import).
#: * enable_backward False: nothing in IceCarve is differentiated (no wp.Tape; the passes branch on media and
#:   write in place), so Warp's adjoint kernels are not generated: it cut sim.fluid's compile from 8.6 to 5.0 s
#:   on a 2-core CPU, the same again for each CUDA architecture.
#: * default_grid_stride False: one thread per launch index (Warp's "lean launch") instead of a grid-stride loop.
#:   Our launches never exceed the grid's limits, and the loop's bookkeeping cost registers: in sm_90 cubins the
#:   density/heat pass went from 79 to 62 registers (3 to 4 resident 256-thread blocks per SM) and the forces pass
#:   from 83 to 80 (2 to 3 blocks), the two passes that gather over neighbours and wait on memory. The same
#:   arithmetic per thread, so results are bit for bit those of the grid-stride launch.
MODULE_OPTIONS = {"enable_backward": False, "default_grid_stride": False}


def cpu_threads() -> int:
    """Cores this process may use: Warp's CPU backend runs each launch on one thread, so host code that splits
    work into parallel launches takes one share per core."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


@wp.func
def cubic_w(r: float, h: float):
    """Cubic spline W(r, h) [1/m^3], support h [Monaghan 1992; SPlisHSPlasH `CubicKernel`].

    W = 8/(pi h^3) * {6(q^3 - q^2) + 1 for q <= 1/2; 2(1-q)^3 for q <= 1; 0 otherwise}, q = r/h.
    """
    q = r / h
    k = 8.0 / (PI * h * h * h)
    if q <= 0.5:
        return k * (6.0 * (q * q * q - q * q) + 1.0)
    if q <= 1.0:
        s = 1.0 - q
        return k * 2.0 * s * s * s
    return 0.0


@wp.func
def cubic_dw(r: float, h: float):
    """dW/dr of :func:`cubic_w` [1/m^4] (non-positive)."""
    q = r / h
    k = 8.0 / (PI * h * h * h)
    if q <= 0.5:
        return k * (18.0 * q * q - 12.0 * q) / h
    if q <= 1.0:
        s = 1.0 - q
        return -6.0 * k * s * s / h
    return 0.0


@wp.func
def cubic_grad(d: wp.vec3, h: float):
    """grad_i W(x_i - x_j, h) [1/m^4] for d = x_i - x_j; antisymmetric in d."""
    r = wp.length(d)
    if r < 1.0e-12 * h:
        return wp.vec3(0.0)
    return d * (cubic_dw(r, h) / r)


@wp.func
def viscosity_laplacian(r: float, h: float):
    """Laplacian of the viscosity kernel, 45/(pi h^6) (h - r) [1/m^5] [Mueller et al. 2003].

    Positive on its support, so Eq 1, 4 and 5 always smooth; its second moment makes the discrete
    Laplacian consistent: sum_j V_j (f_j - f_i) lap(r_ij) -> lap f.
    """
    if r >= h:
        return 0.0
    return 45.0 / (PI * h * h * h * h * h * h) * (h - r)


@wp.func
def cohesion_c(r: float, h: float):
    """Cohesion spline C(r) [1/m^3] of Akinci et al. 2013 (surface tension); attractive for r > h/2."""
    if r >= h or r <= 0.0:
        return 0.0
    k = 32.0 / (PI * h * h * h * h * h * h * h * h * h)
    a = (h - r) * (h - r) * (h - r) * r * r * r
    if 2.0 * r > h:
        return k * a
    return k * (2.0 * a - h * h * h * h * h * h / 64.0)


def cubic_w_np(r: np.ndarray, h: float) -> np.ndarray:
    """NumPy twin of :func:`cubic_w`, for host-side set-up and tests."""
    q = np.asarray(r, dtype=np.float64) / h
    k = 8.0 / (math.pi * h**3)
    return np.where(q <= 0.5, k * (6.0 * (q**3 - q**2) + 1.0), np.where(q <= 1.0, k * 2.0 * (1.0 - q) ** 3, 0.0))

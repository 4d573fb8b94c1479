"""IceCarve simulator: multiphase SPH ice / water / air with heat transfer, latent-heat melting and emitters.

After Domaradzki & Martyn, "Improved Particle-based Ice Melting Simulation with SPH Air Model". See
README.md for a worked example.

Warp prints its banner and a line per kernel module it loads on stdout; IceCarve keeps them off (Warp's log level
WARNING) unless the environment variable ``ICECARVE_VERBOSE`` is set to a non-empty value other than 0, or
:func:`set_verbose` turns them on.
"""

import logging as _logging
import os as _os

import warp as _wp


def set_verbose(on: bool = True) -> None:
    """Warp's informational output (its banner, module loads) on stdout on or off."""
    _wp.config.log_level = _logging.INFO if on else _logging.WARNING


set_verbose(_os.environ.get("ICECARVE_VERBOSE", "") not in ("", "0"))

from .builder import SceneBuilder  # noqa: E402  (after Warp's output level is set)
from .config import CFL_MAX, PRESETS, EmitterConfig, SimConfig  # noqa: E402
from .materials import DEFAULT_MATERIALS, Material, MaterialProps  # noqa: E402
from .memory import memory_limit, set_memory_limit  # noqa: E402
from .shapes import asset_path, voxelize_mesh  # noqa: E402
from .simulation import Simulation  # noqa: E402
from .stability import UnstableSimulationError  # noqa: E402
from .surface import export_mesh, particle_surface  # noqa: E402

__all__ = [
    "CFL_MAX", "DEFAULT_MATERIALS", "PRESETS", "EmitterConfig", "Material", "MaterialProps", "SceneBuilder",
    "SimConfig", "Simulation", "UnstableSimulationError", "asset_path", "export_mesh", "particle_surface",
    "memory_limit", "set_memory_limit", "set_verbose", "voxelize_mesh",
]

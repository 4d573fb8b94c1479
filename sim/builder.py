"""Scene description -> particles: boxes and meshes of media on one lattice, tank walls, emitters.

All boxes sample one simple-cubic lattice of spacing dx anchored at the tank's lower corner, so
boxes tile without gaps or overlaps; a later box never overwrites an earlier one (fill the air last).
A mesh body (:meth:`SceneBuilder.add_mesh`) is voxelised onto the same lattice sites, so it obeys the
same rule: it tiles with the boxes, and a site that an earlier box or mesh holds is left to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import SimConfig
from .materials import Material, MaterialProps, parse_material, resolve_materials
from .simulation import Simulation
from .types import TANK_WALL_BODY


@dataclass
class BoxSpec:
    medium: Material
    lo: tuple
    hi: tuple
    temperature: float
    fixed_temperature: bool
    velocity: tuple
    depth_map: tuple | None
    body: int
    #: lattice sites (n, 3) of a mesh body; None for a box, whose sites follow from lo, hi
    indices: np.ndarray | None = None
    #: ice only: False = a free rigid body (Sec 5.3, sim/rigid.py); True = held in place (the carving default)
    anchored: bool = True
    #: free ice only: initial angular velocity [rad/s] about its centre of mass
    angular_velocity: tuple = (0.0, 0.0, 0.0)


@dataclass
class EmitterSpec:
    position: tuple
    direction: tuple
    power: float
    world: int = 0


def box_layers(length: float, spacing: float) -> int:
    """Particle layers a box of ``length`` [m] holds along an axis at ``spacing`` [m]: round(L / dx), half up."""
    return int(math.floor(length / spacing + 0.5 + 1e-6))


def _vec3(name: str, v) -> tuple[float, float, float]:
    try:
        t = tuple(float(c) for c in v)
    except TypeError as exc:
        raise ValueError(f"{name} must be 3 numbers, got {v!r}") from exc
    if len(t) != 3 or not all(math.isfinite(c) for c in t):
        raise ValueError(f"{name} must be 3 finite numbers, got {v!r}")
    return t


class SceneBuilder:
    """Build a scene in a few lines::

        cfg = SimConfig.preset("paper", spacing=0.005)
        b = SceneBuilder(cfg, tank=((0, 0, 0), (0.12, 0.12, 0.10)))
        b.add_box("ice", (0.03, 0.03, 0.0), (0.09, 0.09, 0.04), temperature=-5.0)
        b.add_air(temperature=20.0)
        b.add_emitter(position=(0.06, 0.06, 0.08), direction=(0, 0, -1), power=1.0)
        sim = b.build(device="cpu")

    Args:
        config: the simulation switches and resolution.
        tank: ((x0, y0, z0), (x1, y1, z1)) [m], the simulation tank (walls, wall cooling, neighbour grid).
        materials: overrides of material properties, ``{medium: MaterialProps or {field: value}}``.
    """

    def __init__(self, config: SimConfig, tank, materials: dict | None = None):
        if not isinstance(config, SimConfig):
            raise ValueError(f"config must be a SimConfig, got {type(config).__name__}")
        self.config = config
        try:
            lo, hi = tank
        except (TypeError, ValueError) as exc:
            raise ValueError(f"tank must be ((x0, y0, z0), (x1, y1, z1)) in m, got {tank!r}") from exc
        self.tank_lo, self.tank_hi = _vec3("tank lower corner", lo), _vec3("tank upper corner", hi)
        dx = config.spacing
        self.cells = []
        for k in range(3):
            span = self.tank_hi[k] - self.tank_lo[k]
            if span < 2 * dx:
                raise ValueError(f"tank must be at least 2 spacings ({2 * dx} m) long on axis {'xyz'[k]}, got {span} m")
            n = int(math.floor(span / dx + 1e-6))
            if config.periodic[k] and abs(n * dx - span) > 1e-6 * span:
                raise ValueError(f"periodic axis {'xyz'[k]}: tank length {span} m must be a multiple of spacing {dx} m")
            self.cells.append(n)
        self.materials: dict[Material, MaterialProps] = resolve_materials(materials)
        self.boxes: list[BoxSpec] = []
        self.emitters: list[EmitterSpec] = []

    # Scene description -----------------------------------------------------------------------
    def add_box(self, medium, lo, hi, temperature: float, fixed_temperature: bool = False,
                velocity=(0.0, 0.0, 0.0), depth_map: tuple | None = None, anchored: bool = True,
                angular_velocity=(0.0, 0.0, 0.0)) -> int:
        """Add a box of one medium; returns its body id.

        Args:
            medium: ``Material`` or its name ("ice", "water", "air", "solid").
            lo, hi: opposite corners [m]; a box of size L holds round(L / dx) layers of lattice sites along each
                axis, those nearest its centre (the sites inside it when its faces lie on cell boundaries).
            temperature: initial temperature [C].
            fixed_temperature: solids only: hold the temperature (heating plate); the ledger counts the heat.
            velocity: solids: surface velocity of the (static) boundary [m/s]; fluids and free ice: initial
                velocity [m/s].
            depth_map: ice only: (nx, ny) cells of the carved-depth map of its top face; default one per column.
            anchored: ice only: False makes the box a free rigid body (Sec 5.3: it falls, floats, collides and
                splits where it melts through; needs ``fluid_dynamics``); True (default) holds it in place.
            angular_velocity: free ice only: initial spin about its centre of mass [rad/s].
        """
        mat = parse_material(medium)
        if self._has_air_fill():
            raise ValueError("add boxes before add_air(): the air fill already holds every free lattice site")
        lo, hi = _vec3("box lo", lo), _vec3("box hi", hi)
        for k in range(3):
            if not hi[k] > lo[k]:
                raise ValueError(f"box hi must exceed lo on every axis, got lo={lo}, hi={hi}")
            if lo[k] < self.tank_lo[k] - 1e-9 or hi[k] > self.tank_hi[k] + 1e-9:
                raise ValueError(f"box {lo}..{hi} leaves the tank {self.tank_lo}..{self.tank_hi}")
            if box_layers(hi[k] - lo[k], self.config.spacing) < 1:
                raise ValueError(f"box {lo}..{hi} is {hi[k] - lo[k]} m thick on axis {'xyz'[k]}, less than half the "
                                 f"spacing {self.config.spacing} m: it would hold no particle layer")
        t = self._check_body(mat, temperature, fixed_temperature, depth_map, "boxes", anchored)
        spin = _vec3("angular_velocity", angular_velocity)
        if anchored and any(spin):
            raise ValueError("angular_velocity is only valid for free ice (anchored=False)")
        self._check_not_covered(self._lattice_indices(lo, hi), f"box {lo}..{hi}")
        body = len(self.boxes)
        self.boxes.append(BoxSpec(mat, lo, hi, t, bool(fixed_temperature), _vec3("velocity", velocity),
                                  tuple(int(d) for d in depth_map) if depth_map else None, body,
                                  anchored=bool(anchored), angular_velocity=spin))
        return body

    def add_mesh(self, medium, mesh, lo=None, *, center=None, scale=1.0, temperature: float,
                 fixed_temperature: bool = False, velocity=(0.0, 0.0, 0.0), depth_map: tuple | None = None,
                 max_particles: int | None = None, anchored: bool = True) -> int:
        """Add a body of one medium shaped by a triangle mesh (e.g. an ice teapot); returns its body id.

        The mesh is scaled, placed by its bounding box (``lo``: lower corner, or ``center``: centre) and filled
        with the builder's lattice sites that lie inside it by the generalised winding number
        (:func:`sim.shapes.voxelize_mesh`), so meshes that are not watertight still work. Its particles sit on
        the same lattice as every box: they never overlap another body's, and, as for boxes, a site that an
        earlier box or mesh already holds stays with that body (add meshes before ``add_air``). Like an ice box,
        an ice mesh gets a carved-depth map over its bounding box's top face (``Simulation.depth_map``).

        Args:
            medium: ``Material`` or its name ("ice", "water", "air", "solid").
            mesh: file path (.obj, .stl, .ply, .off, .glb; needs trimesh), ``trimesh.Trimesh``, or a
                ``(vertices, faces)`` pair; the shipped teapot is ``sim.shapes.asset_path("teapot")``.
            lo: where the lower corner of the scaled mesh's bounding box goes [m].
            center: where the centre of that bounding box goes [m] (give ``lo`` or ``center``, not both).
            scale: mesh units -> m, a number or (sx, sy, sz) (0.001 for a mesh in millimetres).
            temperature, fixed_temperature, velocity, depth_map, anchored: as for :meth:`add_box`.
            max_particles: refuse a mesh that gives more particles (default
                :data:`sim.shapes.DEFAULT_MAX_PARTICLES`).

        Raises:
            FileNotFoundError: the mesh file does not exist.
            ValueError: an unreadable or empty mesh, non-finite vertices, a mesh that leaves the tank, or one
                too small (no particle) or too large (more than ``max_particles``) at this spacing.
        """
        from .shapes import DEFAULT_MAX_PARTICLES, _scale3, load_mesh, voxelize_mesh

        mat = parse_material(medium)
        t = self._check_body(mat, temperature, fixed_temperature, depth_map, "bodies", anchored)
        if (lo is None) == (center is None):
            raise ValueError("give exactly one of lo (lower corner of the mesh's bounding box) or center [m]")
        if self._has_air_fill():
            raise ValueError("add meshes before add_air(): the air fill already holds every free lattice site")
        v, f = load_mesh(mesh)
        v = v * _scale3(scale)
        bb_lo, bb_hi = v.min(axis=0), v.max(axis=0)
        if lo is not None:
            shift = np.asarray(_vec3("mesh lo", lo)) - bb_lo
        else:
            shift = np.asarray(_vec3("mesh center", center)) - 0.5 * (bb_lo + bb_hi)
        v, bb_lo, bb_hi = v + shift, bb_lo + shift, bb_hi + shift
        for k in range(3):
            if bb_lo[k] < self.tank_lo[k] - 1e-9 or bb_hi[k] > self.tank_hi[k] + 1e-9:
                raise ValueError(f"mesh bounding box {tuple(bb_lo.round(6))}..{tuple(bb_hi.round(6))} m leaves the "
                                 f"tank {self.tank_lo}..{self.tank_hi}; move it (lo / center) or shrink it (scale)")
        dx = self.config.spacing
        pts = voxelize_mesh((v, f), dx, origin=self.tank_lo,
                            max_particles=DEFAULT_MAX_PARTICLES if max_particles is None else max_particles)
        # The points are lattice sites by construction; rounding recovers their integer indices exactly.
        idx = np.rint((pts - np.asarray(self.tank_lo)) / dx - 0.5).astype(np.int64)
        inside = np.all((idx >= 0) & (idx < np.asarray(self.cells)), axis=1)  # sites past the tank's last cell
        idx = np.unique(idx[inside], axis=0)
        self._check_not_covered(idx, "mesh")
        body = len(self.boxes)
        self.boxes.append(BoxSpec(mat, tuple(float(c) for c in bb_lo), tuple(float(c) for c in bb_hi), t,
                                  bool(fixed_temperature), _vec3("velocity", velocity),
                                  tuple(int(d) for d in depth_map) if depth_map else None, body, indices=idx,
                                  anchored=bool(anchored)))
        return body

    def _check_body(self, mat: Material, temperature, fixed_temperature: bool, depth_map, kind: str,
                    anchored: bool = True) -> float:
        """Validate a body's medium, temperature, depth map and anchoring; returns the temperature [C]."""
        if not isinstance(anchored, (bool, np.bool_)):
            raise ValueError(f"anchored must be True or False, got {anchored!r}")
        if not anchored:
            if mat != Material.ICE:
                raise ValueError(f"anchored=False is only valid for ice {kind} (free rigid bodies); got {mat.name}")
            if not self.config.fluid_dynamics:
                raise ValueError("free ice (anchored=False) needs fluid_dynamics=True: a heat-only scene moves nothing")
        t = float(temperature)
        if not math.isfinite(t) or t <= -273.15:
            raise ValueError(f"temperature must be a finite number above -273.15 C, got {temperature!r}")
        if fixed_temperature and mat != Material.SOLID:
            raise ValueError("fixed_temperature is only valid for medium 'solid'")
        if mat == Material.AIR and self.config.air_model != "sph":
            raise ValueError(f"air particles need air_model='sph'; this config has air_model={self.config.air_model!r}")
        if mat == Material.ICE and t > 0.0:
            raise ValueError(f"ice temperature must be <= 0 C, got {t}")
        if mat == Material.WATER and t < 0.0:
            raise ValueError(f"water temperature must be >= 0 C, got {t}")
        if depth_map is not None:
            if mat != Material.ICE:
                raise ValueError(f"depth_map is only valid for ice {kind}")
            if len(depth_map) != 2 or min(int(d) for d in depth_map) < 1:
                raise ValueError(f"depth_map must be (nx, ny) with both >= 1, got {depth_map!r}")
        return t

    def add_air(self, temperature: float | None = None) -> int:
        """Fill every free lattice site of the tank with air (add it after the other boxes)."""
        t = self.config.ambient_temperature if temperature is None else temperature
        return self.add_box(Material.AIR, self.tank_lo, self.tank_hi, t)

    def add_emitter(self, position, direction=(0.0, 0.0, -1.0), power: float = 0.0) -> int:
        """Add a heat emitter (Sec 7); its pose and power can be changed between steps. Returns its index."""
        p = _vec3("emitter position", position)
        d = np.asarray(_vec3("emitter direction", direction))
        if np.linalg.norm(d) < 1e-9:
            raise ValueError("emitter direction must be a non-zero vector")
        power = float(power)
        if not (0.0 <= power <= 1.0):
            raise ValueError(f"emitter power must be in [0, 1], got {power!r}")
        self.emitters.append(EmitterSpec(p, tuple(d / np.linalg.norm(d)), power))
        return len(self.emitters) - 1

    def _check_size(self, device, n_worlds: int) -> None:
        """Refuse before allocating a scene beyond the memory limit (sim/memory.py): the particles of every body
        (overlaps counted twice) and the tank's walls, times the worlds, at BYTES_PER_PARTICLE each; the column
        level's cells at 64 bytes."""
        from .memory import BYTES_PER_PARTICLE, check_memory

        if not (isinstance(n_worlds, int) and not isinstance(n_worlds, bool) and n_worlds >= 1):
            raise ValueError(f"n_worlds must be an int >= 1, got {n_worlds!r}")
        dx = self.config.spacing
        n = 0.0
        for b in self.boxes:
            n += len(b.indices) if b.indices is not None else \
                float(np.prod([box_layers(h - lo, dx) for lo, h in zip(b.lo, b.hi, strict=True)]))
        if self.config.solver == "column":
            check_memory(64.0 * n * n_worlds, f"the column level's {n * n_worlds:.3g} cells", device)
            return
        nx, ny, nz = self.cells
        if self.config.fluid_dynamics:
            n += 3.0 * 2.0 * (nx * ny + ny * nz + nx * nz)  # wall layers
        check_memory(BYTES_PER_PARTICLE * n * n_worlds,
                     f"a scene of about {n * n_worlds:.3g} particles ({n_worlds} world(s) at {dx} m spacing)", device)

    # Particles -------------------------------------------------------------------------------
    def _has_air_fill(self) -> bool:
        """Whether add_air() ran: an air box spanning the tank."""
        return any(b.medium == Material.AIR and b.indices is None and (b.lo, b.hi) == (self.tank_lo, self.tank_hi)
                   for b in self.boxes)

    def _check_not_covered(self, idx: np.ndarray, what: str) -> None:
        """ValueError if every lattice site of a new body (``idx`` (n, 3)) is held by earlier ones: a body keeps
        the sites it was added with, so it would hold no particle."""
        nx, ny, _ = self.cells
        flat = (idx[:, 2] * ny + idx[:, 1]) * nx + idx[:, 0]
        free = flat
        for box in self.boxes:  # memory of the bodies' sites, not of the whole tank's lattice
            e = self._lattice_indices(box.lo, box.hi) if box.indices is None else box.indices
            free = free[~np.isin(free, (e[:, 2] * ny + e[:, 1]) * nx + e[:, 0])]
        if len(flat) and not len(free):
            raise ValueError(f"{what} lies wholly inside earlier bodies: every lattice site it would hold is taken "
                             f"(earlier bodies keep their sites; add the inner body first to set it into the outer)")

    def _lattice_indices(self, lo, hi) -> np.ndarray:
        """Lattice sites of a box: along each axis the round(L / dx) sites (round half up) nearest its centre.

        Sites sit at tank_lo + (i + 1/2) dx. Counting the sites inside [lo, hi] instead would give a box whose
        faces fall on sites one layer more than its size (a 15 mm box at 3 mm spacing would hold 6); centring
        the count gives every box of size L the same number of layers wherever it stands, and the sites inside
        it for boxes aligned with the cells. A tie (the box centre halfway between two choices) takes the lower
        sites. Sites beyond the tank are dropped."""
        dx = self.config.spacing
        rng = []
        for k in range(3):
            n = box_layers(hi[k] - lo[k], dx)
            centre = (0.5 * (lo[k] + hi[k]) - self.tank_lo[k]) / dx - 0.5  # in site indices
            a = math.ceil(centre - 0.5 * (n - 1) - 0.5 - 1e-6)
            b = a + n - 1
            a, b = max(a, 0), min(b, self.cells[k] - 1)
            rng.append(np.arange(a, b + 1))
        g = np.meshgrid(*rng, indexing="ij")
        return np.stack([c.ravel() for c in g], 1).astype(np.int64)

    def particles(self) -> dict[str, np.ndarray]:
        """Host arrays of all particles (boxes and meshes in order, then tank walls if the scene moves fluid)."""
        cfg, dx = self.config, self.config.spacing
        nx, ny, nz = self.cells
        occupied = np.zeros(nx * ny * nz, dtype=bool)
        parts = []
        for box in self.boxes:
            idx = self._lattice_indices(box.lo, box.hi) if box.indices is None else box.indices
            flat = (idx[:, 2] * ny + idx[:, 1]) * nx + idx[:, 0]
            keep = ~occupied[flat]
            idx, flat = idx[keep], flat[keep]
            occupied[flat] = True
            if len(idx) == 0:
                continue
            parts.append((box, idx))
        media_present = {box.medium for box, _ in parts}
        fluids = media_present & {Material.WATER, Material.AIR}
        if cfg.melt_water == "particles" and Material.ICE in media_present:
            fluids |= {Material.WATER}
        walls = None
        if cfg.fluid_dynamics and fluids:
            walls = self._wall_indices()
        x, medium, temp, body, fixed, vel, lattice = [], [], [], [], [], [], []
        lo = np.asarray(self.tank_lo)
        for box, idx in parts:
            n = len(idx)
            x.append(lo + (idx + 0.5) * dx)
            medium.append(np.full(n, int(box.medium)))
            temp.append(np.full(n, box.temperature))
            body.append(np.full(n, box.body))
            fixed.append(np.full(n, int(box.fixed_temperature)))
            vel.append(np.tile(box.velocity, (n, 1)))
            lattice.append(idx)
        if walls is not None and len(walls):
            n = len(walls)
            x.append(lo + (walls + 0.5) * dx)
            medium.append(np.full(n, int(Material.SOLID)))
            temp.append(np.full(n, cfg.ambient_temperature))
            body.append(np.full(n, TANK_WALL_BODY))
            fixed.append(np.zeros(n, dtype=int))
            vel.append(np.zeros((n, 3)))
            lattice.append(walls)
        if not x:
            raise ValueError("the scene has no particles: add at least one box inside the tank")
        return dict(x=np.concatenate(x), medium=np.concatenate(medium), temperature=np.concatenate(temp),
                    body=np.concatenate(body), fixed=np.concatenate(fixed), velocity=np.concatenate(vel),
                    lattice=np.concatenate(lattice).astype(np.int64))

    def _wall_indices(self) -> np.ndarray:
        """Two layers of boundary particles outside every non-periodic tank face (Akinci 2012)."""
        rng = []
        for k in range(3):
            n = self.cells[k]
            rng.append(np.arange(0, n) if self.config.periodic[k] else np.arange(-2, n + 2))
        g = np.meshgrid(*rng, indexing="ij")
        idx = np.stack([c.ravel() for c in g], 1)
        inside = np.ones(len(idx), dtype=bool)
        for k in range(3):
            inside &= (idx[:, k] >= 0) & (idx[:, k] < self.cells[k])
        return idx[~inside]

    def build(self, device: str | None = None, n_worlds: int = 1, use_graph: bool | None = None):
        """Allocate the Model, State and Control on a Warp device and return a ready :class:`Simulation`.

        Args:
            device: Warp device name ("cpu", "cuda:0"); default: Warp's default device.
            n_worlds: independent copies of the scene simulated in the same launches (batched envs); each
                has its own emitters, ledger, depth maps and error flags, and can be reset on its own.
            use_graph: replay the substep loop as CUDA graphs (default: on for CUDA devices).

        Raises:
            ValueError: if the configuration cannot be stable or the scene is invalid (names the parameter).
        """
        self._check_size(device, n_worlds)
        if self.config.solver == "column":
            from .column import ColumnSimulation

            first = self.boxes[0] if self.boxes else None
            layers = (0, 0, 0) if first is None else tuple(
                box_layers(hi - lo, self.config.spacing) for lo, hi in zip(first.lo, first.hi, strict=True))
            return ColumnSimulation(self, layers, device, n_worlds=n_worlds)
        return Simulation(self, device, n_worlds=n_worlds, use_graph=use_graph)

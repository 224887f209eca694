"""The structural stack of a launcher: one mass model for the mass properties and the beam.

A mission folder describes its structure in three places:

* ``stack.csv``: the load-carrying *spine* as contiguous segments from the nose to the
  tail (``name, group, x_fwd, x_aft, m_struct, m_fill, radius, thickness, E, source``;
  optional ``EI`` overrides the thin-tube ``pi r^3 t E``; optional ``G``, the wall's
  in-plane shear modulus, gives the shear stiffness ``kappa G 2 pi r t`` of a Timoshenko
  beam, rigid in shear without it; optional ``sigma_c``, the wall's compressive
  allowable, marks the segments the loads (:func:`~vegasim.structure.qalpha_envelope`) check).
  ``m_struct`` (shell, equipment, insulation: at the shell radius) and ``m_fill`` (propellant
  that does not burn in this flight, e.g. upper-stage grains: a solid cylinder) are spread
  uniformly over the segment.
* ``stack_items.csv``: lumped rigid items (``name, group, x_cg, x_attach, mass, I_cg,
  source``) attached to the spine at ``x_attach`` with their CG at ``x_cg`` and their
  own pitch inertia ``I_cg`` (payload, fairing, engines, ...). The row named ``nozzle``
  leaves its numbers blank: the moving nozzle comes from ``mission.toml [nozzle]``
  (mass ``m_n``, CG at ``x_pvp - l_n``, inertia ``I_o`` about its CG), locked to the pivot.
* ``mission.toml [structure]``: the burning grain (``grain_x_fwd, grain_x_aft,
  grain_outer_radius, grain_density``; its mass is the ``[mass]`` field named by ``[mission]
  propellant`` (e.g. ``mass.p80_propellant``) minus the
  propellant burnt, the integral of ``thrust.csv`` ``mdot``; it burns radially from
  the bore, so it stays uniform along its length), the beam's ``element_length``, the
  modal damping ``zeta_1 .. zeta_k`` of the ``k`` modes kept, and for the loads the
  ``ultimate_factor`` of safety and the burning motor's ``chamber_pressure``.

Every ``group`` is a key of ``mission.toml [mass]``: the segments and items of a group
must add up to its public mass (the check fails otherwise), so the mass properties and
the beam's mass matrix share the mission's public numbers by construction.

Stations are measured from the nose, aft positive (m). The mass properties
(:meth:`Stack.mass_properties`) are closed-form sums of the same line masses and items
that the beam (:func:`~vegasim.structure.beam_model`) assembles into its consistent mass matrix.
"""
from __future__ import annotations

import csv
import io
import math
import pathlib
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..mission import MissionError, mission_folder, read_mission_toml, read_table
from ..mission._load import _HEADER, _UNITS

__all__ = ["Segment", "Item", "Grain", "Stack", "load_stack", "derive_mass_properties_table",
           "mass_inputs", "STACK_COLUMNS", "ITEM_COLUMNS"]

#: required columns of stack.csv (text columns: name, group, source)
STACK_COLUMNS = ("name", "group", "x_fwd", "x_aft", "m_struct", "m_fill", "radius", "thickness", "E", "source")
#: optional columns of stack.csv
STACK_OPTIONAL = ("EI", "G", "sigma_c", "wall", "wall_mass", "wall_density", "core_depth", "core_density")
#: wall constructions of stack.csv ``wall`` (the loads' allowables: vegasim.structure.wall_allowables)
WALL_TYPES = ("monolithic", "sandwich")
#: shear coefficient of a thin-walled circular tube (Cowper 1966: 2(1+nu)/(4+3nu) = 0.53 at
#: nu = 0.3; the classical thin-tube value 0.5 is used)
SHEAR_COEFFICIENT = 0.5
#: required columns of stack_items.csv
ITEM_COLUMNS = ("name", "group", "x_cg", "x_attach", "mass", "I_cg", "source")
_TEXT = ("name", "group", "source", "wall")

@dataclass(frozen=True)
class Segment:
    """One spine segment (SI). ``EI`` is the bending stiffness, ``m_struct`` and ``m_fill``
    the distributed masses, ``G`` the wall's shear modulus and ``sigma_c`` its compressive
    allowable for the loads (NaN if not given).

    Read from ``stack.csv`` by :func:`load_stack`, which validates it.

    Parameters
    ----------
    name : str
        Segment name.
    group : str
        The ``mission.toml [mass]`` field its mass belongs to.
    x_fwd : float
        Forward station [m from the nose].
    x_aft : float
        Aft station [m from the nose].
    m_struct : float
        Structural mass [kg] (shell, equipment, insulation), at the shell radius, spread
        uniformly.
    m_fill : float
        Non-burning fill mass [kg] (e.g. an upper-stage grain), a solid cylinder, spread
        uniformly.
    radius : float
        Shell radius [m].
    thickness : float
        Smeared wall thickness [m].
    E : float
        Wall axial modulus [Pa].
    EI : float
        Bending stiffness [N m^2] (``pi r^3 t E`` unless ``stack.csv`` gives ``EI``).
    G : float, optional
        Wall in-plane shear modulus [Pa]; NaN (default) or 0: rigid in shear.
    sigma_c : float, optional
        Wall compressive allowable [Pa]; NaN (default): the segment is not checked by the loads.
    source : str, optional
        Where the numbers come from.
    wall : str, optional
        Wall construction, ``"monolithic"`` or ``"sandwich"`` (:data:`WALL_TYPES`), derived from
        ``wall_mass``; ``""`` (default): a monolithic wall of the given ``thickness``.
    wall_mass : float, optional
        Mass of the load-carrying shell [kg], part of ``m_struct`` (NaN: not given).
    wall_density : float, optional
        Density of the monolithic laminate or of the sandwich faces [kg/m^3].
    core_depth : float, optional
        Sandwich core depth [m].
    core_density : float, optional
        Sandwich core density [kg/m^3].
    face_thickness : float, optional
        Derived: one face of a sandwich [m] (NaN otherwise); ``thickness`` is then the two faces'
        ``2 t_f`` (the membrane, for ``EI``).
    """

    name: str
    group: str
    x_fwd: float
    x_aft: float
    m_struct: float
    m_fill: float
    radius: float
    thickness: float
    E: float
    EI: float
    G: float = math.nan
    sigma_c: float = math.nan
    source: str = ""
    wall: str = ""
    wall_mass: float = math.nan
    wall_density: float = math.nan
    core_depth: float = math.nan
    core_density: float = math.nan
    face_thickness: float = math.nan

    @property
    def length(self) -> float:
        """Segment length [m]."""
        return self.x_aft - self.x_fwd

    @property
    def kGA(self) -> float:
        """Shear stiffness [N] of the thin tube, ``kappa G 2 pi r t`` with the thin-tube shear
        coefficient :data:`SHEAR_COEFFICIENT`; ``inf`` (rigid in shear) without ``G``."""
        if not (self.G > 0 and self.thickness > 0):
            return math.inf
        return SHEAR_COEFFICIENT * self.G * 2 * math.pi * self.radius * self.thickness

    @property
    def mass(self) -> float:
        """Segment mass [kg], ``m_struct + m_fill``."""
        return self.m_struct + self.m_fill

    @property
    def rotary_inertia(self) -> float:
        """Section rotary inertia per unit length [kg m]: shell ``m' r^2/2``, fill ``m' r^2/4``."""
        return (self.m_struct * self.radius**2 / 2 + self.m_fill * self.radius**2 / 4) / self.length


@dataclass(frozen=True)
class Item:
    """A rigid lumped item: mass at ``x_cg``, own pitch inertia ``I_cg`` about its CG,
    attached to the spine at ``x_attach`` (SI).

    Parameters
    ----------
    name : str
        Item name (``nozzle``: the moving nozzle, filled from ``mission.toml [nozzle]``).
    group : str
        The ``mission.toml [mass]`` field its mass belongs to.
    x_cg : float
        CG station [m from the nose].
    x_attach : float
        Attachment station on the spine [m from the nose].
    mass : float
        Mass [kg].
    I_cg : float
        Pitch inertia about its own CG [kg m^2].
    source : str, optional
        Where the numbers come from.
    """

    name: str
    group: str
    x_cg: float
    x_attach: float
    mass: float
    I_cg: float
    source: str = ""


@dataclass(frozen=True)
class Grain:
    """The burning grain: a hollow cylinder between ``x_fwd`` and ``x_aft`` with outer
    radius ``outer_radius``, burning radially from the bore; ``mass0`` at ignition.

    Parameters
    ----------
    x_fwd : float
        Forward end [m from the nose].
    x_aft : float
        Aft end [m from the nose].
    outer_radius : float
        Outer radius [m].
    density : float
        Propellant density [kg/m^3].
    mass0 : float
        Mass at ignition [kg].
    """

    x_fwd: float
    x_aft: float
    outer_radius: float
    density: float
    mass0: float

    @property
    def length(self) -> float:
        """Grain length [m]."""
        return self.x_aft - self.x_fwd

    def inner_radius(self, mass) -> np.ndarray:
        """Bore radius at a grain mass.

        Parameters
        ----------
        mass : float or array_like
            Grain mass [kg].

        Returns
        -------
        numpy.ndarray
            Bore radius [m] (0 when the grain would overfill the cylinder).
        """
        ro2 = self.outer_radius**2
        return np.sqrt(np.maximum(ro2 - np.asarray(mass, float) / (self.density * math.pi * self.length), 0.0))

    def rotary_inertia(self, mass) -> np.ndarray:
        """Section rotary inertia per unit length [kg m]: ``m' (R_o^2 + R_i^2)/4``.

        Parameters
        ----------
        mass : float or array_like
            Grain mass [kg].

        Returns
        -------
        numpy.ndarray
            Rotary inertia per unit length [kg m], shape of ``mass``.
        """
        mass = np.asarray(mass, float)
        return mass / self.length * (self.outer_radius**2 + self.inner_radius(mass) ** 2) / 4


@dataclass(frozen=True, eq=False)
class Stack:
    """A validated stack description (see the module docstring). Stations in m from the nose.

    Built by :func:`load_stack`, which validates it; the constructor checks nothing.

    Parameters
    ----------
    folder : pathlib.Path
        The mission folder.
    segments : tuple of Segment
        The spine, contiguous, from the nose.
    items : tuple of Item
        The rigid lumped items (the moving nozzle among them).
    grain : Grain
        The burning grain.
    damping : tuple of float
        Modal damping ratios ``zeta_1 .. zeta_k`` [-] of the modes kept.
    element_length : float
        Largest beam element length [m].
    x_pvp : float
        Nozzle pivot station [m].
    x_ins : float
        INS station [m].
    burn_time : float
        Burn time [s].
    length : float
        Vehicle length [m] (``geometry.length``).
    burn_t : numpy.ndarray
        The thrust table's time grid [s].
    burn_mass : numpy.ndarray
        Propellant burnt at ``burn_t`` [kg] (trapezoidal integral of ``mdot``).
    burn_mdot : numpy.ndarray, optional
        Mass flow at ``burn_t`` [kg/s].
    values : dict, optional
        The mission's ``{section: {key: SI value}}`` (:func:`~vegasim.mission.read_mission_toml`).
    sources : dict, optional
        The mission's ``{"section.key": source}``.
    stack_columns : tuple of str, optional
        The columns of the stack file as written.
    stack_file : str, optional
        File name of the spine table (default ``stack.csv``).
    items_file : str, optional
        File name of the items table (default ``stack_items.csv``).
    thrust_file : str, optional
        File name of the thrust table (default ``thrust.csv``).
    propellant : str, optional
        The grain's ``[mass]`` field (``[mission] propellant``).
    """

    folder: pathlib.Path
    segments: tuple[Segment, ...]
    items: tuple[Item, ...]
    grain: Grain
    damping: tuple[float, ...]
    element_length: float
    x_pvp: float
    x_ins: float
    burn_time: float
    length: float
    burn_t: np.ndarray = field(repr=False)       # thrust.csv time grid [s]
    burn_mass: np.ndarray = field(repr=False)    # propellant burnt at burn_t [kg]
    burn_mdot: np.ndarray = field(repr=False, default=None)  # mass flow at burn_t [kg/s]
    values: dict = field(repr=False, default_factory=dict)
    sources: dict = field(repr=False, default_factory=dict)
    stack_columns: tuple[str, ...] = ()          # columns of the stack file as written
    stack_file: str = "stack.csv"
    items_file: str = "stack_items.csv"
    thrust_file: str = "thrust.csv"
    propellant: str = ""                         # the grain's [mass] field ([mission] propellant)

    @property
    def n_modes(self) -> int:
        """Number of bending modes kept (one damping value ``zeta_k`` each)."""
        return len(self.damping)

    @property
    def x_fwd(self) -> float:
        """Forward end of the spine [m]."""
        return self.segments[0].x_fwd

    @property
    def x_aft(self) -> float:
        """Aft end of the spine [m]."""
        return self.segments[-1].x_aft

    def time_grid(self, step: float = 1.0) -> np.ndarray:
        """``0, step, ..., burn_time`` (the burn time always included) [s].

        Parameters
        ----------
        step : float, optional
            Grid step [s] (default 1).

        Returns
        -------
        numpy.ndarray
            The time grid [s].
        """
        t = np.arange(0.0, self.burn_time + 1e-9, step)
        return t if abs(t[-1] - self.burn_time) < 1e-9 else np.append(t, self.burn_time)

    def grain_mass(self, t) -> np.ndarray:
        """Grain mass at a time: initial mass minus the integral of ``mdot``.

        Exact for the piecewise-linear mass flow of the thrust table.

        Parameters
        ----------
        t : float or array_like
            Time from ignition [s] (clamped to the thrust table).

        Returns
        -------
        numpy.ndarray
            Grain mass [kg] (never negative), shape of ``t``.
        """
        t = np.clip(np.asarray(t, float), self.burn_t[0], self.burn_t[-1])
        i = np.clip(np.searchsorted(self.burn_t, t, side="right") - 1, 0, len(self.burn_t) - 2)
        md_i = self.burn_mdot[i]
        md_t = np.interp(t, self.burn_t, self.burn_mdot)
        burnt = self.burn_mass[i] + 0.5 * (md_i + md_t) * (t - self.burn_t[i])
        return np.maximum(self.grain.mass0 - burnt, 0.0)

    def line_masses(self, t: float) -> list[tuple[float, float, float, float]]:
        """Uniform line masses at a time, for every segment and the grain.

        Parameters
        ----------
        t : float
            Time from ignition [s].

        Returns
        -------
        list of tuple of float
            ``(x_fwd [m], x_aft [m], mass [kg], section rotary inertia over the whole piece
            [kg m^2])``, the segments in order, then the grain.
        """
        out = [(s.x_fwd, s.x_aft, s.mass, s.rotary_inertia * s.length) for s in self.segments]
        mg = float(self.grain_mass(t))
        out.append((self.grain.x_fwd, self.grain.x_aft, mg, float(self.grain.rotary_inertia(mg)) * self.grain.length))
        return out

    def mass_properties(self, t) -> pd.DataFrame:
        """Mass, CG and pitch inertia at given times, closed form over the line masses and items.

        Parameters
        ----------
        t : float or array_like
            Times from ignition [s].

        Returns
        -------
        pandas.DataFrame
            Columns ``t`` [s], ``m`` [kg], ``x_cg`` [m from the nose], ``I_yy`` [kg m^2] (about
            the CG), one row per time.
        """
        rows = []
        for tk in np.atleast_1d(np.asarray(t, float)):
            m = s1 = s2 = 0.0
            for a, b, mass, jrot in self.line_masses(tk):
                m += mass
                s1 += mass * (a + b) / 2
                s2 += mass * (a * a + a * b + b * b) / 3 + jrot
            for it in self.items:
                m += it.mass
                s1 += it.mass * it.x_cg
                s2 += it.mass * it.x_cg**2 + it.I_cg
            x_cg = s1 / m
            rows.append((tk, m, x_cg, s2 - m * x_cg**2))
        df = pd.DataFrame(rows, columns=["t", "m", "x_cg", "I_yy"])
        return df

    def mass_table(self) -> pd.DataFrame:
        """The mass-properties table on the 1 s grid (``mass_properties.csv`` columns).

        Returns
        -------
        pandas.DataFrame
            :meth:`mass_properties` on :meth:`time_grid` (``t, m, x_cg, I_yy``, SI).
        """
        return self.mass_properties(self.time_grid())


# ------------------------------------------------------------------------------ reading
def _read_text_table(path: pathlib.Path, required, optional=(), blank_ok=lambda row: False):
    """Rows of a CSV with ``# col [unit]: source`` header lines and text columns
    (``name``, ``group``, ``source``); numeric cells converted to SI. Returns
    ``(rows as dicts, units)``; blank numeric cells are NaN only where ``blank_ok(row)``."""
    if not path.is_file():
        raise MissionError(f"{path}: not found")
    text = path.read_text()
    docs = []
    body = []
    for line in text.splitlines():
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            m = _HEADER.match(s)
            if m:
                docs.append(([n.strip() for n in m.group(1).split(",")], m.group(2)))
            continue
        body.append(line)
    rows = list(csv.reader(io.StringIO("\n".join(body)), skipinitialspace=True))
    if len(rows) < 2:
        raise MissionError(f"{path}: no data")
    header = [c.strip() for c in rows[0]]
    missing = [c for c in required if c not in header]
    if missing:
        raise MissionError(f"{path}: field '{missing[0]}': missing column (have {header})")
    unknown = [c for c in header if c not in required and c not in optional]
    if unknown:
        raise MissionError(f"{path}: field '{unknown[0]}': unknown column (expected {list(required)}, "
                           f"optional {list(optional)})")
    units = {}
    for col in header:
        doc = next((d for d in docs if col in d[0]), None)
        if doc is None:
            raise MissionError(f"{path}: field '{col}': no '# {col} [unit]: source' header line")
        unit = doc[1] if doc[1] is not None else "-"
        if unit not in _UNITS:
            raise MissionError(f"{path}: field '{col}': unknown unit '{unit}'")
        units[col] = unit
    out = []
    for k, cells in enumerate(rows[1:], start=1):
        if len(cells) != len(header):
            raise MissionError(f"{path}: data row {k}: {len(cells)} values for {len(header)} columns")
        raw = {c: v.strip() for c, v in zip(header, cells)}
        row = {}
        for c, v in raw.items():
            if c in _TEXT:
                row[c] = v
                continue
            if v == "" and (blank_ok(raw) or c in optional):
                row[c] = math.nan  # blank: not given (optional columns, the nozzle row)
                continue
            try:
                x = float(v) * _UNITS[units[c]]
            except ValueError:
                raise MissionError(f"{path}: field '{c}': non-numeric value '{v}' in data row {k} "
                                   f"({raw.get('name', '?')})") from None
            if not math.isfinite(x):
                raise MissionError(f"{path}: field '{c}': non-finite value in data row {k} ({raw.get('name', '?')})")
            row[c] = x
        out.append(row)
    return out, units


def _wall(path: pathlib.Path, tag: str, r: dict) -> dict:
    """The wall of a stack row from its construction and mass (sets ``r["thickness"]``).

    ``monolithic``: ``t = wall_mass/(wall_density 2 pi R L)``; ``sandwich``: two faces of
    ``t_f = (wall_mass/(2 pi R L) - core_depth core_density)/(2 wall_density)`` on the core, the
    membrane ``thickness = 2 t_f``. A row without ``wall`` keeps its ``thickness``.
    """
    kind = r.get("wall", "") or ""
    if not kind:
        for c in ("wall_mass", "wall_density", "core_depth", "core_density"):
            if not math.isnan(r.get(c, math.nan)):
                raise MissionError(f"{path}: field '{c}': given in {tag} without a wall type (field 'wall': "
                                   f"one of {', '.join(WALL_TYPES)})")
        return {}
    if kind not in WALL_TYPES:
        raise MissionError(f"{path}: field 'wall': unknown wall type '{kind}' in {tag} (expected one of "
                           f"{', '.join(WALL_TYPES)})")
    if not math.isnan(r.get("thickness", math.nan)):
        raise MissionError(f"{path}: field 'thickness': give it blank in {tag}: a '{kind}' wall's thickness is "
                           f"derived from wall_mass")
    wm, rho = r.get("wall_mass", math.nan), r.get("wall_density", math.nan)
    if not wm > 0 or wm > r["m_struct"] + 1e-9:
        raise MissionError(f"{path}: field 'wall_mass': {wm:g} kg in {tag} must be > 0 and at most m_struct "
                           f"{r['m_struct']:g} kg (the shell is part of the segment's structure)")
    if not rho > 0:
        raise MissionError(f"{path}: field 'wall_density': non-positive or blank density in {tag}")
    areal = wm / (2 * math.pi * r["radius"] * (r["x_aft"] - r["x_fwd"]))
    out = {"wall": kind, "wall_mass": wm, "wall_density": rho}
    if kind == "monolithic":
        r["thickness"] = areal / rho
        return out
    h, rc = r.get("core_depth", math.nan), r.get("core_density", math.nan)
    if not h > 0:
        raise MissionError(f"{path}: field 'core_depth': non-positive or blank core depth in {tag} (a sandwich)")
    if not rc >= 0:
        raise MissionError(f"{path}: field 'core_density': negative or blank core density in {tag} (a sandwich)")
    tf = (areal - h * rc) / (2 * rho)
    if not tf > 0:
        raise MissionError(f"{path}: field 'wall_mass': {wm:g} kg in {tag} does not cover the core "
                           f"({h * rc:.3g} kg/m^2): no mass left for the faces")
    r["thickness"] = 2 * tf
    return dict(out, core_depth=h, core_density=rc, face_thickness=tf)


def _burnt_mass(thrust) -> tuple[np.ndarray, np.ndarray]:
    t, md = thrust["t"], thrust["mdot"]
    burnt = np.concatenate([[0.0], np.cumsum(0.5 * (md[1:] + md[:-1]) * np.diff(t))])
    return t, burnt, md


def load_stack(name_or_path) -> Stack:
    """Load and validate a mission's stack description (``stack.csv``, ``stack_items.csv``,
    ``mission.toml [structure]``, ``thrust.csv``); works before the derived tables exist.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        A bundled mission name or a mission folder.

    Returns
    -------
    Stack
        The validated stack.

    Raises
    ------
    MissionError
        In one line naming the file and the field: gaps or overlaps between segments, a
        segment of zero length, non-positive stiffness or radius, a group whose parts do
        not add up to ``mission.toml [mass]``, a grain that does not fit, the pivot or
        the INS off the spine, ...
    """
    folder = mission_folder(name_or_path)
    toml = folder / "mission.toml"
    meta, values, sources = read_mission_toml(folder)
    if "structure" not in values:
        raise MissionError(f"{toml}: field 'structure': missing section (the grain, the element length and the "
                           f"modal damping zeta_1..zeta_k of the stack's beam model)")
    st = values["structure"]
    tables = meta.get("tables", {})
    stack_path = folder / tables.get("stack", "stack.csv")
    items_path = folder / tables.get("stack_items", "stack_items.csv")
    thrust_path = folder / tables.get("thrust", "thrust.csv")
    length = values["geometry"]["length"]
    x_pvp, x_ins = values["geometry"]["x_pvp"], values["ins"]["x_ins"]
    mass_keys = values["mass"]
    prop = str(meta["propellant"])  # the burning grain's [mass] field (validated by read_mission_toml)

    # --- segments
    rows, stack_units = _read_text_table(stack_path, STACK_COLUMNS, STACK_OPTIONAL + ("thickness",))
    segs = []
    for k, r in enumerate(rows, start=1):
        tag = f"data row {k} ({r['name'] or '?'})"
        if not r["name"]:
            raise MissionError(f"{stack_path}: field 'name': empty in data row {k}")
        if r["group"] not in mass_keys or r["group"] == prop:
            raise MissionError(f"{stack_path}: field 'group': '{r['group']}' in {tag} is not an inert mass of "
                               f"{toml.name} [mass] (expected one of {sorted(set(mass_keys) - {prop})})")
        if r["x_aft"] == r["x_fwd"]:
            raise MissionError(f"{stack_path}: field 'x_aft': zero length in {tag} (x_fwd = x_aft = {r['x_fwd']:g} m)")
        if r["x_aft"] < r["x_fwd"]:
            raise MissionError(f"{stack_path}: field 'x_aft': {tag} ends at {r['x_aft']:g} m, ahead of its start "
                               f"{r['x_fwd']:g} m (stations from the nose, aft positive)")
        if segs and abs(r["x_fwd"] - segs[-1].x_aft) > 1e-6:
            kind = "gap" if r["x_fwd"] > segs[-1].x_aft else "overlap"
            raise MissionError(f"{stack_path}: field 'x_fwd': {tag} starts at {r['x_fwd']:g} m but the previous "
                               f"segment ends at {segs[-1].x_aft:g} m ({kind}; segments must be contiguous)")
        for c in ("m_struct", "m_fill"):
            if r[c] < 0:
                raise MissionError(f"{stack_path}: field '{c}': negative mass {r[c]:g} kg in {tag}")
        if r["m_struct"] + r["m_fill"] <= 0:
            raise MissionError(f"{stack_path}: field 'm_struct': {tag} has no mass (the beam's mass matrix "
                               f"would be singular)")
        if not r["radius"] > 0:
            raise MissionError(f"{stack_path}: field 'radius': non-positive radius {r['radius']:g} m in {tag}")
        wall = _wall(stack_path, tag, r)
        EI = r.get("EI", math.nan)
        if "EI" in r and not math.isnan(EI) and EI != 0:
            if not EI > 0:
                raise MissionError(f"{stack_path}: field 'EI': non-positive stiffness {EI:g} N m^2 in {tag}")
        else:
            for c in ("thickness", "E"):
                if not r[c] > 0:
                    raise MissionError(f"{stack_path}: field '{c}': non-positive stiffness ({c} = {r[c]:g}) in "
                                       f"{tag}")
            EI = math.pi * r["radius"] ** 3 * r["thickness"] * r["E"]
        sc = r.get("sigma_c", math.nan)
        if not math.isnan(sc) and not sc > 0:
            raise MissionError(f"{stack_path}: field 'sigma_c': non-positive allowable {sc:g} in {tag} (blank: "
                               f"not checked)")
        G = r.get("G", math.nan)
        if not math.isnan(G) and G < 0:
            raise MissionError(f"{stack_path}: field 'G': negative shear modulus {G:g} in {tag} (0 or blank: "
                               f"rigid in shear)")
        segs.append(Segment(name=r["name"], group=r["group"], x_fwd=r["x_fwd"], x_aft=r["x_aft"],
                            m_struct=r["m_struct"], m_fill=r["m_fill"], radius=r["radius"],
                            thickness=r["thickness"], E=r["E"], EI=EI, G=G, sigma_c=sc, source=r["source"], **wall))
    if segs[0].x_fwd < 0 or segs[-1].x_aft > length + 1e-9:
        raise MissionError(f"{stack_path}: field 'x_aft': the spine {segs[0].x_fwd:g}-{segs[-1].x_aft:g} m lies "
                           f"outside the vehicle (0-{length:g} m, {toml.name} geometry.length)")
    x0, x1 = segs[0].x_fwd, segs[-1].x_aft

    # --- items
    irows, _ = _read_text_table(items_path, ITEM_COLUMNS, (), blank_ok=lambda raw: raw.get("name") == "nozzle")
    items = []
    noz = [r for r in irows if r["name"] == "nozzle"]
    if len(noz) != 1:
        raise MissionError(f"{items_path}: field 'name': need exactly one 'nozzle' row (the moving nozzle, its "
                           f"numbers filled from {toml.name} [nozzle]), found {len(noz)}")
    nz = values["nozzle"]
    for k, r in enumerate(irows, start=1):
        tag = f"data row {k} ({r['name'] or '?'})"
        if r["name"] == "nozzle":
            given = [c for c in ("x_cg", "x_attach", "mass", "I_cg") if not math.isnan(r[c])]
            if given:
                raise MissionError(f"{items_path}: field '{given[0]}': leave the nozzle row's numbers blank "
                                   f"(they come from {toml.name} [nozzle] and geometry.x_pvp)")
            r = dict(r, x_cg=x_pvp - nz["l_n"], x_attach=x_pvp, mass=nz["m_n"], I_cg=nz["I_o"])
        if r["group"] not in mass_keys or r["group"] == prop:
            raise MissionError(f"{items_path}: field 'group': '{r['group']}' in {tag} is not an inert mass of "
                               f"{toml.name} [mass] (expected one of {sorted(set(mass_keys) - {prop})})")
        if not r["mass"] > 0:
            raise MissionError(f"{items_path}: field 'mass': non-positive mass {r['mass']:g} kg in {tag}")
        if r["I_cg"] < 0:
            raise MissionError(f"{items_path}: field 'I_cg': negative inertia {r['I_cg']:g} kg m^2 in {tag}")
        if not x0 - 1e-9 <= r["x_attach"] <= x1 + 1e-9:
            raise MissionError(f"{items_path}: field 'x_attach': {tag} is attached at {r['x_attach']:g} m, off the "
                               f"spine {x0:g}-{x1:g} m of {stack_path.name}")
        items.append(Item(name=r["name"], group=r["group"], x_cg=r["x_cg"], x_attach=r["x_attach"],
                          mass=r["mass"], I_cg=r["I_cg"], source=r["source"]))

    # --- groups add up to the public masses
    for key, target in mass_keys.items():
        if key == prop:
            continue
        total = sum(s.mass for s in segs if s.group == key) + sum(i.mass for i in items if i.group == key)
        if abs(total - target) > 1e-3:
            raise MissionError(f"{stack_path.name}/{items_path.name}: field 'group': group '{key}' adds up to "
                               f"{total:.3f} kg, {toml.name} mass.{key} is {target:.3f} kg")

    # --- grain
    grain = Grain(x_fwd=st["grain_x_fwd"], x_aft=st["grain_x_aft"], outer_radius=st["grain_outer_radius"],
                  density=st["grain_density"], mass0=mass_keys[prop])
    if not grain.x_aft > grain.x_fwd:
        raise MissionError(f"{toml}: field 'structure.grain_x_aft': grain aft end {grain.x_aft:g} m not aft of its "
                           f"forward end {grain.x_fwd:g} m")
    if grain.x_fwd < x0 - 1e-9 or grain.x_aft > x1 + 1e-9:
        raise MissionError(f"{toml}: field 'structure.grain_x_fwd': grain {grain.x_fwd:g}-{grain.x_aft:g} m off the "
                           f"spine {x0:g}-{x1:g} m")
    cap = grain.density * math.pi * grain.outer_radius**2 * grain.length
    if grain.mass0 > cap:
        raise MissionError(f"{toml}: field 'structure.grain_outer_radius': the grain ({grain.mass0:.0f} kg) does not "
                           f"fit a full cylinder of {cap:.0f} kg at {grain.density:g} kg/m^3")
    for s in segs:
        if s.x_aft > grain.x_fwd and s.x_fwd < grain.x_aft and grain.outer_radius > s.radius:
            raise MissionError(f"{toml}: field 'structure.grain_outer_radius': {grain.outer_radius:g} m exceeds the "
                               f"radius {s.radius:g} m of segment '{s.name}' that holds it")
    for name, x, fieldname in (("pivot", x_pvp, "geometry.x_pvp"), ("INS", x_ins, "ins.x_ins")):
        if not x0 - 1e-9 <= x <= x1 + 1e-9:
            raise MissionError(f"{toml}: field '{fieldname}': the {name} at {x:g} m is off the spine "
                               f"{x0:g}-{x1:g} m of {stack_path.name}")

    # --- damping per mode
    zk = sorted((int(k.split("_")[1]), v) for k, v in st.items() if k.startswith("zeta_"))
    if not zk or [k for k, _ in zk] != list(range(1, len(zk) + 1)):
        raise MissionError(f"{toml}: field 'structure.zeta_1': give the damping of modes 1..k as zeta_1, zeta_2, ... "
                           f"(found {[f'zeta_{k}' for k, _ in zk]})")

    thrust = read_table(thrust_path, "thrust")
    bt, bm, bmd = _burnt_mass(thrust)
    burn_time = values["propulsion"]["burn_time"]
    if thrust["t"][-1] < burn_time - 1e-9:
        raise MissionError(f"{thrust_path}: field 't': must span 0 to the burn time {burn_time:g} s")
    return Stack(folder=folder, segments=tuple(segs), items=tuple(items), grain=grain,
                 damping=tuple(v for _, v in zk), element_length=st["element_length"], x_pvp=x_pvp,
                 x_ins=x_ins, burn_time=burn_time, length=length, burn_t=bt, burn_mass=bm, burn_mdot=bmd,
                 values=values, sources=sources, stack_columns=tuple(stack_units), stack_file=stack_path.name,
                 items_file=items_path.name, thrust_file=thrust_path.name, propellant=prop)


def mass_inputs(stack: Stack) -> tuple[str, ...]:
    """Inputs of the mass model, as recorded in ``derived.json``.

    Parameters
    ----------
    stack : Stack
        The stack description.

    Returns
    -------
    tuple of str
        Input specifications (:func:`vegasim.mission.record`): the mission fields, the stack
        columns and items it reads, and the thrust table (the burn).
    """
    return (
        "mission.toml[mass,mission.propellant,nozzle,geometry.x_pvp,propulsion.burn_time,structure.grain_x_fwd,"
        "structure.grain_x_aft,structure.grain_outer_radius,structure.grain_density]",
        f"{stack.stack_file}[name,group,x_fwd,x_aft,m_struct,m_fill,radius]",
        f"{stack.items_file}[name,group,x_cg,x_attach,mass,I_cg]",
        stack.thrust_file,
    )


#: how the bundled tables are regenerated (a user's mission passes its own ``by``)
DERIVE_BY = "vegasim.structure.derive_mass_properties_table(<mission folder>)"


def derive_mass_properties_table(name_or_path, write: bool = True, by: str | None = None) -> pd.DataFrame:
    """Derive ``mass_properties.csv`` (t, m, x_cg, I_yy on a 1 s grid) from the stack.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        Mission name or folder.
    write : bool, optional
        Write the table into the mission folder and register it in ``derived.json``
        (:func:`vegasim.mission.check_derived`: ``vega mission`` then refuses it once an input
        changes); default True.
    by : str, optional
        The command that regenerates it, recorded (default: this function).

    Returns
    -------
    pandas.DataFrame
        ``t`` [s], ``m`` [kg], ``x_cg`` [m from the nose], ``I_yy`` [kg m^2] on the 1 s grid.

    Raises
    ------
    MissionError
        If the stack description is invalid (:func:`load_stack`).
    """
    from ..mission import write_derived_csv

    stack = load_stack(name_or_path)
    df = stack.mass_table()
    if write:
        docs = {
            "t": ("s", "derived: 1 s grid over the burn time"),
            "m": ("kg", "derived: vegasim.stack mass model: stack.csv segments + stack_items.csv items (each group "
                  f"adds up to mission.toml [mass]) + the grain, mass.{stack.propellant} minus the integral of "
                  "thrust.csv mdot"),
            "x_cg": ("m", "derived: same mass model (stations of stack.csv and stack_items.csv, estimates)"),
            "I_yy": ("kg m^2", "derived: same mass model: segments as uniform line masses with section rotary inertia "
                     "(shell m r^2/2, fill m r^2/4), items with their own inertia, the grain a hollow cylinder "
                     "burning from the bore (mission.toml [structure]); equals the rigid-body inertia of the beam's "
                     "mass matrix (vegasim.bending)"),
        }
        write_derived_csv(stack.folder / "mass_properties.csv", df,
                          "Vehicle mass properties versus time (the burn of this flight). x_cg from the nose, aft positive.", docs,
                          stack.folder, mass_inputs(stack), by or DERIVE_BY, float_format="%.8g")
    return df

"""Mission data: loading, unit conversion and validation of a mission folder.

A mission folder holds ``mission.toml`` (scalar data, each value with its unit and
source) and CSV tables (thrust, mass properties, aerodynamic deck, bending modes,
Qalpha envelope) whose ``#`` header lines give each column's unit and source.
Everything is converted to SI on load and checked: a missing or misspelt field, a
non-physical value (negative mass, NaN, time not increasing) raises
:class:`MissionError` naming the file and the field.

Length: one module holds the whole contract of a mission folder: the schema (every field with
its physical range and the reason for it), the table checks and the cross-checks between
``mission.toml`` and the tables, each failure one line naming the file and the field, and the
numpydoc of the public API. If it grows, the seam is between the schema and table reading
(:func:`read_mission_toml`, :func:`read_table`) and the cross-checks of :func:`load_mission`.
"""
from __future__ import annotations

import fnmatch
import math
import pathlib
import re
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

__all__ = ["MissionError", "Mission", "Table", "load_mission", "read_mission_toml", "mission_folder",
           "read_table", "MISSIONS_DIR", "FLAGS", "UNUSED_FIELDS"]

#: Folder of the bundled missions (``missions/`` at the repository root).
MISSIONS_DIR = pathlib.Path(__file__).resolve().parent.parent / "missions"

#: The 11 uncertainty flags of Table 1, in the order used everywhere.
FLAGS = ("dTc", "rho", "disp_CN", "unc_CN", "disp_xcp", "unc_xcp",
         "omega_q", "psi_pvp", "dpsi_pvp", "psi_ins", "dpsi_ins")


class MissionError(ValueError):
    """Invalid mission data; the message names the file and the field."""


# unit string -> factor to SI
_UNITS = {
    "-": 1.0, "m": 1.0, "km": 1e3, "kg": 1.0, "t": 1e3, "s": 1.0, "ms": 1e-3, "N": 1.0, "kN": 1e3,
    "MN": 1e6, "N s": 1.0, "kg m^2": 1.0, "rad": 1.0, "deg": math.pi / 180, "rad/s": 1.0,
    "deg/s": math.pi / 180, "Hz": 1.0, "m/s": 1.0, "m/s^2": 1.0, "dB": 1.0, "Pa": 1.0, "kPa": 1e3,
    "kg/s": 1.0, "1/rad": 1.0, "1/rad/m": 1.0, "kPa deg": 1e3 * math.pi / 180, "Pa rad": 1.0,
    "kg^-0.5": 1.0, "kg^-0.5/m": 1.0,
    "kg/m^3": 1.0, "MPa": 1e6, "GPa": 1e9, "bar": 1e5, "N m^2": 1.0, "N/m": 1.0, "N m": 1.0,
}

# unit string -> its physical dimension: a unit of another dimension than its field's (tau in kg)
# is refused by name, not converted with the factor 1 it happens to share
_DIMENSION = {
    "-": "dimensionless", "m": "length", "km": "length", "kg": "mass", "t": "mass", "s": "time", "ms": "time",
    "N": "force", "kN": "force", "MN": "force", "N s": "impulse", "kg m^2": "inertia", "rad": "angle",
    "deg": "angle", "rad/s": "angular rate", "deg/s": "angular rate", "Hz": "frequency", "m/s": "speed",
    "m/s^2": "acceleration", "dB": "gain in dB", "Pa": "pressure", "kPa": "pressure", "bar": "pressure",
    "MPa": "pressure", "GPa": "pressure", "kg/s": "mass flow", "1/rad": "per angle", "kPa deg": "Qalpha",
    "Pa rad": "Qalpha", "kg^-0.5": "modal amplitude", "kg^-0.5/m": "modal slope", "kg/m^3": "density",
    "N m^2": "bending stiffness", "N/m": "force per length", "N m": "moment",
}
# section -> key (or "*" for every key) -> the dimension its unit must have; a field not listed here is
# not checked for its dimension (its range still is)
_FIELD_DIMENSION: dict[str, dict[str, str]] = {
    "geometry": {"*": "length"},
    "mass": {"*": "mass"},
    "propulsion": {"burn_time": "time", "total_impulse_vac": "impulse", "thrust_start_sl": "force",
                   "isp_vac": "time", "nozzle_exit_diameter": "length"},
    "nozzle": {"m_n": "mass", "l_n": "length", "I_o": "inertia"},
    "ins": {"x_ins": "length"},
    "tvc": {"omega_n": "angular rate", "zeta": "dimensionless", "max_deflection": "angle",
            "max_rate": "angular rate", "omega_n_dispersion": "dimensionless"},
    "delay": {"tau": "time", "sigma": "time"},
    "controller": {"rate": "frequency"},
    "trajectory": {"t_vertical": "time", "pitchover_duration": "time", "pitchover_angle": "angle",
                   "h_launch": "length", "earth_radius": "length", "g0": "acceleration"},
    "requirements": {"lf_gm_nominal": "gain in dB", "lf_gm_dispersed": "gain in dB", "hf_gm_nominal": "gain in dB",
                     "hf_gm_dispersed": "gain in dB", "gmf_nominal": "gain in dB", "gmf_dispersed": "gain in dB",
                     "dm_nominal": "time", "dm_dispersed": "time", "dmf_nominal": "time", "dmf_dispersed": "time",
                     "z_max": "length", "z_dot_max": "speed", "beta_max": "angle"},
    "uncertainty": {"*": "dimensionless"},
    "design": {"points": "time"},
    "baseline": {"w_target": "angular rate", "zeta_target": "dimensionless", "w_drift": "angular rate",
                 "zeta_drift": "dimensionless"},
    "structure": {"grain_x_fwd": "length", "grain_x_aft": "length", "grain_outer_radius": "length",
                  "grain_density": "density", "element_length": "length", "ultimate_factor": "dimensionless",
                  "chamber_pressure": "pressure", "zeta_*": "dimensionless"},
}


def _field_dimension(name: str) -> str | None:
    """The dimension the unit of ``section.key`` must have (None: not checked)."""
    section, _, key = name.partition(".")
    dims = _FIELD_DIMENSION.get(section, {})
    for pat, dim in dims.items():
        if fnmatch.fnmatchcase(key, pat):
            return dim
    return None


# section -> key -> (lower bound, upper bound) in SI after conversion; None = unbounded.
# A value must be > lower (exclusive) and <= upper. The ranges are the physical span of an
# Earth launch vehicle's first stage (wide, so that any real launcher fits; a unit slip such as
# rad for deg, or N for MN, falls outside): see the comment of each section.
_POS = (0.0, None)  # strictly positive (checked with > lower)
_DEG = math.pi / 180
_SCHEMA: dict[str, dict[str, tuple[float | None, float | None]]] = {
    # lengths of launchers from sounding rockets to Saturn V/Starship: 1-200 m, diameters <= 20 m
    "geometry": {"length": (1.0, 200.0), "diameter": (0.05, 20.0), "x_pvp": (0.0, 200.0)},
    # [mass]: the launcher's own items, any names (_PATTERNS), one of them the propellant burnt in
    # this flight (named by [mission] propellant)
    "mass": {},
    # burn times <= 1000 s; impulse <= 1e11 N s (Saturn V S-IC ~5.7e9); thrust <= 100 MN;
    # vacuum Isp of chemical propulsion 100-500 s; exit diameters <= 20 m
    "propulsion": {"burn_time": (0.0, 1000.0), "total_impulse_vac": (0.0, 1.0e11),
                   "thrust_start_sl": (0.0, 1.0e8), "isp_vac": (100.0, 500.0),
                   "nozzle_exit_diameter": (0.0, 20.0)},
    # moving nozzle <= 50 t, pivot-to-cg lever within 10 m, inertia about the pivot <= 1e6 kg m^2
    "nozzle": {"m_n": (0.0, 5.0e4), "l_n": (-10.0, 10.0), "I_o": (0.0, 1.0e6)},
    "ins": {"x_ins": (0.0, 200.0)},  # a station from the nose, inside the vehicle (cross-checked)
    # TVC actuators: bandwidth <= 1000 rad/s (160 Hz), damping <= 1.5 (second-order fits are
    # 0.3-1; an overdamped fit beyond 1.5 is a data error), deflection <= 15 deg (VEGA 5.7-6.5,
    # Shuttle SRB 8 deg), slew rate <= 100 deg/s
    "tvc": {"omega_n": (0.0, 1000.0), "zeta": (0.0, 1.5), "max_deflection": (0.0, 15 * _DEG),
            "max_rate": (0.0, 100 * _DEG),
            # the TVC flag's level: relative bandwidth dispersion of the actuator fit, 0-50 %
            "omega_n_dispersion": (-1e-12, 0.5)},
    # loop delay <= 0.5 s, its dispersion >= 0 (and < tau, cross-checked)
    "delay": {"tau": (0.0, 0.5), "sigma": (-1e-12, 0.5)},
    "controller": {"rate": (1.0, 1000.0)},  # flight computers: 1-1000 Hz
    # gravity turn: vertical rise <= 60 s, pitch-over <= 100 s and <= 45 deg; launch sites
    # between -500 m and 5 km; Earth's radius 6357-6378 km (polar-equatorial), g0 9.78-9.84
    "trajectory": {"t_vertical": (0.0, 60.0), "pitchover_duration": (0.0, 100.0),
                   "pitchover_angle": (0.0, 45 * _DEG), "h_launch": (-500.0, 5000.0),
                   "earth_radius": (6.35e6, 6.39e6), "g0": (9.75, 9.85)},
    # Table 2 bounds: gain margins as dB magnitudes within 40 dB (LF, minima > 0; HF and
    # flexible, maxima < 0), delay margins within 1 s; drift <= 100 km, drift rate <= 1 km/s,
    # deflection <= 15 deg
    "requirements": {"lf_gm_nominal": (0.0, 40.0), "lf_gm_dispersed": (0.0, 40.0),
                     "dm_nominal": (0.0, 1.0), "dm_dispersed": (0.0, 1.0),
                     "hf_gm_nominal": (-40.0, -1e-12), "hf_gm_dispersed": (-40.0, -1e-12),
                     "gmf_nominal": (-40.0, -1e-12), "gmf_dispersed": (-40.0, -1e-12),
                     "dmf_nominal": (0.0, 1.0), "dmf_dispersed": (0.0, 1.0),
                     "z_max": (0.0, 1.0e5), "z_dot_max": (0.0, 1.0e3), "beta_max": (0.0, 15 * _DEG)},
    "uncertainty": {k: (-1e-12, 1.0) for k in FLAGS},  # relative levels in [0, 1]
    "design": {"points": (-1e-12, 1000.0)},  # times within the burn (cross-checked)
    # baseline design targets: attitude bandwidth 0.1-20 rad/s, dampings 0.1-2, drift pair 1e-3-2 rad/s
    "baseline": {"w_target": (0.1, 20.0), "zeta_target": (0.1, 2.0), "w_drift": (1e-3, 2.0),
                 "zeta_drift": (0.1, 2.0)},
}
#: fields that the tools do not read (kept for the record; a mission's ``derive_tables.py`` may
#: use them to build the tables), as ``fnmatch`` patterns: ``geometry.*_length`` (stage lengths,
#: e.g. ``geometry.p80_length``; cross-checked against ``geometry.length``). The other
#: propulsion scalars are cross-checked against the tables (:func:`_cross_checks`).
UNUSED_FIELDS = ("geometry.*_length",)

# physical ranges of table columns (SI, lower exclusive, upper inclusive), checked after the
# table's own checks; stations (x_cg, x_cp) are cross-checked against geometry.length
_TABLE_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "thrust": {"thrust_vac": (-1e-12, 1.0e8), "mdot": (-1e-12, 1.0e5)},
    "mass_properties": {"m": (0.0, 2.5e7), "I_yy": (0.0, 1.0e11)},
    "aero": {"mach": (-1e-12, 50.0), "CA": (-1e-12, 5.0), "CN_alpha": (0.0, 50.0)},
    "qalpha_envelope": {"mach": (-1e-12, 50.0), "qalpha_max": (0.0, 1.0e6)},
}

# Optional sections: parsed when present (missions without them still load). In any section,
# keys matching its pattern in _PATTERNS (e.g. zeta_1, zeta_2, ...) are allowed in addition.
_OPTIONAL_SCHEMA: dict[str, dict[str, tuple[float | None, float | None]]] = {
    # the stack's beam model (vegasim.structure: the stack and the bending modes): P80 grain and mesh
    "structure": {"grain_x_fwd": _POS, "grain_x_aft": _POS, "grain_outer_radius": _POS,
                  "grain_density": _POS, "element_length": _POS, "ultimate_factor": (1.0 - 1e-12, None),
                  "chamber_pressure": (-1e-12, None)},
}
_PATTERNS: dict[str, tuple[re.Pattern, tuple[float | None, float | None]]] = {
    "structure": (re.compile(r"^zeta_[1-9][0-9]*$"), (0.0, 1.0)),  # modal damping ratio of mode k
    # mass items of the launcher (stages, interstages, payload, fairing, ...): up to 5000 t each
    # (Saturn V 2900 t in all)
    "mass": (re.compile(r"^[a-z][a-z0-9_]*$"), (0.0, 5.0e6)),
    # record-only stage lengths (UNUSED_FIELDS), within the vehicle length (cross-checked)
    "geometry": (re.compile(r"^[a-z][a-z0-9_]*_length$"), (0.0, 200.0)),
    # optional bending-filter architecture of the baseline (vegasim.controller.BASELINE_ARCHITECTURE):
    # mode numbers 1-based (integers, checked against the bending table by _cross_checks)
    "baseline": (re.compile(r"^(notch_mode|lp_mode|phase_modes)$"), (0.0, 100.0)),
}

# table name -> (required columns, first column strictly increasing, columns > 0)
_TABLES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "thrust": (("t", "thrust_vac", "mdot"), ()),
    "mass_properties": (("t", "m", "x_cg", "I_yy"), ("m", "I_yy")),
    "aero": (("mach", "CA", "CN_alpha", "x_cp"), ("CN_alpha",)),
    "bending": (("t",), ()),  # mode columns checked separately
    "qalpha_envelope": (("mach", "qalpha_max"), ("qalpha_max",)),
}
# optional columns of a table (checked like the others when present): the envelope's band
# (vegasim.structure.envelope_band)
_OPTIONAL_COLUMNS: dict[str, tuple[str, ...]] = {"qalpha_envelope": ("qalpha_low", "qalpha_high")}
# tables a mission folder may hold besides those of ``[mission] tables`` (read by the modules that
# use them, not by :func:`load_mission`): the outline and the normal-force distribution of
# :mod:`vegasim.mission._aero`
_AUX_TABLES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "outline": (("x", "radius"), ()),
    "aero_distribution": (("x_fwd", "x_aft", "dcn_fwd", "dcn_aft"), ()),
}
_MODE_COLS = ("omega", "zeta", "psi_pvp", "dpsi_pvp", "psi_ins", "dpsi_ins")


@dataclass(frozen=True)
class Table:
    """A validated CSV table: SI columns, their units as written and sources.

    ``table["m"]`` is the column ``m`` in SI units.

    Parameters
    ----------
    path : pathlib.Path
        The CSV file it was read from.
    columns : mapping of str to numpy.ndarray
        ``{name: values}``, converted to SI units.
    units : mapping of str to str
        ``{name: unit}`` as written in the file's ``# name [unit]: source`` line (``"-"`` when
        the line gives none).
    sources : mapping of str to str
        ``{name: source text}`` of each column.
    """

    path: pathlib.Path
    columns: Mapping[str, np.ndarray]
    units: Mapping[str, str]
    sources: Mapping[str, str]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def to_pandas(self):
        """The table as a DataFrame.

        Returns
        -------
        pandas.DataFrame
            One column per table column, in SI units.
        """
        import pandas as pd

        return pd.DataFrame({k: v for k, v in self.columns.items()})


@dataclass(frozen=True, eq=False)
class Mission:
    """A validated mission: scalars in SI (``mission.value("tvc", "omega_n")``) and tables.

    Built by :func:`load_mission`, which validates every field; the constructor checks nothing.

    Parameters
    ----------
    name : str
        Mission name (``[mission] name``, default the folder name).
    path : pathlib.Path
        The mission folder.
    values : mapping
        ``{section: {key: value}}`` in SI units and radians; a list in the file is a tuple.
    sources : mapping of str to str
        ``{"section.key": source text}`` for every scalar.
    tables : mapping of str to Table
        ``{name: Table}`` (thrust, mass_properties, aero, bending, qalpha_envelope; a table
        allowed absent by ``missing_ok`` is left out).
    n_modes : int
        Number of bending modes in the bending table.
    description : str, optional
        ``[mission] description``.
    propellant : str, optional
        The ``[mass]`` field of the propellant burnt in this flight (``[mission]
        propellant``); the other ``[mass]`` items are inert during the flight.
    _cache : dict, optional
        Private memo of quantities derived from the mission (left out of equality and repr);
        not for users.
    """

    name: str
    path: pathlib.Path
    values: Mapping[str, Mapping[str, Any]]
    sources: Mapping[str, str]
    tables: Mapping[str, Table]
    n_modes: int
    description: str = ""
    propellant: str = ""
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def value(self, section: str, key: str):
        """Scalar ``section.key`` in SI units.

        Parameters
        ----------
        section : str
            Section of ``mission.toml`` (e.g. ``"tvc"``).
        key : str
            Field of the section (e.g. ``"omega_n"``).

        Returns
        -------
        float or tuple of float
            The value in SI units and radians (a tuple for a list field such as
            ``design.points``).

        Raises
        ------
        KeyError
            If the section or the field is not in the mission.
        """
        return self.values[section][key]

    @property
    def design_points(self) -> np.ndarray:
        """Design times [s] (paper Sec. 2.4)."""
        return np.asarray(self.values["design"]["points"], dtype=float)

    @property
    def s_ref(self) -> float:
        """Aerodynamic reference area [m^2] (pi d^2/4)."""
        return math.pi * self.value("geometry", "diameter") ** 2 / 4

    @property
    def burn_time(self) -> float:
        """Burn time [s] (``propulsion.burn_time``)."""
        return float(self.value("propulsion", "burn_time"))

    def qalpha_max(self, mach) -> np.ndarray:
        """Qalpha envelope at a Mach number (linear interpolation, constant outside the table).

        Parameters
        ----------
        mach : float or array_like
            Mach number [-].

        Returns
        -------
        float or numpy.ndarray
            The largest allowed ``|Q alpha|`` [Pa rad], of the shape of ``mach``.

        Raises
        ------
        KeyError
            If the mission was loaded without its ``qalpha_envelope`` table.
        """
        tab = self.tables["qalpha_envelope"]
        return np.interp(mach, tab["mach"], tab["qalpha_max"])

    def summary(self) -> str:
        """A short human-readable summary (units at the user's edge are stated).

        Returns
        -------
        str
            Several lines: masses [t], burn time [s], thrust [MN], impulse [MN s], CG stations
            [m], bending modes, TVC (bandwidth [rad/s], maximum deflection [deg]), delay [ms],
            controller rate [Hz] and design points [s].
        """
        m = self.tables["mass_properties"]
        th = self.tables["thrust"]
        lines = [
            f"mission {self.name}: {self.description}",
            f"  folder          {self.path}",
            f"  liftoff mass    {m['m'][0] / 1e3:.1f} t, burnout mass {m['m'][-1] / 1e3:.1f} t",
            f"  burn time       {self.burn_time:.1f} s, max vacuum thrust {th['thrust_vac'].max() / 1e6:.2f} MN, "
            f"impulse {np.trapezoid(th['thrust_vac'], th['t']) / 1e6:.1f} MN s",
            f"  x_cg            {m['x_cg'][0]:.2f} -> {m['x_cg'][-1]:.2f} m from the nose",
            f"  bending modes   {self.n_modes}",
            f"  TVC             wn {self.value('tvc', 'omega_n'):.1f} rad/s, zeta {self.value('tvc', 'zeta'):.3f}, "
            f"max {math.degrees(self.value('tvc', 'max_deflection')):.2f} deg",
            f"  delay           {self.value('delay', 'tau') * 1e3:.0f} +- {self.value('delay', 'sigma') * 1e3:.0f} ms",
            f"  controller rate {self.value('controller', 'rate'):.0f} Hz",
            f"  design points   {', '.join(f'{t:g}' for t in self.design_points)} s",
        ]
        return "\n".join(lines)


def _err(path, fieldname: str, problem: str) -> MissionError:
    return MissionError(f"{path}: field '{fieldname}': {problem}")


def _convert(path, name: str, entry: Any, bounds) -> Any:
    if not isinstance(entry, dict):
        raise _err(path, name, "expected an inline table {value = ..., unit = ..., source = ...}")
    extra = set(entry) - {"value", "unit", "source"}
    if extra:
        raise _err(path, name, f"unknown key(s) {sorted(extra)} (allowed: value, unit, source)")
    for k in ("value", "unit", "source"):
        if k not in entry:
            raise _err(path, name, f"missing '{k}'")
    if not str(entry["source"]).strip():
        raise _err(path, name, "empty source: say where the number comes from, or 'estimate'")
    unit = entry["unit"]
    if unit not in _UNITS:
        raise _err(path, name, f"unknown unit '{unit}' (known: {', '.join(sorted(_UNITS))})")
    want = _field_dimension(name)
    if want is not None and _DIMENSION.get(unit) != want:
        units = ", ".join(u for u, d in _DIMENSION.items() if d == want)
        raise _err(path, name, f"unit '{unit}' is of dimension {_DIMENSION.get(unit, 'unknown')}, the field's "
                   f"is {want} (a unit of the wrong dimension, not a changed value: use one of {units})")
    raw = entry["value"]
    vals = raw if isinstance(raw, list) else [raw]
    out = []
    for v in vals:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise _err(path, name, f"value {v!r} is not a number")
        x = float(v) * _UNITS[unit]
        if not math.isfinite(x):
            raise _err(path, name, f"value {v!r} is not finite")
        lo, hi = bounds
        if lo is not None and not x > lo:
            raise _err(path, name, f"value {v!r} {unit} must be > {lo / _UNITS[unit]:g} (non-physical)")
        if hi is not None and x > hi:
            raise _err(path, name, f"value {v!r} {unit} must be <= {hi / _UNITS[unit]:g} {unit} "
                       "(outside the physical range of the field)")
        out.append(x)
    if isinstance(raw, list):
        if any(b <= a for a, b in zip(out, out[1:])):
            raise _err(path, name, "values must be strictly increasing")
        return tuple(out)
    return out[0]


def _read_text(path: pathlib.Path) -> str:
    """A mission file's text; unreadable or non-UTF-8 bytes are a one-line MissionError."""
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise MissionError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise MissionError(f"{path}: cannot read ({exc.strerror or type(exc).__name__})") from None


_HEADER = re.compile(r"^#\s*([^:\[]+?)\s*(?:\[([^\]]*)\])?\s*:\s*(.+)$")


def _read_table(path: pathlib.Path, name: str, n_modes: int | None = None) -> Table:
    required, positive = {**_TABLES, **_AUX_TABLES}[name]
    if not path.is_file():
        raise MissionError(f"{path}: table '{name}' not found")
    docs: list[tuple[list[str], str | None, str]] = []
    header = None
    rows: list[list[float]] = []
    for lineno, line in enumerate(_read_text(path).splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            m = _HEADER.match(s)
            if m and header is None:
                names = [n.strip() for n in m.group(1).split(",")]
                docs.append((names, m.group(2), m.group(3).strip()))
            continue
        cells = [c.strip() for c in s.split(",")]
        if header is None:
            header = cells
            continue
        if len(cells) != len(header):
            raise MissionError(f"{path}: line {lineno}: {len(cells)} values for {len(header)} columns")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise MissionError(f"{path}: line {lineno}: non-numeric value in {cells}") from None
    if header is None or not rows:
        raise MissionError(f"{path}: no data")
    if name == "bending":
        nums = [c.rsplit("_", 1)[1] for c in header if c.startswith("omega_")]
        if not all(n.isdigit() for n in nums):
            raise MissionError(f"{path}: field 'omega_1..omega_k': bending columns must be numbered from 1")
        modes = sorted({int(n) for n in nums})
        if not modes or modes != list(range(1, len(modes) + 1)):
            raise MissionError(f"{path}: field 'omega_1..omega_k': bending columns must be numbered from 1")
        required = required + tuple(f"{c}_{i}" for i in modes for c in _MODE_COLS)
        positive = tuple(f"omega_{i}" for i in modes) + tuple(f"zeta_{i}" for i in modes)
    missing = [c for c in required if c not in header]
    if missing:
        raise MissionError(f"{path}: field '{missing[0]}': missing column (have {header})")
    unknown = [c for c in header if c not in required and c not in _OPTIONAL_COLUMNS.get(name, ())]
    if unknown:
        raise MissionError(f"{path}: field '{unknown[0]}': unknown column (expected {list(required)})")
    data = np.array(rows, dtype=float)
    units, sources, columns = {}, {}, {}
    for j, col in enumerate(header):
        doc = next((d for d in docs if any(fnmatch.fnmatchcase(col, p) for p in d[0])), None)
        if doc is None:
            raise MissionError(f"{path}: field '{col}': no '# {col} [unit]: source' header line")
        unit = doc[1] if doc[1] is not None else "-"
        if unit not in _UNITS:
            raise MissionError(f"{path}: field '{col}': unknown unit '{unit}'")
        x = data[:, j] * _UNITS[unit]
        bad = ~np.isfinite(x)
        if bad.any():
            raise MissionError(f"{path}: field '{col}': non-finite value in data row {int(np.argmax(bad)) + 1}")
        if col in positive and np.any(x <= 0):
            raise MissionError(f"{path}: field '{col}': non-physical value {x[x <= 0][0]:g} (must be > 0)")
        units[col], sources[col], columns[col] = unit, doc[2], x
    first = header[0]
    if np.any(np.diff(columns[first]) <= 0):
        k = int(np.argmax(np.diff(columns[first]) <= 0)) + 2
        raise MissionError(f"{path}: field '{first}': not strictly increasing at data row {k}")
    return Table(path=path, columns=columns, units=units, sources=sources)


def read_table(path: str | pathlib.Path, name: str) -> Table:
    """Read and validate one mission table outside :func:`load_mission` (for the derivation scripts).

    Parameters
    ----------
    path : str or pathlib.Path
        The CSV file.
    name : str
        The table it holds: ``thrust``, ``mass_properties``, ``aero``, ``bending``,
        ``qalpha_envelope``, ``outline`` or ``aero_distribution`` (its required columns and checks).

    Returns
    -------
    Table
        The table in SI units. The cross-checks against ``mission.toml`` of
        :func:`load_mission` are not made.

    Raises
    ------
    ValueError
        If ``name`` is not a known table.
    MissionError
        If the file is missing or unreadable, a column is missing, unknown, without a
        ``# column [unit]: source`` line or non-physical, or the first column does not increase
        strictly (the message names the file and the field).
    """
    if name not in _TABLES and name not in _AUX_TABLES:
        raise ValueError(f"unknown table '{name}' (known: {', '.join([*_TABLES, *_AUX_TABLES])})")
    return _read_table(pathlib.Path(path), name)


def mission_folder(name_or_path: str | pathlib.Path) -> pathlib.Path:
    """The folder of a mission, given by its bundled name or its path.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        A bundled mission name (``"vv05-like"``, a folder of :data:`MISSIONS_DIR`) or a folder.

    Returns
    -------
    pathlib.Path
        The folder (an existing folder path is taken as given, otherwise the bundled one).

    Raises
    ------
    MissionError
        If the folder holds no ``mission.toml``; the message names the file looked for and the
        bundled missions.
    """
    p = pathlib.Path(name_or_path)
    folder = p if p.is_dir() else MISSIONS_DIR / str(name_or_path)
    toml = folder / "mission.toml"
    if not toml.is_file():
        bundled = sorted(d.name for d in MISSIONS_DIR.iterdir() if (d / "mission.toml").is_file()) \
            if MISSIONS_DIR.is_dir() else []
        raise MissionError(f"{toml}: mission not found (bundled: {', '.join(bundled) or 'none'})")
    return folder


def read_mission_toml(folder: str | pathlib.Path) -> tuple[dict, dict[str, dict[str, Any]], dict[str, str]]:
    """Parse and validate ``mission.toml`` alone (no tables).

    Used by :func:`load_mission` and by the scripts that derive the tables (which must run
    before the tables exist). Cross-checks that need the tables are not made here.

    Parameters
    ----------
    folder : str or pathlib.Path
        A bundled mission name or a mission folder (:func:`mission_folder`).

    Returns
    -------
    meta : dict
        The ``[mission]`` section as written.
    values : dict
        ``{section: {key: value}}`` in SI units and radians (optional sections such as
        ``[structure]`` only when present).
    sources : dict
        ``{"section.key": source}`` for every scalar.

    Raises
    ------
    MissionError
        On a TOML syntax error, a missing, unknown or misspelt section or field, an unknown unit,
        an empty source or a value outside the field's physical range; the message names the
        file and the field.
    """
    folder = mission_folder(folder)
    toml = folder / "mission.toml"
    try:
        doc = tomllib.loads(_read_text(toml))
    except tomllib.TOMLDecodeError as exc:
        raise MissionError(f"{toml}: TOML syntax error: {exc}") from None
    meta = doc.get("mission")
    if not isinstance(meta, dict) or "tables" not in meta:
        raise _err(toml, "mission.tables", "missing [mission] section with 'tables'")
    unknown = set(doc) - set(_SCHEMA) - set(_OPTIONAL_SCHEMA) - {"mission"}
    if unknown:
        raise _err(toml, sorted(unknown)[0], f"unknown section (expected {sorted(_SCHEMA)}, "
                   f"optional {sorted(_OPTIONAL_SCHEMA)})")
    values: dict[str, dict[str, Any]] = {}
    sources: dict[str, str] = {}
    schemas = [(sec, keys, True) for sec, keys in _SCHEMA.items()]
    schemas += [(sec, keys, False) for sec, keys in _OPTIONAL_SCHEMA.items() if sec in doc]
    for section, keys, required in schemas:
        sec = doc.get(section)
        if not isinstance(sec, dict):
            raise _err(toml, section, "missing section" if required else "expected a section of fields")
        pattern, pbounds = _PATTERNS.get(section, (None, None))
        for key in sec:
            if key not in keys and not (pattern is not None and pattern.match(key)):
                allowed = sorted(keys) + ([pattern.pattern] if pattern is not None else [])
                raise _err(toml, f"{section}.{key}", f"unknown field (expected one of {allowed})")
        values[section] = {}
        for key, bounds in keys.items():
            if key not in sec:
                raise _err(toml, f"{section}.{key}", "missing")
            values[section][key] = _convert(toml, f"{section}.{key}", sec[key], bounds)
            sources[f"{section}.{key}"] = str(sec[key]["source"])
        for key in sec:
            if key not in keys:
                values[section][key] = _convert(toml, f"{section}.{key}", sec[key], pbounds)
                sources[f"{section}.{key}"] = str(sec[key]["source"])
    prop = meta.get("propellant")
    if not isinstance(prop, str) or not prop.strip():
        raise _err(toml, "mission.propellant", "missing: name the [mass] field of the propellant burnt in this "
                   'flight (thrust.csv mdot integrates to it), e.g. propellant = "p80_propellant"')
    if prop not in values["mass"]:
        raise _err(toml, "mission.propellant", f"'{prop}' is not a field of [mass] "
                   f"(have {', '.join(values['mass']) or 'none'})")
    if len(values["mass"]) < 2:
        raise _err(toml, "mass", "needs the propellant and at least one inert item (stage structure, payload, ...)")
    return meta, values, sources


def load_mission(name_or_path: str | pathlib.Path = "vv05-like", missing_ok: tuple[str, ...] = ()) -> Mission:
    """Load and validate a mission.

    Reads ``mission.toml`` and its tables, converts everything to SI units and checks it: the
    fields and their physical ranges, the tables' columns, and the cross-checks between them
    (masses, impulse, propellant burnt, Isp, start thrust, stations inside the vehicle, the
    tables spanning the burn, design points inside the burn).

    Parameters
    ----------
    name_or_path : str or pathlib.Path, optional
        A bundled mission name (default ``"vv05-like"``) or a folder holding ``mission.toml``.
    missing_ok : tuple of str, optional
        Tables that may be absent (for the scripts that derive them, e.g.
        ``("qalpha_envelope",)``); an absent table is left out of ``Mission.tables``.

    Returns
    -------
    Mission
        The validated mission.

    Raises
    ------
    MissionError
        On a missing, misspelt or non-physical field, naming the file and the field.
    """
    folder = mission_folder(name_or_path)
    toml = folder / "mission.toml"
    meta, values, sources = read_mission_toml(folder)
    tables = {}
    for tname in _TABLES:
        fname = meta["tables"].get(tname)
        if fname is None:
            raise _err(toml, f"mission.tables.{tname}", "missing")
        if tname in missing_ok and not (folder / fname).is_file():
            continue
        tables[tname] = _read_table(folder / fname, tname)
    n_modes = sum(1 for c in tables["bending"].columns if c.startswith("omega_")) if "bending" in tables else 0
    mission = Mission(name=str(meta.get("name", folder.name)), path=folder, values=values,
                      sources=sources, tables=tables, n_modes=n_modes,
                      description=str(meta.get("description", "")), propellant=str(meta["propellant"]))
    _cross_checks(mission, toml)
    return mission


def _check_table_ranges(m: Mission) -> None:
    for name, cols in _TABLE_RANGES.items():
        tab = m.tables.get(name)
        if tab is None:  # allowed absent (missing_ok)
            continue
        for col, (lo, hi) in cols.items():
            x = tab[col]
            bad = (x <= lo) | (x > hi)
            if bad.any():
                k = int(np.argmax(bad))
                raise MissionError(f"{tab.path}: field '{col}': value {x[k]:g} (SI) in data row "
                                   f"{k + 1} outside the physical range ({lo:g}, {hi:g}]")
    if m.n_modes:
        tab = m.tables["bending"]
        for i in range(1, m.n_modes + 1):
            z = tab[f"zeta_{i}"]
            if np.any(z > 0.5):  # structural damping of launcher modes: 0.5-5 %
                raise MissionError(f"{tab.path}: field 'zeta_{i}': modal damping {z.max():g} above 0.5 "
                                   "(structural damping of launcher modes is 0.005-0.05)")


#: bending modes the baseline's loop margins read (:func:`vegasim.analysis.point_margins` ``modes``)
BASELINE_READ_MODES = 2


def _check_baseline_modes(m: Mission, toml: pathlib.Path) -> None:
    """The optional ``[baseline]`` mode fields (``notch_mode``, ``lp_mode``: one number each;
    ``phase_modes``: a number or a list) are whole mode numbers, unit ``"-"``, of the mission's
    bending model; a phase-stabilised mode is one of the modes the loop margins read
    (:data:`BASELINE_READ_MODES`) and is not the notched one."""
    sec = m.values.get("baseline", {})
    if not any(k in sec for k in ("notch_mode", "lp_mode", "phase_modes")):
        return
    raw = tomllib.loads(_read_text(toml)).get("baseline", {})
    for key in ("notch_mode", "lp_mode", "phase_modes"):
        if key not in sec:
            continue
        if raw[key]["unit"] != "-":
            raise _err(toml, f"baseline.{key}", f"unit '{raw[key]['unit']}': a mode number has unit '-'")
        if key != "phase_modes" and isinstance(sec[key], tuple):
            raise _err(toml, f"baseline.{key}", f"value {list(sec[key])} is a list: give one mode number")
        vals = sec[key] if isinstance(sec[key], tuple) else (sec[key],)
        for v in vals:
            if v != int(v) or v < 1:
                raise _err(toml, f"baseline.{key}", f"value {v:g} is not a mode number (1, 2, ...)")
            if m.n_modes and v > m.n_modes:
                raise _err(toml, f"baseline.{key}", f"mode {v:g} but the bending model has {m.n_modes} modes")
            if key == "phase_modes" and v > BASELINE_READ_MODES:
                raise _err(toml, "baseline.phase_modes", f"mode {v:g}: the baseline's loop margins read modes "
                           f"1-{BASELINE_READ_MODES} only")
    phase = sec.get("phase_modes", ())
    phase = phase if isinstance(phase, tuple) else (phase,)
    if "notch_mode" in sec and sec["notch_mode"] in phase:
        raise _err(toml, "baseline.notch_mode", f"mode {sec['notch_mode']:g} is also in phase_modes: a notched "
                   "mode is gain-stabilised")


def _cross_checks(m: Mission, toml: pathlib.Path) -> None:
    _check_table_ranges(m)
    _cross_check_scalars(m, toml)
    _check_baseline_modes(m, toml)
    th, mp = m.tables.get("thrust"), m.tables.get("mass_properties")
    for nm in ("thrust", "mass_properties", "bending"):
        tab = m.tables.get(nm)
        if tab is None:  # allowed absent (missing_ok)
            continue
        if tab["t"][0] > 0 or tab["t"][-1] < m.burn_time - 1e-9:
            raise MissionError(f"{tab.path}: field 't': must span 0 to the burn time {m.burn_time:g} s")
    if th is not None and (np.any(th["thrust_vac"] < 0) or np.any(th["mdot"] < 0)):
        raise MissionError(f"{th.path}: field 'thrust_vac': negative thrust or mass flow")
    m_total = sum(m.values["mass"].values())
    if mp is not None and abs(mp["m"][0] - m_total) > 1e-3 * m_total:
        raise MissionError(f"{mp.path}: field 'm': liftoff mass {mp['m'][0]:.0f} kg differs from the "
                           f"stage masses of {toml.name} ({m_total:.0f} kg)")
    if mp is not None and np.any(np.diff(mp["m"]) > 0):
        raise MissionError(f"{mp.path}: field 'm': mass increases with time")
    if not 0 < m.value("geometry", "x_pvp") <= m.value("geometry", "length"):
        raise _err(toml, "geometry.x_pvp", "pivot station outside the vehicle")
    _cross_check_propulsion(m, toml)


def _nozzle_group(m: Mission, toml: pathlib.Path) -> str | None:
    """The ``[mass]`` group of the moving nozzle: the ``group`` of the row ``nozzle`` of the
    mission's ``stack_items`` table (:func:`vegasim.structure.load_stack`), ``None`` without one."""
    import csv
    import io

    try:
        doc = tomllib.loads(_read_text(toml))
        fname = doc["mission"]["tables"].get("stack_items")
    except (tomllib.TOMLDecodeError, KeyError, AttributeError):
        return None
    path = m.path / str(fname) if fname else None
    if path is None or not path.is_file():
        return None
    body = "\n".join(ln for ln in _read_text(path).splitlines() if ln.strip() and not ln.lstrip().startswith("#"))
    for row in csv.DictReader(io.StringIO(body), skipinitialspace=True):
        if (row.get("name") or "").strip() == "nozzle":
            g = (row.get("group") or "").strip()
            if g not in m.values["mass"]:
                raise MissionError(f"{path}: field 'group': the nozzle row's group '{g}' is not a field of "
                                   f"{toml.name} [mass]")
            return g
    return None


def _cross_check_scalars(m: Mission, toml: pathlib.Path) -> None:
    """Consistency of the mission.toml scalars among themselves."""
    v = m.values
    L = v["geometry"]["length"]
    for key in v["geometry"]:  # x_pvp and the record-only stage lengths
        if key not in ("length", "diameter") and v["geometry"][key] > L:
            raise _err(toml, f"geometry.{key}", f"{v['geometry'][key]:g} m exceeds the vehicle length {L:g} m")
    if not 0 < v["ins"]["x_ins"] < L:
        raise _err(toml, "ins.x_ins", f"INS station {v['ins']['x_ins']:g} m outside the vehicle (0, {L:g}) m")
    d = v["geometry"]["diameter"]
    if v["propulsion"]["nozzle_exit_diameter"] > d:
        raise _err(toml, "propulsion.nozzle_exit_diameter",
                   f"{v['propulsion']['nozzle_exit_diameter']:g} m exceeds the vehicle diameter {d:g} m")
    if abs(v["nozzle"]["l_n"]) > L:
        raise _err(toml, "nozzle.l_n", f"|l_n| = {abs(v['nozzle']['l_n']):g} m exceeds the vehicle length {L:g} m")
    group = _nozzle_group(m, toml)
    if group is not None:
        inert, what = v["mass"][group], f"the inert mass of its stage, mass.{group} = {v['mass'][group]:g} kg"
    else:
        inert = sum(x for k, x in v["mass"].items() if k != m.propellant)
        what = f"the inert mass of the vehicle ({inert:g} kg: [mass] without mass.{m.propellant})"
    if v["nozzle"]["m_n"] >= inert:
        raise _err(toml, "nozzle.m_n", f"moving nozzle mass {v['nozzle']['m_n']:g} kg is not below {what}")
    tau, sig = v["delay"]["tau"], v["delay"]["sigma"]
    if sig >= tau:
        raise _err(toml, "delay.sigma", f"{sig * 1e3:g} ms is not below tau = {tau * 1e3:g} ms "
                   "(the dispersed delay tau - sigma must stay positive)")
    r = v["requirements"]
    for a, b, sense in (("lf_gm_dispersed", "lf_gm_nominal", "<="), ("dm_dispersed", "dm_nominal", "<="),
                        ("dmf_dispersed", "dmf_nominal", "<="), ("hf_gm_dispersed", "hf_gm_nominal", ">="),
                        ("gmf_dispersed", "gmf_nominal", ">=")):
        if (r[a] > r[b]) if sense == "<=" else (r[a] < r[b]):
            raise _err(toml, f"requirements.{a}", f"{r[a]:g} must be {sense} requirements.{b} = {r[b]:g} "
                       "(the dispersed requirement is the looser one)")
    pts = m.design_points
    if pts.size and (pts[0] <= 0 or pts[-1] > m.burn_time):
        raise _err(toml, "design.points", f"design times must lie in (0, {m.burn_time:g}] s (the burn), "
                   f"got {pts[0]:g} to {pts[-1]:g} s")


def _cross_check_propulsion(m: Mission, toml: pathlib.Path) -> None:
    """The thrust table against the propulsion scalars, and the mass table against both.

    Tolerances: 1 % on integrals (a table derived by :func:`~vegasim.mission.derive_thrust_table`
    integrates to the public values to round-off; 1 % leaves room for another grid, and a unit
    slip is off by orders of magnitude); 5 % on the effective Isp (the tables may burn the
    propellant with a slightly different Isp than the quoted one); 25 % on the start thrust (the
    sea-level start thrust is read off a curve at the end of the ignition transient). The bundled
    missions' figures are in ``docs/results.md#bundled-thrust-tables-against-the-public-propulsion-numbers``.
    """
    th, mp = m.tables.get("thrust"), m.tables.get("mass_properties")
    if th is None or mp is None:  # allowed absent (missing_ok): nothing to cross-check
        return
    pv = m.values["propulsion"]
    impulse = float(np.trapezoid(th["thrust_vac"], th["t"]))
    i_toml = pv["total_impulse_vac"]
    if abs(impulse - i_toml) > 0.01 * i_toml:
        raise MissionError(f"{th.path}: field 'thrust_vac': impulse of the table {impulse / 1e6:.6g} MN s differs "
                           f"by more than 1 % from propulsion.total_impulse_vac = {i_toml / 1e6:.6g} MN s of "
                           f"{toml.name} (a unit slip?)")
    burnt = float(np.trapezoid(th["mdot"], th["t"]))
    m_prop = m.values["mass"][m.propellant]
    if abs(burnt - m_prop) > 0.01 * m_prop:
        raise MissionError(f"{th.path}: field 'mdot': propellant burnt by the table {burnt:.6g} kg differs by more "
                           f"than 1 % from mass.{m.propellant} = {m_prop:.6g} kg of {toml.name}")
    g0 = m.values["trajectory"]["g0"]
    isp_eff = i_toml / (m_prop * g0)
    if abs(isp_eff - pv["isp_vac"]) > 0.05 * pv["isp_vac"]:
        raise _err(toml, "propulsion.isp_vac", f"{pv['isp_vac']:g} s differs by more than 5 % from the Isp "
                   f"that burns mass.{m.propellant} with propulsion.total_impulse_vac ({isp_eff:.4g} s)")
    a_exit = math.pi * pv["nozzle_exit_diameter"] ** 2 / 4
    early = th["t"] <= th["t"][0] + min(5.0, m.burn_time / 4)
    t_sl = float(np.max(th["thrust_vac"][early])) - 101325.0 * a_exit
    if abs(t_sl - pv["thrust_start_sl"]) > 0.25 * pv["thrust_start_sl"]:
        raise _err(toml, "propulsion.thrust_start_sl",
                   f"{pv['thrust_start_sl'] / 1e6:.6g} MN differs by more than 25 % from the sea-level thrust of "
                   f"{th.path.name} over the first seconds ({t_sl / 1e6:.6g} MN = max thrust_vac - p0 A_exit)")
    weight = mp["m"][0] * g0
    if pv["thrust_start_sl"] <= weight:
        raise _err(toml, "propulsion.thrust_start_sl", f"{pv['thrust_start_sl'] / 1e6:.4g} MN does not lift the "
                   f"liftoff weight {weight / 1e6:.4g} MN")
    if abs(mp["m"][0] - mp["m"][-1] - burnt) > 0.01 * mp["m"][0]:
        raise MissionError(f"{mp.path}: field 'm': mass burnt over the table {mp['m'][0] - mp['m'][-1]:.6g} kg "
                           f"differs by more than 1 % of the liftoff mass from the propellant of "
                           f"{th.path.name} ({burnt:.6g} kg)")
    L = m.values["geometry"]["length"]
    for tab, col in ((mp, "x_cg"), (m.tables["aero"], "x_cp")):
        x = tab[col]
        if np.any((x < 0) | (x > L)):
            k = int(np.argmax((x < 0) | (x > L)))
            raise MissionError(f"{tab.path}: field '{col}': station {x[k]:g} m in data row {k + 1} outside the "
                               f"vehicle [0, {L:g}] m")

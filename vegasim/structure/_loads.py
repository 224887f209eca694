"""Quasi-static loads of the trimmed vehicle and the Qalpha envelope from a structural allowable.

Per unit ``Qalpha`` (``Q alpha`` in Pa rad) the aerodynamic normal force is
``N = S_ref CN_alpha(Mach)`` at the centre of pressure ``x_cp(Mach)`` (the mission's aero
table). The TVC trims it (no angular acceleration): its side force at the pivot is
``F = N l_cp / l_cg`` (``l_cp = x_cg - x_cp``, ``l_cg = x_pvp - x_cg``), and the vehicle
accelerates laterally as a rigid body, ``a = (N + F)/m``, so every mass element carries
the inertia load ``-a dm`` (the inertial relief). The bending moment at a station ``x``
is the moment of every load entering the spine ahead of ``x`` (stations from the nose,
aft positive)::

    M(x) = N (x - x_cp)^+ + F (x - x_pvp)^+ - a sum_{ahead of x} dm (x - x_dm)

It vanishes at both free ends (the trimmed vehicle is in equilibrium). A lumped item
counts ahead of ``x`` when it is attached ahead of ``x`` (its load enters the spine at
``x_attach``), with its load at its CG.

The compressive axial load at ``x`` is ``P(x) = m_ahead(x) acc + D`` (``acc = (T - D)/m``
the sensed axial acceleration, at least ``g0`` while held on the pad; all the drag taken
at the nose, which overstates the compression of the forward stations). A thin-walled segment of radius ``R`` and wall
``t`` takes the peak compressive line load

    n(x) = P(x)/(2 pi R) + |M(x)|/(pi R^2) - p R/2

(``p`` the internal pressure: the segments that hold the burning grain carry the
chamber pressure ``structure.chamber_pressure`` scaled by the thrust, ``T_vac/max T_vac``).
Its allowable is ``n_allow = min(gamma sigma_cl, sigma_c) t / FOS`` with the classical
buckling stress ``sigma_cl = E t / (R sqrt(3 (1 - nu^2)))`` (``nu = 0.3``), the knock-down
``gamma = 1 - 0.901 (1 - exp(-sqrt(R/t)/16))`` of NASA SP-8007 (axial compression, the
lower of its axial and bending curves), the material compressive allowable ``sigma_c`` of
``stack.csv`` and the ultimate factor of safety ``structure.ultimate_factor``. The
allowable bending moment at ``x`` is therefore

    M_allow(x) = pi R^2 (n_allow + p R/2 - P(x)/(2 pi R))

and the envelope is ``qalpha_max = min over x of M_allow(x) / |M(x) per unit Qalpha|`` over
the segments that give ``sigma_c`` (the others are not checked), along the nominal ascent
(Mach versus t from :func:`vegasim.nominal_trajectory`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..mission import DISTRIBUTION_FILE, NormalForceDistribution, read_normal_force_distribution
from ._stack import Segment, Stack, load_stack, mass_inputs

__all__ = ["derive_structural_tables", "POISSON", "knockdown", "allowable_line_load", "unit_bending_moment", "axial_load",
           "WallAllowable", "wall_allowables", "drag_share", "KNOCKDOWNS", "DRAG_SHARES", "envelope_band",
           "BAND_VARIANTS",
           "QalphaEnvelope", "qalpha_envelope", "derive_qalpha_envelope_table", "qalpha_inputs",
           "KPA_DEG"]

#: Poisson ratio in the classical buckling stress (isotropic shells; the smeared walls)
POISSON = 0.3
#: 1 kPa deg in Pa rad (the envelope's unit at the user's edge)
KPA_DEG = 1e3 * math.pi / 180
_STATION_STEP = 0.05  # m, stations checked inside a segment


def knockdown(radius: float, thickness: float, load: str = "axial") -> float:
    """NASA SP-8007 knock-down of a monolithic cylinder, ``1 - c (1 - e^-phi)``, ``phi = sqrt(R/t)/16``.

    ``c = 0.901`` in axial compression, ``0.731`` in bending.

    Parameters
    ----------
    radius : float
        Shell radius ``R`` [m].
    thickness : float
        Wall thickness ``t`` [m], > 0.
    load : {"axial", "bending"}, optional
        Which curve (default ``"axial"``).

    Returns
    -------
    float
        The knock-down factor ``gamma`` [-], in (0.099, 1] (axial) or (0.269, 1] (bending).

    References
    ----------
    NASA SP-8007, "Buckling of thin-walled circular cylinders", 1965, revised 1968 (sec. 4.1.1
    axial compression, 4.1.2 bending).
    """
    phi = math.sqrt(radius / thickness) / 16.0
    return 1.0 - _KD[load] * (1.0 - math.exp(-phi))


def _knockdown_phi(phi: float, load: str) -> float:
    return 1.0 - _KD[load] * (1.0 - math.exp(-phi))


#: the two SP-8007 curves: gamma = 1 - c (1 - exp(-phi))
_KD = {"axial": 0.901, "bending": 0.731}
#: knock-down options of the envelope: SP-8007's separate curves in its interaction formula, or
#: the axial curve for both (the conservative choice of the former envelope)
KNOCKDOWNS = ("separate", "axial")
#: drag options: the share of the drag carried by the frontal area ahead of a station, or all of
#: it at the nose
DRAG_SHARES = ("frontal", "nose")


@dataclass(frozen=True)
class WallAllowable:
    """Allowable axial force and bending moment of a segment's wall, each alone (divided by FOS).

    Built by :func:`wall_allowables`. Combined loads follow SP-8007's interaction formula
    ``P/P_allow + M/M_allow = 1``.

    Parameters
    ----------
    P_allow : float
        Compressive axial force [N].
    M_allow : float
        Bending moment [N m].
    limit : str
        What limits the bending allowable: ``"buckling"`` or ``"material"``.
    """

    P_allow: float
    M_allow: float
    limit: str


def wall_allowables(seg: Segment, ultimate_factor: float, knockdown_model: str = "separate") -> WallAllowable:
    """The allowables of a segment's wall from its construction (``stack.csv`` ``wall``).

    Monolithic (``wall`` blank or ``"monolithic"``): the classical buckling stress
    ``sigma_cl = E t / (R sqrt(3 (1 - nu^2)))``, the SP-8007 knock-downs of :func:`knockdown`,
    the material allowable ``sigma_c``: ``P = 2 pi R t min(gamma_a sigma_cl, sigma_c)``,
    ``M = pi R^2 t min(gamma_b sigma_cl, sigma_c)``. Sandwich (faces ``t_f``, ``E``, ``sigma_c``,
    core depth ``c``, face centroids ``h = c + t_f`` apart): the classical line load
    ``N_cl = 2 E t_f h / (R sqrt(1 - nu^2))`` and SP-8007's knock-down for orthotropic and
    sandwich walls, ``phi = sqrt(R/rho)/29.8`` with the wall's radius of gyration
    ``rho = (D/(E t))^(1/2) = h/(2 sqrt(1 - nu^2))`` (the same formula gives ``sqrt(R/t)/16.4``
    for a monolithic wall); faces capped at ``sigma_c``: ``P = 2 pi R min(gamma_a N_cl,
    2 t_f sigma_c)``, ``M = pi R^2 min(gamma_b N_cl, 2 t_f sigma_c)``. The core is taken rigid
    in shear and face wrinkling is not checked. Both divided by the ultimate factor.

    Parameters
    ----------
    seg : Segment
        The segment (``radius``, ``thickness``, ``E``, ``sigma_c``, ``wall`` and its fields).
    ultimate_factor : float
        Ultimate factor of safety ``FOS`` [-].
    knockdown_model : {"separate", "axial"}, optional
        ``"separate"`` (default): the axial curve for ``P``, the bending curve for ``M``;
        ``"axial"``: the axial curve for both.

    Returns
    -------
    WallAllowable
        The allowables [N, N m] and what limits the bending one.

    Raises
    ------
    ValueError
        If ``knockdown_model`` is unknown.

    References
    ----------
    NASA SP-8007 (1968), sec. 4.1 (isotropic cylinders: axial compression, bending, combined
    loads) and 4.2-4.3 (orthotropic and sandwich cylinders).
    """
    if knockdown_model not in KNOCKDOWNS:
        raise ValueError(f"knockdown_model must be one of {KNOCKDOWNS}, got {knockdown_model!r}")
    bend = "bending" if knockdown_model == "separate" else "axial"
    R, E = seg.radius, seg.E
    sc = seg.sigma_c if np.isfinite(seg.sigma_c) else math.inf
    if seg.wall == "sandwich":
        tf = seg.face_thickness
        h = seg.core_depth + tf
        n_cl = 2 * E * tf * h / (R * math.sqrt(1 - POISSON**2))
        phi = math.sqrt(R / (h / (2 * math.sqrt(1 - POISSON**2)))) / 29.8
        n_mat = 2 * tf * sc
        n_a = min(_knockdown_phi(phi, "axial") * n_cl, n_mat)
        n_b_buck = _knockdown_phi(phi, bend) * n_cl
    else:
        t = seg.thickness
        s_cl = E * t / (R * math.sqrt(3.0 * (1.0 - POISSON**2)))
        n_mat = sc * t
        n_a = min(knockdown(R, t, "axial") * s_cl * t, n_mat)
        n_b_buck = knockdown(R, t, bend) * s_cl * t
    n_b = min(n_b_buck, n_mat)
    limit = "buckling" if n_b_buck <= n_mat else "material"
    return WallAllowable(P_allow=2 * math.pi * R * n_a / ultimate_factor,
                         M_allow=math.pi * R**2 * n_b / ultimate_factor, limit=limit)


def allowable_line_load(seg: Segment, ultimate_factor: float) -> tuple[float, str]:
    """Allowable compressive line load of a segment in axial compression and what limits it.

    ``P_allow / (2 pi R)`` of :func:`wall_allowables` (the axial curve).

    Parameters
    ----------
    seg : Segment
        The segment.
    ultimate_factor : float
        Ultimate factor of safety ``FOS`` [-].

    Returns
    -------
    n_allow : float
        Allowable compressive line load [N/m].
    limit : str
        ``"buckling"`` or ``"material"`` (of the bending allowable).
    """
    w = wall_allowables(seg, ultimate_factor)
    return w.P_allow / (2 * math.pi * seg.radius), w.limit


def _ahead(stack: Stack, t: float, x: np.ndarray):
    """Mass ``m(x)``, first moment ``s1(x)`` and ``sum dm (x - x_dm)`` of everything ahead of
    the stations ``x`` (line masses cut at ``x``, items attached ahead of ``x``)."""
    m = np.zeros_like(x)
    lever = np.zeros_like(x)
    for a, b, mass, _ in stack.line_masses(t):
        if mass == 0.0:
            continue
        w = mass / (b - a)
        c = np.clip(x, a, b)                     # cut end of the piece ahead of x
        m += w * (c - a)
        lever += w * ((x - a) ** 2 - (x - c) ** 2) / 2   # int_a^c (x - s) ds
    for it in stack.items:
        on = x > it.x_attach
        m += np.where(on, it.mass, 0.0)
        lever += np.where(on, it.mass * (x - it.x_cg), 0.0)
    return m, lever


def unit_bending_moment(stack: Stack, t: float, x, cn_alpha: float, x_cp: float, s_ref: float,
                        inertia_relief: bool = True,
                        distribution: NormalForceDistribution | None = None) -> np.ndarray:
    """Bending moment per unit Qalpha [N m per Pa rad] at stations ``x`` [m] at time ``t``.

    Parameters
    ----------
    stack : Stack
        The stack (mass distribution at ``t``, pivot station).
    t : float
        Time from ignition [s] (the grain mass).
    x : float or array_like
        Stations from the nose [m].
    cn_alpha : float
        Normal-force gradient [1/rad].
    x_cp : float
        Centre of pressure [m from the nose] (of the point force; with a ``distribution`` its own
        first moment is used, so the trimmed vehicle stays in equilibrium).
    s_ref : float
        Reference area [m^2].
    inertia_relief : bool, optional
        ``False`` gives the moment of the aerodynamic load alone (no trim force, no inertia: the
        classical conservative bound); default True.
    distribution : NormalForceDistribution, optional
        The normal force along the body (:func:`vegasim.mission.read_normal_force_distribution`),
        scaled to ``cn_alpha``; default ``None``: one force at ``x_cp``.

    Returns
    -------
    numpy.ndarray
        The moment per unit Qalpha [N m per Pa rad] at each station (1-D).
    """
    x = np.atleast_1d(np.asarray(x, float))
    N = s_ref * cn_alpha
    if distribution is None:
        M = N * np.maximum(x - x_cp, 0.0)
    else:
        k = cn_alpha / distribution.cn_alpha
        M = s_ref * k * distribution.ahead(x)[1]
        x_cp = distribution.x_cp
    if not inertia_relief:
        return M
    mp = stack.mass_properties(t).iloc[0]
    l_cp, l_cg = mp.x_cg - x_cp, stack.x_pvp - mp.x_cg
    F = N * l_cp / l_cg
    a = (N + F) / mp.m
    _, lever = _ahead(stack, t, x)
    return M + F * np.maximum(x - stack.x_pvp, 0.0) - a * lever


def drag_share(x, distribution: NormalForceDistribution | None, model: str = "frontal") -> np.ndarray:
    """Share of the drag carried ahead of stations ``x`` [-].

    ``"frontal"``: the drag acts on the forward-facing area of the outline (nose, flares), so
    the share ahead of ``x`` is the frontal area ahead of it over all of it (the widening panels
    of the slender-body distribution, whose loads are ``2 dS/S_ref``); base drag and skin
    friction are left to the aft end. ``"nose"`` (or no distribution): all of it ahead of every
    station, which overstates the compression of the aft stations.

    Parameters
    ----------
    x : float or array_like
        Stations [m from the nose].
    distribution : NormalForceDistribution or None
        The outline's distribution (:func:`vegasim.mission.slender_body_distribution`).
    model : {"frontal", "nose"}, optional
        Default ``"frontal"``.

    Returns
    -------
    numpy.ndarray
        The share in [0, 1] at each station (1-D).

    Raises
    ------
    ValueError
        If ``model`` is unknown.
    """
    if model not in DRAG_SHARES:
        raise ValueError(f"drag model must be one of {DRAG_SHARES}, got {model!r}")
    x = np.atleast_1d(np.asarray(x, float))
    if model == "nose" or distribution is None:
        return np.ones_like(x)
    d = distribution
    fwd = NormalForceDistribution(*(np.asarray(v)[d.panel_cn > 0] for v in (d.x_fwd, d.x_aft, d.dcn_fwd, d.dcn_aft)))
    return fwd.ahead(x)[0] / fwd.cn_alpha


def axial_load(stack: Stack, t: float, x, acc: float, drag: float, share=1.0) -> np.ndarray:
    """Compressive axial load at stations ``x``: ``m_ahead acc + share D``.

    Parameters
    ----------
    stack : Stack
        The stack (mass distribution at ``t``).
    t : float
        Time from ignition [s] (the grain mass).
    x : float or array_like
        Stations from the nose [m].
    acc : float
        Sensed axial acceleration [m/s^2].
    drag : float
        Drag [N].
    share : float or array_like, optional
        Share of the drag carried ahead of each station (:func:`drag_share`); default 1 (all
        the drag at the nose).

    Returns
    -------
    numpy.ndarray
        Compressive load [N] at each station (1-D).
    """
    x = np.atleast_1d(np.asarray(x, float))
    m, _ = _ahead(stack, t, x)
    return m * acc + np.asarray(share, float) * drag


def qalpha_inputs(stack: Stack) -> tuple[str, ...]:
    """Inputs of the envelope, as recorded in ``derived.json``.

    Parameters
    ----------
    stack : Stack
        The stack description.

    Returns
    -------
    tuple of str
        Input specifications (:func:`vegasim.mission.record`): the mission fields of the
        trajectory and the loads, the stack (mass and allowables), the thrust, aero and
        mass-properties tables.
    """
    cols = ["name", "group", "x_fwd", "x_aft", "m_struct", "m_fill", "radius", "thickness", "E", "sigma_c"]
    cols += [c for c in ("wall", "wall_mass", "wall_density", "core_depth", "core_density") if c in stack.stack_columns]
    tables = [stack.thrust_file, "aero.csv", "mass_properties.csv"]
    if (stack.folder / DISTRIBUTION_FILE).is_file():
        tables.append(DISTRIBUTION_FILE)
    return ("mission.toml[geometry,mass,mission.propellant,nozzle,propulsion,trajectory,structure]",
            f"{stack.stack_file}[{','.join(cols)}]", mass_inputs(stack)[2], *tables)


@dataclass(frozen=True, eq=False)
class QalphaEnvelope:
    """The envelope along the nominal ascent, SI (``qalpha_max`` in Pa rad).

    Built by :func:`qalpha_envelope`. Every array has one entry per time ``t`` (n,).

    Parameters
    ----------
    t : numpy.ndarray
        Times from ignition [s].
    mach : numpy.ndarray
        Nominal Mach number [-].
    qalpha_max : numpy.ndarray
        The envelope [Pa rad].
    x_crit : numpy.ndarray
        The critical station [m from the nose].
    segment : tuple of str
        Its segment.
    M_allow : numpy.ndarray
        The allowable moment there [N m].
    M_unit : numpy.ndarray
        The moment per unit Qalpha there [N m per Pa rad].
    P : numpy.ndarray
        The axial load there [N].
    limit : tuple of str
        What limits the wall: ``"buckling"`` or ``"material"``.
    ultimate_factor : float
        The ultimate factor of safety used [-].
    thrust_ratio : numpy.ndarray
        ``T_vac/max T_vac`` [-] (the chamber pressure's scale).
    """

    t: np.ndarray
    mach: np.ndarray
    qalpha_max: np.ndarray
    x_crit: np.ndarray
    segment: tuple[str, ...]
    M_allow: np.ndarray
    M_unit: np.ndarray
    P: np.ndarray
    limit: tuple[str, ...]
    ultimate_factor: float
    thrust_ratio: np.ndarray

    def to_pandas(self) -> pd.DataFrame:
        """One row per time; ``qalpha_max_kpa_deg`` is the envelope in kPa deg.

        Returns
        -------
        pandas.DataFrame
            ``t`` [s], ``mach``, ``qalpha_max`` [Pa rad], ``qalpha_max_kpa_deg`` [kPa deg],
            ``x_crit`` [m], ``segment``, ``M_allow`` [N m], ``M_unit`` [N m per Pa rad],
            ``P`` [N], ``limit``.
        """
        return pd.DataFrame({"t": self.t, "mach": self.mach, "qalpha_max": self.qalpha_max,
                             "qalpha_max_kpa_deg": self.qalpha_max / KPA_DEG, "x_crit": self.x_crit,
                             "segment": list(self.segment), "M_allow": self.M_allow, "M_unit": self.M_unit,
                             "P": self.P, "limit": list(self.limit)})

    def at_mach(self, mach) -> np.ndarray:
        """Envelope at Mach numbers (linear in Mach along the ascent).

        Parameters
        ----------
        mach : float or array_like
            Mach number [-]; the end values are held outside the ascent's range.

        Returns
        -------
        numpy.ndarray
            The envelope [Pa rad], shape of ``mach``.
        """
        return np.interp(mach, self.mach, self.qalpha_max)


def _stations(seg: Segment) -> np.ndarray:
    n = max(2, int(math.ceil(seg.length / _STATION_STEP)) + 1)
    return np.linspace(seg.x_fwd, seg.x_aft, n)


def qalpha_envelope(name_or_path, t=None, inertia_relief: bool = True, knockdown_model: str = "separate",
                    drag_model: str = "frontal", distributed: bool = True,
                    stack: Stack | None = None) -> QalphaEnvelope:
    """The Qalpha envelope from the structural allowables along the nominal ascent.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        Mission name or folder (its ``qalpha_envelope.csv`` need not exist).
    t : array_like, optional
        Times from ignition [s] (default: the 1 s grid over the burn).
    inertia_relief : bool, optional
        ``False`` for the bound without trim force and inertia (default True).
    knockdown_model : {"separate", "axial"}, optional
        SP-8007's separate axial and bending knock-downs (default) or the axial one for both
        (:func:`wall_allowables`).
    drag_model : {"frontal", "nose"}, optional
        Where the drag enters the axial load (:func:`drag_share`; default ``"frontal"``).
    distributed : bool, optional
        Distribute the normal force along the body as ``aero_distribution.csv`` gives it
        (default True; ``False``, or a mission without that table: one force at ``x_cp``).
    stack : Stack, optional
        A stack to use instead of the mission's (e.g. other walls, for a sensitivity); default
        :func:`load_stack` of the mission.

    Returns
    -------
    QalphaEnvelope
        The envelope and its critical stations along the nominal ascent (SI).

    Raises
    ------
    MissionError
        If no segment of ``stack.csv`` gives ``sigma_c`` (nothing to check), or the
        structure section lacks ``ultimate_factor``/``chamber_pressure``.
    """
    from ..mission import MissionError, load_mission
    from ..plant import nominal_trajectory

    stack = load_stack(name_or_path) if stack is None else stack
    st = stack.values["structure"]
    for key in ("ultimate_factor", "chamber_pressure"):
        if key not in st:
            raise MissionError(f"{stack.folder / 'mission.toml'}: field 'structure.{key}': missing (needed by the "
                               f"Qalpha envelope)")
    fos, p_max = st["ultimate_factor"], st["chamber_pressure"]
    checked = [s for s in stack.segments if np.isfinite(s.sigma_c)]
    if not checked:
        raise MissionError(f"{stack.folder / stack.stack_file}: field 'sigma_c': no segment gives a compressive "
                           f"allowable, nothing to check")
    mission = load_mission(stack.folder, missing_ok=("qalpha_envelope",))
    dist = read_normal_force_distribution(stack.folder) if distributed else None
    traj = nominal_trajectory(mission)
    aero = mission.tables["aero"]
    th = mission.tables["thrust"]
    t = stack.time_grid() if t is None else np.atleast_1d(np.asarray(t, float))
    tt = traj.index.to_numpy()
    col = {c: np.interp(t, tt, traj[c].to_numpy()) for c in ("mach", "acc", "D", "V")}
    # held on the pad (V = 0) the structure carries at least its weight: sensed acceleration >= g0
    g0 = mission.value("trajectory", "g0")
    col["acc"] = np.where(col["V"] <= 0.0, np.maximum(col["acc"], g0), col["acc"])
    thrust_ratio = np.interp(t, th["t"], th["thrust_vac"]) / th["thrust_vac"].max()
    g = stack.grain
    allow = {s.name: wall_allowables(s, fos, knockdown_model) for s in checked}
    xs = {s.name: _stations(s) for s in checked}
    share = {s.name: drag_share(xs[s.name], dist, drag_model) for s in checked}
    out = {k: np.empty(len(t)) for k in ("q", "x", "Ma", "Mu", "P")}
    segs, limits = [], []
    for i, tk in enumerate(t):
        mach = col["mach"][i]
        cn, xcp = np.interp(mach, aero["mach"], aero["CN_alpha"]), np.interp(mach, aero["mach"], aero["x_cp"])
        best = (math.inf, None)
        for s in checked:
            x = xs[s.name]
            Mu = np.abs(unit_bending_moment(stack, tk, x, cn, xcp, mission.s_ref, inertia_relief, dist))
            P = axial_load(stack, tk, x, col["acc"][i], col["D"][i], share[s.name])
            pressurised = s.x_aft > g.x_fwd and s.x_fwd < g.x_aft
            p = p_max * thrust_ratio[i] if pressurised else 0.0
            w = allow[s.name]
            # SP-8007 interaction P/P_allow + M/M_allow = 1, the pressure relieving the axial load
            Ma = w.M_allow * (1.0 - (P - p * math.pi * s.radius**2) / w.P_allow)
            with np.errstate(divide="ignore"):
                q = np.where(Mu > 0, Ma / Mu, np.inf)
            q = np.where(Ma <= 0, 0.0, q)  # the axial load alone exceeds the allowable
            j = int(np.argmin(q))
            if q[j] < best[0]:
                best = (q[j], (x[j], s.name, Ma[j], Mu[j], P[j], w.limit))
        q, (xc, name, Ma, Mu, P, limit) = best
        out["q"][i], out["x"][i], out["Ma"][i], out["Mu"][i], out["P"][i] = q, xc, Ma, Mu, P
        segs.append(name)
        limits.append(limit)
    return QalphaEnvelope(t=t, mach=col["mach"], qalpha_max=out["q"], x_crit=out["x"], segment=tuple(segs),
                          M_allow=out["Ma"], M_unit=out["Mu"], P=out["P"], limit=tuple(limits),
                          ultimate_factor=fos, thrust_ratio=thrust_ratio)


#: the assumptions the envelope's band varies, one at a time (:func:`envelope_band`)
BAND_VARIANTS = {
    "knockdown axial for bending": "SP-8007's axial knock-down for the bending allowable too (the former envelope)",
    "drag at the nose": "all the drag ahead of every station",
    "sandwich as monolithic": "every sandwich wall a monolithic one of the same mass",
    "wall mass halved": "every wall given by its mass with half of it",
}


def _variant_stack(stack: Stack, variant: str) -> Stack:
    import dataclasses

    segs = []
    for s in stack.segments:
        if variant == "sandwich as monolithic" and s.wall == "sandwich":
            t = s.wall_mass / (s.wall_density * 2 * math.pi * s.radius * s.length)
            s = dataclasses.replace(s, wall="monolithic", thickness=t, face_thickness=math.nan)
        elif variant == "wall mass halved" and s.wall:
            areal = 0.5 * s.wall_mass / (2 * math.pi * s.radius * s.length)
            if s.wall == "monolithic":
                s = dataclasses.replace(s, wall_mass=0.5 * s.wall_mass, thickness=areal / s.wall_density)
            else:
                tf = max((areal - s.core_depth * s.core_density) / (2 * s.wall_density), 1e-6)
                s = dataclasses.replace(s, wall_mass=0.5 * s.wall_mass, thickness=2 * tf, face_thickness=tf)
        segs.append(s)
    return dataclasses.replace(stack, segments=tuple(segs))


def envelope_band(name_or_path, t=None) -> dict[str, QalphaEnvelope]:
    """The envelope and its variants over the assumptions, one changed at a time.

    The variants (:data:`BAND_VARIANTS`): SP-8007's axial knock-down for bending too, all the
    drag at the nose, every sandwich wall a monolithic one of the same mass, every wall given
    by its mass with half of it. The beam and the mass model are not changed (only the
    allowables and the loads): the band shows what the envelope's level rests on.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        Mission name or folder.
    t : array_like, optional
        Times from ignition [s] (default the 1 s grid of the burn).

    Returns
    -------
    dict of str to QalphaEnvelope
        ``"nominal"`` (the defaults of :func:`qalpha_envelope`) and one entry per variant.
    """
    stack = load_stack(name_or_path)
    out = {"nominal": qalpha_envelope(stack.folder, t, stack=stack)}
    out["knockdown axial for bending"] = qalpha_envelope(stack.folder, t, knockdown_model="axial", stack=stack)
    out["drag at the nose"] = qalpha_envelope(stack.folder, t, drag_model="nose", stack=stack)
    for v in ("sandwich as monolithic", "wall mass halved"):
        if any(s.wall for s in stack.segments if np.isfinite(s.sigma_c)):
            out[v] = qalpha_envelope(stack.folder, t, stack=_variant_stack(stack, v))
    return out


#: how the bundled tables are regenerated (a user's mission passes its own ``by``)
DERIVE_BY = "vegasim.structure.derive_qalpha_envelope_table(<mission folder>)"


def derive_qalpha_envelope_table(name_or_path, write: bool = True, mach_step: float = 0.1,
                                 by: str | None = None, with_band: bool = True) -> pd.DataFrame:
    """Derive ``qalpha_envelope.csv`` (``mach``, ``qalpha_max`` [kPa deg]) from the allowables.

    The envelope is evaluated on the 1 s grid of the ascent (from ignition on) and written at
    Mach steps of ``mach_step`` up to the burnout Mach (the envelope is constant beyond, as the
    loader interpolates it).

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        Mission name or folder.
    write : bool, optional
        Write ``qalpha_envelope.csv`` (in kPa deg) into the mission folder and register it in
        ``derived.json`` (:func:`vegasim.mission.record`); default True.
    mach_step : float, optional
        Mach step [-] of the table (default 0.1).
    by : str, optional
        The command that regenerates it, recorded (default: this function).
    with_band : bool, optional
        Add the columns ``qalpha_low``, ``qalpha_high``: the band of :func:`envelope_band`
        (default True; five envelopes instead of one).

    Returns
    -------
    pandas.DataFrame
        ``mach`` [-], ``qalpha_max`` [Pa rad] (SI, unlike the file), and with the band
        ``qalpha_low``, ``qalpha_high`` [Pa rad].

    Raises
    ------
    MissionError
        As :func:`qalpha_envelope`.
    """
    from ..mission import write_derived_csv

    stack = load_stack(name_or_path)
    band = envelope_band(stack.folder) if with_band else {"nominal": qalpha_envelope(stack.folder)}
    env = band["nominal"]
    # the flight from ignition on (the pre-ignition instant is not a flight state), Mach
    # increasing along the ascent
    first = int(np.argmax(env.thrust_ratio > 0))
    mach = env.mach[first:]
    keep = np.concatenate([[True], np.diff(mach) > 0])
    mach = mach[keep]
    grid = np.arange(0.0, mach[-1] + 1e-9, mach_step)
    if grid[-1] < mach[-1] - 1e-9:
        grid = np.append(grid, mach[-1])
    curves = {k: np.interp(grid, mach, e.qalpha_max[first:][keep]) for k, e in band.items()}
    df = pd.DataFrame({"mach": grid, "qalpha_max": curves["nominal"]})
    if with_band:
        allc = np.vstack(list(curves.values()))
        df["qalpha_low"], df["qalpha_high"] = allc.min(axis=0), allc.max(axis=0)
    if write:
        crit = sorted(set(env.segment), key=env.segment.index)
        st = stack.values["structure"]
        title = [
            "Qalpha load envelope versus Mach (maximum allowed |Q alpha|) along the nominal ascent: an ESTIMATE, "
            "from estimated walls (stack.csv), with its band over the assumptions.",
            "derived: vegasim.structure.qalpha_envelope: min over the checked stations of M_allow(x)/M(x per unit "
            "Qalpha); M from the normal force distributed along the body (aero_distribution.csv, else at the CP), "
            "the TVC trim force at the pivot and the inertial relief of the trimmed vehicle (stack mass model); "
            "NASA SP-8007 interaction P/P_allow + M/M_allow = 1 with the axial load P = m_ahead acc + (the frontal "
            "area's share of) D, less the chamber pressure's p pi R^2; P_allow and M_allow of each wall from its "
            "construction and mass (monolithic or sandwich, SP-8007 axial and bending knock-downs, material "
            f"allowable sigma_c of stack.csv), divided by FOS = {st['ultimate_factor']:g}; chamber pressure "
            f"{st['chamber_pressure'] / 1e5:g} bar (times T/T_max) in the segments around the burning grain; "
            f"critical segments along the ascent: {', '.join(crit)}; see docs/model.md 'Loads and the Qalpha "
            "envelope'",
        ]
        docs = {"mach": ("-", f"derived: steps of {mach_step:g} up to the burnout Mach of the nominal ascent"),
                "qalpha_max": ("kPa deg", "derived: see above")}
        if with_band:
            docs["qalpha_low,qalpha_high"] = ("kPa deg", "derived: the lowest and highest envelope over the "
                                              "assumptions changed one at a time: " + "; ".join(BAND_VARIANTS.values())
                                              + " (vegasim.structure.envelope_band)")
        out = df.copy()
        for c in ("qalpha_max", "qalpha_low", "qalpha_high"):
            if c in out:
                out[c] = out[c] / KPA_DEG
        write_derived_csv(stack.folder / "qalpha_envelope.csv", out, title, docs, stack.folder, qalpha_inputs(stack),
                          by or DERIVE_BY, float_format="%.6g")
    return df


def derive_structural_tables(name_or_path, by: str | None = None, progress: bool = True,
                             verbose: bool = True) -> dict[str, pd.DataFrame]:
    """Derive, in order, the tables that follow from a mission's stack description.

    After its ``thrust.csv``: ``mass_properties.csv``
    (:func:`~vegasim.structure.derive_mass_properties_table`), ``bending.csv``
    (:func:`~vegasim.structure.derive_bending_table`) and ``qalpha_envelope.csv``
    (:func:`derive_qalpha_envelope_table`, which needs the other two), each written and
    registered in ``derived.json``.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        Mission name or folder.
    by : str, optional
        The command recorded as the one that regenerates them (default: each function's own).
    progress : bool, optional
        Show a progress bar for the bending modes (default True).
    verbose : bool, optional
        Print a summary line per table (default True).

    Returns
    -------
    dict of str to pandas.DataFrame
        ``{"mass_properties": ..., "bending": ..., "qalpha_envelope": ...}`` (SI; the envelope
        in Pa rad).

    Raises
    ------
    MissionError
        If the stack description or the mission is invalid.
    """
    from ..mission import mission_folder
    from ._bending import derive_bending_table
    from ._stack import derive_mass_properties_table

    mp = derive_mass_properties_table(name_or_path, by=by)
    bend = derive_bending_table(name_or_path, progress=progress, by=by)
    env = derive_qalpha_envelope_table(name_or_path, by=by)
    if verbose:
        folder = mission_folder(name_or_path)
        print(f"wrote {folder / 'mass_properties.csv'}: m {mp['m'].iloc[0] / 1e3:.1f} -> {mp['m'].iloc[-1] / 1e3:.1f} t, "
              f"x_cg {mp['x_cg'].iloc[0]:.2f} -> {mp['x_cg'].iloc[-1]:.2f} m, I_yy {mp['I_yy'].iloc[0]:.3g} -> "
              f"{mp['I_yy'].iloc[-1]:.3g} kg m^2")
        k = sum(1 for c in bend.columns if c.startswith("omega_"))
        print(f"wrote {folder / 'bending.csv'}: " + ", ".join(
            f"omega_{i} {bend[f'omega_{i}'].iloc[0]:.2f} -> {bend[f'omega_{i}'].iloc[-1]:.2f} rad/s"
            for i in range(1, k + 1)))
        print(f"wrote {folder / 'qalpha_envelope.csv'}: {env['qalpha_max'].min() / KPA_DEG:.0f}-"
              f"{env['qalpha_max'].max() / KPA_DEG:.0f} kPa deg (min at Mach "
              f"{env['mach'][env['qalpha_max'].idxmin()]:.2f})")
    return {"mass_properties": mp, "bending": bend, "qalpha_envelope": env}

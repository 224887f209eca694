"""The aerodynamic deck of a launcher from its outline: slender-body normal force and its distribution.

A mission that describes its outer shape in ``outline.csv`` (stations ``x`` from the nose tip,
aft positive, and the body radius ``radius`` there: nose, fairing, boat-tail, flare, stages,
joined by straight lines, i.e. conical frusta) derives from it:

* ``aero.csv``: ``mach, CA, CN_alpha, x_cp`` (the table the trajectory, the linearisation and the
  LFT read), with ``CN_alpha`` and ``x_cp`` from the outline and ``CA`` from a stated source
  (the outline method gives no axial force: see below);
* ``aero_distribution.csv``: the normal-force gradient per unit length along the body,
  ``dCN_alpha/dx`` at both ends of every frustum (linear in between), which the loads
  (:func:`vegasim.structure.unit_bending_moment`) integrate instead of a point force at the CP.

Method: linear slender-body theory (Munk 1924 for subsonic flow; Ward 1949 for supersonic flow:
"the lift of a slender pointed body depends only on its base area"), the body terms of
Barrowman's method. Per unit angle of attack the local normal force per unit length is

    dCN_alpha/dx = (2 / S_ref) dS/dx,        S(x) = pi r(x)^2

so a section that widens (nose, flare) carries a positive load and one that narrows (boat-tail)
a negative one; a cylinder carries none. On a frustum from ``r_1`` to ``r_2`` over ``L`` the
intensity is linear in ``x``, its total ``2 (S_2 - S_1) / S_ref`` and its centre of pressure at
``L (r_1 + 2 r_2) / (3 (r_1 + r_2))`` behind its front: Barrowman's conical-transition formulas
(a cone: ``CN_alpha = 2`` at two thirds of its length). The deck's ``CN_alpha`` is the sum and
``x_cp`` the first moment over the sum.

Validity, stated rather than corrected: the slope is the one at ``alpha = 0`` that eq. 16 needs;
Jorgensen's viscous cross-flow term (NASA TR R-474, 1977) grows as ``sin^2 alpha`` and adds
nothing to it. Slender-body theory gives the same slope at every Mach number while the body is
slender compared with the Mach cone (``sqrt(M^2 - 1) r / L`` small); it neglects the transonic
separation behind a boat-tail, the afterbody lift of supersonic flow and the nose bluntness of
hypersonic flow, which the aerodynamic uncertainty flags (``disp_CN``, ``unc_CN``, ``disp_xcp``,
``unc_xcp``) have to cover. The axial force needs skin friction, base and wave drag, which the
outline alone does not fix: the mission gives ``CA(Mach)`` with its source.

References
----------
M. M. Munk, "The aerodynamic forces on airship hulls", NACA Report 184, 1924.
G. N. Ward, "Supersonic flow past slender pointed bodies", Q. J. Mech. Appl. Math. 2, 1949.
J. S. Barrowman, "The practical calculation of the aerodynamic characteristics of slender
finned vehicles", M.Sc. thesis, Catholic University of America, 1967.
L. H. Jorgensen, "Prediction of static aerodynamic characteristics for slender bodies alone and
with lifting surfaces to very high angles of attack", NASA TR R-474, 1977.
"""
from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pandas as pd

from ._load import MissionError, mission_folder, read_mission_toml, read_table

__all__ = ["Outline", "NormalForceDistribution", "read_outline", "slender_body_distribution",
           "read_normal_force_distribution", "derive_aero_tables", "OUTLINE_FILE", "DISTRIBUTION_FILE"]

#: the outline of a mission folder (stations and radii)
OUTLINE_FILE = "outline.csv"
#: the normal-force distribution a mission folder may hold (derived from the outline)
DISTRIBUTION_FILE = "aero_distribution.csv"


@dataclass(frozen=True, eq=False)
class Outline:
    """The outer shape of a body of revolution: radius versus station, straight lines between.

    Built by :func:`read_outline` (validated) or directly for a textbook shape.

    Parameters
    ----------
    x : numpy.ndarray
        Stations [m from the nose tip, aft positive], strictly increasing.
    radius : numpy.ndarray
        Body radius at the stations [m], >= 0.
    path : pathlib.Path, optional
        The file it was read from.
    """

    x: np.ndarray
    radius: np.ndarray
    path: pathlib.Path | None = None

    @property
    def length(self) -> float:
        """Body length [m] (first to last station)."""
        return float(self.x[-1] - self.x[0])

    def radius_at(self, x) -> np.ndarray:
        """Radius at stations, linear between the outline's stations, 0 outside.

        Parameters
        ----------
        x : float or array_like
            Stations [m from the nose].

        Returns
        -------
        numpy.ndarray
            Radius [m], shape of ``x``.
        """
        return np.interp(x, self.x, self.radius, left=0.0, right=0.0)


def read_outline(path) -> Outline:
    """Read and validate an ``outline.csv`` (columns ``x`` [m], ``radius`` [m], units headers).

    Parameters
    ----------
    path : str or pathlib.Path
        The CSV file (``# x [m]: source`` and ``# radius [m]: source`` header lines).

    Returns
    -------
    Outline
        The outline (SI).

    Raises
    ------
    MissionError
        In one line naming the file and the field: a station not strictly increasing (a
        non-monotonic outline), a negative radius, fewer than two stations, a missing column.
    """
    path = pathlib.Path(path)
    tab = read_table(path, "outline")
    x, r = np.asarray(tab["x"], float), np.asarray(tab["radius"], float)
    if x.size < 2:
        raise MissionError(f"{path}: field 'x': the outline needs at least two stations")
    if np.any(r < 0):
        k = int(np.argmax(r < 0)) + 1
        raise MissionError(f"{path}: field 'radius': negative radius {r[k - 1]:g} m in data row {k}")
    if not np.any(r > 0):
        raise MissionError(f"{path}: field 'radius': the body has no cross-section (every radius is 0)")
    return Outline(x=x, radius=r, path=path)


@dataclass(frozen=True, eq=False)
class NormalForceDistribution:
    """Normal-force gradient per unit length along the body, linear on each panel.

    Per unit angle of attack and of the reference area: panel ``i`` from ``x_fwd[i]`` to
    ``x_aft[i]`` carries ``dCN_alpha/dx`` going linearly from ``dcn_fwd[i]`` to ``dcn_aft[i]``
    [1/(rad m)]. The force per unit ``Qalpha`` [N per Pa rad] is ``S_ref`` times it.

    Parameters
    ----------
    x_fwd, x_aft : numpy.ndarray
        Panel ends [m from the nose].
    dcn_fwd, dcn_aft : numpy.ndarray
        ``dCN_alpha/dx`` at the panel ends [1/(rad m)].
    """

    x_fwd: np.ndarray
    x_aft: np.ndarray
    dcn_fwd: np.ndarray
    dcn_aft: np.ndarray

    @property
    def panel_cn(self) -> np.ndarray:
        """``CN_alpha`` [1/rad] of each panel (the integral of its intensity)."""
        return 0.5 * (self.dcn_fwd + self.dcn_aft) * (self.x_aft - self.x_fwd)

    @property
    def cn_alpha(self) -> float:
        """Total normal-force gradient ``CN_alpha`` [1/rad]."""
        return float(self.panel_cn.sum())

    @property
    def x_cp(self) -> float:
        """Centre of pressure [m from the nose]: the first moment over the total.

        Raises
        ------
        ZeroDivisionError
            If the total normal force is zero (a body whose base is as narrow as its tip).
        """
        end = float(self.x_aft.max())
        _, mom = self.ahead(end)            # int q (end - s) ds = end CN - int q s ds
        return end - float(mom[0]) / self.cn_alpha

    def ahead(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Normal force ahead of stations ``x`` and its moment about them, exactly.

        Parameters
        ----------
        x : float or array_like
            Stations [m from the nose].

        Returns
        -------
        cn : numpy.ndarray
            ``int_{s < x} dCN_alpha/ds ds`` [1/rad] at each station.
        moment : numpy.ndarray
            ``int_{s < x} dCN_alpha/ds (x - s) ds`` [m/rad] at each station (the bending moment
            of the load ahead of ``x``, per unit ``Qalpha S_ref``).
        """
        x = np.atleast_1d(np.asarray(x, float))
        cn = np.zeros_like(x)
        mom = np.zeros_like(x)
        for a, b, qa, qb in zip(self.x_fwd, self.x_aft, self.dcn_fwd, self.dcn_aft):
            k = (qb - qa) / (b - a)
            w = np.clip(x, a, b) - a          # the part of the panel ahead of x
            X = x - a
            cn += qa * w + k * w**2 / 2
            mom += qa * (X * w - w**2 / 2) + k * (X * w**2 / 2 - w**3 / 3)
        return cn, mom

    def to_pandas(self) -> pd.DataFrame:
        """The panels as a table.

        Returns
        -------
        pandas.DataFrame
            One row per panel: ``x_fwd, x_aft`` [m], ``dcn_fwd, dcn_aft`` [1/(rad m)], ``cn`` [1/rad].
        """
        return pd.DataFrame({"x_fwd": self.x_fwd, "x_aft": self.x_aft, "dcn_fwd": self.dcn_fwd,
                             "dcn_aft": self.dcn_aft, "cn": self.panel_cn})


def slender_body_distribution(outline: Outline, s_ref: float) -> NormalForceDistribution:
    """The slender-body normal-force distribution of an outline, ``(2/S_ref) dS/dx`` per frustum.

    Parameters
    ----------
    outline : Outline
        The body (straight lines between its stations).
    s_ref : float
        Reference area [m^2], > 0.

    Returns
    -------
    NormalForceDistribution
        One panel per frustum of the outline (cylinders carry none but are kept, so the panels
        cover the body).

    Raises
    ------
    ValueError
        If ``s_ref`` is not positive.

    References
    ----------
    Munk (1924), Ward (1949), Barrowman (1967): see the module docstring.
    """
    if not s_ref > 0:
        raise ValueError(f"s_ref must be > 0, got {s_ref!r}")
    x, r = outline.x, outline.radius
    a, b, r1, r2 = x[:-1], x[1:], r[:-1], r[1:]
    slope = (r2 - r1) / (b - a)
    # dS/dx = 2 pi r r' on a frustum: linear in x, from its value at the front to the back
    c = 2.0 / s_ref * 2.0 * math.pi * slope
    return NormalForceDistribution(x_fwd=a.copy(), x_aft=b.copy(), dcn_fwd=c * r1, dcn_aft=c * r2)


def read_normal_force_distribution(folder) -> NormalForceDistribution | None:
    """The mission folder's ``aero_distribution.csv``, or ``None`` when it has none.

    Parameters
    ----------
    folder : str or pathlib.Path
        Mission name or folder.

    Returns
    -------
    NormalForceDistribution or None
        The distribution (SI) as written by :func:`derive_aero_tables`.

    Raises
    ------
    MissionError
        If the file exists but is malformed (one line naming the file and the field).
    """
    path = mission_folder(folder) / DISTRIBUTION_FILE
    if not path.is_file():
        return None
    tab = read_table(path, "aero_distribution")
    xf, xa = np.asarray(tab["x_fwd"]), np.asarray(tab["x_aft"])
    if np.any(xa <= xf):
        k = int(np.argmax(xa <= xf)) + 1
        raise MissionError(f"{path}: field 'x_aft': panel {k} ends at {xa[k - 1]:g} m, not aft of its front "
                           f"{xf[k - 1]:g} m")
    return NormalForceDistribution(x_fwd=xf, x_aft=xa, dcn_fwd=np.asarray(tab["dcn_fwd"]),
                                   dcn_aft=np.asarray(tab["dcn_aft"]))


#: how the bundled tables are regenerated (a user's mission passes its own ``by``)
DERIVE_BY = "vegasim.mission.derive_aero_tables(<mission folder>, mach, ca, ca_source)"


def derive_aero_tables(name_or_path, mach: Sequence[float], ca: Sequence[float], ca_source: str,
                       write: bool = True, by: str | None = None,
                       inputs: Sequence[str] = ("derive_tables.py",)) -> tuple[pd.DataFrame, NormalForceDistribution]:
    """Derive ``aero.csv`` and ``aero_distribution.csv`` of a mission from its ``outline.csv``.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        Mission name or folder (its ``outline.csv`` and ``mission.toml geometry.diameter``, the
        reference diameter).
    mach : sequence of float
        Mach grid of the deck [-], strictly increasing from 0.
    ca : sequence of float
        Axial-force coefficient at those Mach numbers [-] (the outline gives none).
    ca_source : str
        Where ``ca`` comes from (written into the table's header).
    write : bool, optional
        Write both tables into the folder and register them in ``derived.json`` (default True).
    by : str, optional
        The command that regenerates them (recorded; default this function).
    inputs : sequence of str, optional
        Files of the mission folder the ``ca`` values come from (recorded as inputs besides the
        outline and ``geometry.diameter``; default the mission's ``derive_tables.py``).

    Returns
    -------
    deck : pandas.DataFrame
        ``mach``, ``CA``, ``CN_alpha`` [1/rad], ``x_cp`` [m from the nose].
    distribution : NormalForceDistribution
        The normal-force distribution.

    Raises
    ------
    MissionError
        If the outline or ``mission.toml`` is invalid, the Mach grid or ``ca`` malformed, or the
        outline longer than the vehicle (one line naming the file and the field).
    """
    from ._derived import write_derived_csv

    folder = mission_folder(name_or_path)
    _, values, _ = read_mission_toml(folder)
    outline = read_outline(folder / OUTLINE_FILE)
    length = values["geometry"]["length"]
    if outline.x[0] < -1e-9 or outline.x[-1] > length + 1e-9:
        raise MissionError(f"{outline.path}: field 'x': the outline {outline.x[0]:g}-{outline.x[-1]:g} m lies "
                           f"outside the vehicle (0-{length:g} m, mission.toml geometry.length)")
    mach, ca = np.asarray(mach, float), np.asarray(ca, float)
    if mach.ndim != 1 or mach.shape != ca.shape or mach.size < 2 or mach[0] != 0 or np.any(np.diff(mach) <= 0):
        raise MissionError(f"{folder / 'aero.csv'}: field 'mach': the grid must rise strictly from 0, with one CA "
                           f"per Mach number")
    if np.any(ca < 0) or not np.all(np.isfinite(ca)):
        raise MissionError(f"{folder / 'aero.csv'}: field 'CA': must be finite and >= 0")
    d = values["geometry"]["diameter"]
    s_ref = math.pi * d * d / 4
    dist = slender_body_distribution(outline, s_ref)
    cn, xcp = dist.cn_alpha, dist.x_cp
    if not cn > 0:
        raise MissionError(f"{outline.path}: field 'radius': the outline's normal force {cn:g} /rad is not "
                           f"positive (its base is narrower than its nose)")
    deck = pd.DataFrame({"mach": mach, "CA": ca, "CN_alpha": np.full_like(mach, cn), "x_cp": np.full_like(mach, xcp)})
    if write:
        src = f"{OUTLINE_FILE}[x,radius]"
        ins = ("mission.toml[geometry.diameter,geometry.length]", src, *inputs)
        method = ("derived: linear slender-body theory on outline.csv (Munk 1924, Ward 1949; the body terms of "
                  "Barrowman 1967), dCN_alpha/dx = (2/S_ref) dS/dx, the same at every Mach number "
                  "(vegasim.mission.derive_aero_tables; validity in docs/aero.md)")
        title = [
            "Aerodynamic deck versus Mach: axial force, normal-force gradient, centre of pressure.",
            f"Reference area: pi d^2/4 with d = geometry.diameter ({d:g} m). CN_alpha and x_cp from the outline, "
            "CA from the source below.",
        ]
        docs = {"mach": ("-", "Mach grid of the CA source"), "CA": ("-", ca_source),
                "CN_alpha": ("1/rad", method),
                "x_cp": ("m", "derived: first moment of the same distribution over its total (station from the nose)")}
        write_derived_csv(folder / "aero.csv", deck, title, docs, folder, ins, by or DERIVE_BY, float_format="%.6g")
        tdist = dist.to_pandas().drop(columns="cn")
        dtitle = [
            "Normal-force gradient per unit length along the body (per unit angle of attack and of the reference "
            "area), linear on each panel: the loads integrate it (vegasim.structure.unit_bending_moment).",
            f"Panels are the frusta of outline.csv; their sum is aero.csv CN_alpha ({cn:.4f} /rad) and its first "
            f"moment x_cp ({xcp:.3f} m).",
        ]
        ddocs = {"x_fwd": ("m", "outline.csv station at the panel's front"),
                 "x_aft": ("m", "outline.csv station at the panel's back"),
                 "dcn_fwd": ("1/rad/m", "derived: (2/S_ref) dS/dx = (4 pi/S_ref) r dr/dx at the front"),
                 "dcn_aft": ("1/rad/m", "derived: the same at the back")}
        write_derived_csv(folder / DISTRIBUTION_FILE, tdist, dtitle, ddocs, folder, ins, by or DERIVE_BY,
                          float_format="%.8g")
    return deck, dist

"""Free-free bending modes of the stack from a finite-element beam.

The spine of the stack (:class:`~vegasim.structure.Stack`) is meshed with two-node beam elements (lateral
translation ``w`` and section rotation ``theta`` at each node, ``x`` the station from the
nose, aft positive). Each element is a Timoshenko element with its exact static stiffness
``EI/((1+phi) L^3) [12 6L -12 6L; 6L (4+phi)L^2 -6L (2-phi)L^2; ...]``,
``phi = 12 EI/(kGA L^2)``, and the consistent mass (translation and section rotary
inertia) of the same interpolation, integrated by Gauss quadrature; without a shear
modulus (``kGA`` infinite) it is the Hermite cubic Euler-Bernoulli element with its
textbook consistent mass ``m' L/420 [156 22L 54 -13L; ...]`` and rotary inertia
``j/(30 L) [36 3L -36 3L; ...]``. A lumped rigid item of mass ``m``, own inertia ``I`` and
CG offset ``e = x_cg - x_attach`` adds ``[[m, m e], [m e, m e^2 + I]]`` at its attachment
node (the nozzle, locked to the pivot, is one of them). The free-free generalised
eigenproblem ``K phi = omega^2 M phi`` is solved by :func:`scipy.linalg.eigh`, which
returns mass-normalised vectors (``Phi^T M Phi = I``); the two rigid-body modes
(translation, rotation: ``omega = 0``) are dropped.

Output convention (that of the model, ``docs/model.md#conventions``): ``Psi`` is the modal translation
along ``+z`` (``= w``), ``dPsi`` the rotation as a slope ``d/dx`` with ``x`` positive
*towards the nose* (``= -theta``; with shear, the rotation of the section, which the INS
and the thrust line follow), both for unit generalised mass (``Psi`` in kg^-0.5,
``dPsi`` in kg^-0.5/m); the local rotation in the ``psi`` sense is ``-dPsi q``.

Modes are followed in time by the modal assurance criterion (MAC, mass-weighted) from
one time to the next, so ``omega_1`` stays the same physical mode; the sign is fixed at
the first time by ``Psi_ins > 0`` and kept by continuity (``phi_prev^T M phi > 0``).

What the model leaves out (see docs/model.md "Bending model"): the axial preload (thrust
and drag) and follower forces, aerodynamic stiffness and damping, propellant stiffness,
local modes of the items (payload, fairing), the flexible joint's own stiffness (the
nozzle is locked to the pivot).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import scipy.linalg
import threadpoolctl

from ._stack import Stack, load_stack, mass_inputs

__all__ = ["BeamModel", "beam_matrices", "beam_model", "FreeFreeModes", "free_free_modes", "BendingModes",
           "bending_modes", "derive_bending_table", "mac_matrix", "track_modes", "bending_inputs"]



def bending_inputs(stack: Stack) -> tuple[str, ...]:
    """Inputs of the bending table, as recorded in ``derived.json``.

    Parameters
    ----------
    stack : Stack
        The stack description.

    Returns
    -------
    tuple of str
        Input specifications (:func:`vegasim.mission.record`): the mission fields, the stack
        columns the beam reads (``EI``, ``G`` when given), the items and the thrust table.
    """
    cols = ["name", "group", "x_fwd", "x_aft", "m_struct", "m_fill", "radius", "thickness", "E"]
    cols += [c for c in ("EI", "G", "wall", "wall_mass", "wall_density", "core_depth", "core_density")
             if c in stack.stack_columns]
    structure = ["grain_x_fwd", "grain_x_aft", "grain_outer_radius", "grain_density", "element_length"]
    structure += [f"zeta_{i + 1}" for i in range(stack.n_modes)]
    fields = ",".join(["mass", "mission.propellant", "nozzle", "geometry.x_pvp", "ins.x_ins", "propulsion.burn_time"]
                      + [f"structure.{k}" for k in structure])
    return (f"mission.toml[{fields}]",
            f"{stack.stack_file}[{','.join(cols)}]", mass_inputs(stack)[2], stack.thrust_file)

_N_EXTRA = 3  # flexible modes computed beyond those kept, for the tracking


_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(4)  # exact for the degree-6 mass integrands


def _k_elem(EI: float, L: float, phi: float = 0.0) -> np.ndarray:
    """Exact stiffness of a uniform Timoshenko element, ``phi = 12 EI/(kGA L^2)``
    (``phi = 0``: the Euler-Bernoulli element)."""
    return EI / ((1 + phi) * L**3) * np.array([[12, 6 * L, -12, 6 * L],
                                               [6 * L, (4 + phi) * L * L, -6 * L, (2 - phi) * L * L],
                                               [-12, -6 * L, 12, -6 * L],
                                               [6 * L, (2 - phi) * L * L, -6 * L, (4 + phi) * L * L]])


def _shape_functions(xi: np.ndarray, L: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interpolation of the translation ``N`` and the section rotation ``R`` of a Timoshenko
    element (Friedman and Kosmatka 1993: the homogeneous static solution, so rigid motions are
    exact); ``phi = 0`` gives the Hermite cubics and their derivatives. Shapes ``(n_el, n_xi, 4)``."""
    xi = xi[None, :]
    L, phi = L[:, None], phi[:, None]
    c = 1.0 / (1.0 + phi)
    N = np.stack([c * (2 * xi**3 - 3 * xi**2 - phi * xi + 1 + phi),
                  c * L * (xi**3 - (2 + phi / 2) * xi**2 + (1 + phi / 2) * xi),
                  c * (-2 * xi**3 + 3 * xi**2 + phi * xi),
                  c * L * (xi**3 - (1 - phi / 2) * xi**2 - (phi / 2) * xi)], axis=-1)
    R = np.stack([c * 6 / L * (xi**2 - xi),
                  c * (3 * xi**2 - (4 + phi) * xi + 1 + phi),
                  -c * 6 / L * (xi**2 - xi),
                  c * (3 * xi**2 - (2 - phi) * xi)], axis=-1)
    return N, R


def _m_elems(m: np.ndarray, j: np.ndarray, L: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Consistent mass ``int (m' N^T N + j R^T R) dx`` of every element, ``(n_el, 4, 4)``."""
    xi = 0.5 * (_GAUSS_X + 1.0)
    wq = 0.5 * _GAUSS_W
    N, R = _shape_functions(xi, L, phi)
    mt = np.einsum("q,eqa,eqb->eab", wq, N, N)
    mr = np.einsum("q,eqa,eqb->eab", wq, R, R)
    return (m * L)[:, None, None] * mt + (j * L)[:, None, None] * mr


def beam_matrices(x, EI, m, j=None, lumped=(), kGA=None) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness and mass matrices of a free-free beam.

    Timoshenko elements (exact static stiffness, consistent mass from the same
    interpolation); ``kGA = None`` (or infinite) is the shear-rigid limit, the Hermite
    cubic Euler-Bernoulli element with its classical consistent mass
    ``m' L/420 [156 22L 54 -13L; ...]`` and rotary inertia ``j/(30 L) [36 3L -36 3L; ...]``.

    Parameters
    ----------
    x : array_like
        Node stations (n,), strictly increasing [m].
    EI : array_like
        Bending stiffness per element (n-1,) [N m^2], > 0 (a scalar is broadcast).
    m : array_like
        Mass per unit length per element (n-1,) [kg/m], > 0.
    j : array_like, optional
        Section rotary inertia per unit length per element (n-1,) [kg m]; ``None`` = 0.
    lumped : iterable of tuple, optional
        ``(node index, mass [kg], offset e [m], own inertia [kg m^2])``: a rigid item whose CG
        is ``e`` aft of the node.
    kGA : array_like, optional
        Shear stiffness per element (n-1,) [N] (shear coefficient times shear modulus times
        area); ``None`` = rigid in shear.

    Returns
    -------
    K : numpy.ndarray
        Stiffness matrix (2n, 2n) [SI], DOFs ordered ``w_0, theta_0, w_1, theta_1, ...`` with
        ``theta`` the rotation of the section (``dw/dx`` without shear).
    M : numpy.ndarray
        Mass matrix (2n, 2n) [SI], same DOFs.

    Raises
    ------
    ValueError
        If ``x`` is not strictly increasing, or ``EI`` or ``kGA`` is not positive on every
        element.

    References
    ----------
    Z. Friedman, J. B. Kosmatka, "An improved two-node Timoshenko beam finite element",
    Computers & Structures 47 (1993) (the interpolation of the consistent mass).
    """
    x = np.asarray(x, float)
    n = len(x)
    L = np.diff(x)
    if np.any(L <= 0):
        raise ValueError("beam_matrices: node stations x must be strictly increasing")
    EI = np.broadcast_to(np.asarray(EI, float), L.shape)
    m = np.broadcast_to(np.asarray(m, float), L.shape)
    j = np.zeros_like(L) if j is None else np.broadcast_to(np.asarray(j, float), L.shape)
    if np.any(EI <= 0):
        raise ValueError("beam_matrices: EI must be > 0 on every element")
    if kGA is None:
        phi = np.zeros_like(L)
    else:
        kGA = np.broadcast_to(np.asarray(kGA, float), L.shape)
        if np.any(kGA <= 0):
            raise ValueError("beam_matrices: kGA must be > 0 (or inf) on every element")
        phi = 12 * EI / (kGA * L**2)
    Me = _m_elems(m, j, L, phi)
    K = np.zeros((2 * n, 2 * n))
    M = np.zeros((2 * n, 2 * n))
    for e in range(n - 1):
        sl = slice(2 * e, 2 * e + 4)
        K[sl, sl] += _k_elem(EI[e], L[e], phi[e])
        M[sl, sl] += Me[e]
    for node, mass, off, inertia in lumped:
        i = 2 * int(node)
        M[i:i + 2, i:i + 2] += np.array([[mass, mass * off], [mass * off, mass * off * off + inertia]])
    return K, M


@dataclass(frozen=True, eq=False)
class BeamModel:
    """An assembled beam: node stations ``x`` [m from the nose], ``K``, ``M`` (SI), the
    per-element properties (``kGA`` None: rigid in shear) and the lumped items
    (``(node, mass, offset, inertia)``).

    Built by :func:`beam_model`.

    Parameters
    ----------
    x : numpy.ndarray
        Node stations (n,) [m from the nose].
    K : numpy.ndarray
        Stiffness matrix (2n, 2n) (:func:`beam_matrices`).
    M : numpy.ndarray
        Mass matrix (2n, 2n).
    EI : numpy.ndarray
        Bending stiffness per element [N m^2].
    m : numpy.ndarray
        Mass per unit length per element [kg/m].
    j : numpy.ndarray
        Section rotary inertia per unit length per element [kg m].
    lumped : tuple, optional
        The rigid items ``(node, mass [kg], offset [m], inertia [kg m^2])``.
    kGA : numpy.ndarray or None, optional
        Shear stiffness per element [N]; ``None``: rigid in shear.
    """

    x: np.ndarray
    K: np.ndarray
    M: np.ndarray
    EI: np.ndarray
    m: np.ndarray
    j: np.ndarray
    lumped: tuple = ()
    kGA: np.ndarray | None = None

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return len(self.x)

    @property
    def n_flexible(self) -> int:
        """Number of flexible modes the mesh has (DOFs minus the two rigid-body modes)."""
        return 2 * self.n_nodes - 2

    def node(self, station: float) -> int:
        """Index of the node at ``station`` (every station of interest is a node).

        Parameters
        ----------
        station : float
            Station [m from the nose].

        Returns
        -------
        int
            The node index.

        Raises
        ------
        ValueError
            If no node lies within 1e-9 m of ``station``.
        """
        i = int(np.argmin(np.abs(self.x - station)))
        if abs(self.x[i] - station) > 1e-9:
            raise ValueError(f"station {station:g} m is not a node of the mesh")
        return i

    def rigid_modes(self, x_ref: float = 0.0) -> np.ndarray:
        """The two rigid-body vectors: translation ``w = 1`` and rotation ``w = x - x_ref, theta = 1``.

        Parameters
        ----------
        x_ref : float, optional
            Station of the rotation's centre [m from the nose] (default 0).

        Returns
        -------
        numpy.ndarray
            (2n, 2): translation, rotation, in the beam's DOFs (not mass-normalised).
        """
        r = np.zeros((2 * self.n_nodes, 2))
        r[0::2, 0] = 1.0
        r[0::2, 1] = self.x - x_ref
        r[1::2, 1] = 1.0
        return r


def _mesh(stack: Stack, element_length: float) -> np.ndarray:
    brk = {s.x_fwd for s in stack.segments} | {stack.x_aft, stack.grain.x_fwd, stack.grain.x_aft,
                                               stack.x_pvp, stack.x_ins} | {it.x_attach for it in stack.items}
    brk = np.array(sorted(brk))
    brk = brk[np.concatenate([[True], np.diff(brk) > 1e-9])]
    nodes = [brk[0]]
    for a, b in zip(brk[:-1], brk[1:]):
        k = max(1, int(math.ceil((b - a) / element_length - 1e-9)))
        nodes.extend(a + (b - a) * np.arange(1, k + 1) / k)
    return np.array(nodes)


def beam_model(stack: Stack, t: float, element_length: float | None = None) -> BeamModel:
    """The stack's beam at time ``t`` [s] (grain mass from the burn).

    Nodes at every segment end, grain end, item attachment, the pivot and the INS, and elements
    at most ``element_length`` long between them.

    Parameters
    ----------
    stack : Stack
        The stack description.
    t : float
        Time from ignition [s].
    element_length : float, optional
        Largest element [m] (default: ``mission.toml structure.element_length``).

    Returns
    -------
    BeamModel
        The assembled beam (Timoshenko elements where the stack gives ``G``).

    Raises
    ------
    ValueError
        If ``element_length`` is not positive.
    """
    h = stack.element_length if element_length is None else float(element_length)
    if not h > 0:
        raise ValueError(f"element_length = {h}: must be > 0")
    x = _mesh(stack, h)
    mid = 0.5 * (x[:-1] + x[1:])
    EI = np.empty(len(mid))
    m = np.empty(len(mid))
    j = np.empty(len(mid))
    kGA = np.empty(len(mid))
    for s in stack.segments:
        sel = (mid >= s.x_fwd) & (mid <= s.x_aft)
        EI[sel] = s.EI
        m[sel] = s.mass / s.length
        j[sel] = s.rotary_inertia
        kGA[sel] = s.kGA
    g = stack.grain
    mg = float(stack.grain_mass(t))
    sel = (mid >= g.x_fwd) & (mid <= g.x_aft)
    m[sel] += mg / g.length
    j[sel] += float(g.rotary_inertia(mg))
    lumped = []
    for it in stack.items:
        node = int(np.argmin(np.abs(x - it.x_attach)))
        lumped.append((node, it.mass, it.x_cg - it.x_attach, it.I_cg))
    shear = None if np.all(np.isinf(kGA)) else kGA
    K, M = beam_matrices(x, EI, m, j, lumped, kGA=shear)
    return BeamModel(x=x, K=K, M=M, EI=EI, m=m, j=j, lumped=tuple(lumped), kGA=shear)


@dataclass(frozen=True, eq=False)
class FreeFreeModes:
    """Flexible free-free modes of a beam: ``omega`` (k,) [rad/s] and mass-normalised
    ``shapes`` (2n, k) in FE DOFs (``w, theta`` per node, ``theta`` the section rotation, ``dw/dx``
    with ``x`` aft-positive in the shear-rigid limit).

    Built by :func:`free_free_modes`.

    Parameters
    ----------
    beam : BeamModel
        The beam.
    omega : numpy.ndarray
        Natural frequencies (k,) [rad/s], increasing.
    shapes : numpy.ndarray
        Mass-normalised shapes (2n, k) (``Phi^T M Phi = I``).
    rigid_omega : numpy.ndarray, optional
        The rigid pair's ``sqrt|omega^2|`` [rad/s] (round-off, for checks).
    """

    beam: BeamModel
    omega: np.ndarray
    shapes: np.ndarray
    rigid_omega: np.ndarray = field(default=None)

    def psi(self, station: float) -> np.ndarray:
        """Modal translations ``Psi`` along ``+z`` at a node station.

        Parameters
        ----------
        station : float
            A node station [m from the nose].

        Returns
        -------
        numpy.ndarray
            ``Psi`` (k,) [kg^-0.5].

        Raises
        ------
        ValueError
            If ``station`` is not a node.
        """
        return self.shapes[2 * self.beam.node(station)]

    def dpsi(self, station: float) -> np.ndarray:
        """Modal slopes ``dPsi`` = d/dx with x positive towards the nose, at a node station.

        Parameters
        ----------
        station : float
            A node station [m from the nose].

        Returns
        -------
        numpy.ndarray
            ``dPsi`` (k,) [kg^-0.5/m] (minus the section rotation of the FE DOFs).

        Raises
        ------
        ValueError
            If ``station`` is not a node.
        """
        return -self.shapes[2 * self.beam.node(station) + 1]


def free_free_modes(beam: BeamModel, n_modes: int) -> FreeFreeModes:
    """The ``n_modes`` lowest flexible modes of a free-free beam (rigid pair removed).

    Solved by :func:`scipy.linalg.eigh` on one thread, so that a derived table comes out
    byte-identical when its inputs have not changed.

    Parameters
    ----------
    beam : BeamModel
        The beam.
    n_modes : int
        Number of flexible modes, >= 1.

    Returns
    -------
    FreeFreeModes
        Frequencies and mass-normalised shapes.

    Raises
    ------
    ValueError
        If ``n_modes`` is below 1 or exceeds the flexible modes the mesh has
        (``2 nodes - 2``), naming the argument.
    RuntimeError
        If the two lowest eigenvalues are not a rigid-body pair (a constrained beam).
    """
    n_modes = int(n_modes)
    if n_modes < 1:
        raise ValueError(f"n_modes = {n_modes}: must be >= 1")
    if n_modes > beam.n_flexible:
        raise ValueError(f"n_modes = {n_modes}: the mesh ({beam.n_nodes} nodes) has only {beam.n_flexible} "
                         f"flexible modes; refine element_length")
    # single-threaded LAPACK/BLAS: a threaded reduction sums in an order that varies from run to
    # run, and a derived table must come out byte-identical when its inputs have not changed
    with threadpoolctl.threadpool_limits(1):
        w2, phi = scipy.linalg.eigh(beam.K, beam.M, subset_by_index=[0, n_modes + 1])
    # the two lowest are the rigid-body pair: zero up to round-off relative to the flexible scale
    if not w2[1] < 1e-6 * max(abs(w2[2]), 1e-300):
        raise RuntimeError(f"free_free_modes: no rigid-body pair (omega^2 = {w2[:3]}); the beam is constrained")
    return FreeFreeModes(beam=beam, omega=np.sqrt(np.maximum(w2[2:], 0.0)), shapes=phi[:, 2:],
                         rigid_omega=np.sqrt(np.abs(w2[:2])))


def mac_matrix(a: np.ndarray, b: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Mass-weighted modal assurance criterion between the columns of ``a`` and ``b``.

    ``MAC_ij = (a_i^T M b_j)^2 / ((a_i^T M a_i)(b_j^T M b_j))``.

    Parameters
    ----------
    a : numpy.ndarray
        Shapes (2n, k).
    b : numpy.ndarray
        Shapes (2n, p).
    M : numpy.ndarray
        Mass matrix (2n, 2n).

    Returns
    -------
    numpy.ndarray
        (k, p), each in [0, 1] (1: the same shape up to scale).
    """
    ab = a.T @ M @ b
    aa = np.einsum("ik,ij,jk->k", a, M, a)
    bb = np.einsum("ik,ij,jk->k", b, M, b)
    return ab**2 / np.outer(aa, bb)


def track_modes(prev: np.ndarray, phi: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Match the modes ``prev`` (2n, k) of the previous time among the candidates ``phi``
    (2n, p >= k) of the current one.

    The assignment maximises the summed mass-weighted MAC (Hungarian algorithm,
    :func:`scipy.optimize.linear_sum_assignment`); each matched vector takes the sign
    that makes ``prev_i^T M phi_i > 0``.

    Parameters
    ----------
    prev : numpy.ndarray
        The previous time's shapes (2n, k).
    phi : numpy.ndarray
        The candidates (2n, p), p >= k.
    M : numpy.ndarray
        The current mass matrix (2n, 2n).

    Returns
    -------
    order : numpy.ndarray
        (k,) candidate index matched to each previous mode.
    shapes : numpy.ndarray
        (2n, k) the matched, sign-aligned candidates.
    mac_min : float
        The smallest MAC of the matches (1 = identical shapes).
    """
    from scipy.optimize import linear_sum_assignment

    mac = mac_matrix(prev, phi, M)
    rows, cols = linear_sum_assignment(-mac)
    order = cols[np.argsort(rows)]
    k = prev.shape[1]
    sel = phi[:, order].copy()
    sgn = np.sign(np.einsum("ik,ij,jk->k", prev, M, sel))
    sel *= np.where(sgn == 0, 1.0, sgn)
    return order, sel, float(mac[np.arange(k), order].min())


@dataclass(frozen=True, eq=False)
class BendingModes:
    """Bending data versus time (the columns of ``bending.csv``), SI units.

    Built by :func:`bending_modes`.

    Parameters
    ----------
    t : numpy.ndarray
        Times (n_t,) [s].
    omega : numpy.ndarray
        Natural frequencies (n_t, k) [rad/s].
    zeta : numpy.ndarray
        Damping ratios (k,) [-].
    psi_pvp : numpy.ndarray
        Modal translations at the pivot (n_t, k) [kg^-0.5].
    dpsi_pvp : numpy.ndarray
        Modal slopes at the pivot (n_t, k) [kg^-0.5/m].
    psi_ins : numpy.ndarray
        Modal translations at the INS (n_t, k) [kg^-0.5].
    dpsi_ins : numpy.ndarray
        Modal slopes at the INS (n_t, k) [kg^-0.5/m].
    mac_min : numpy.ndarray
        (n_t,) the smallest MAC of the tracking step into each time (1 at the first time).
    n_elements : int
        Number of beam elements of the mesh.
    """

    t: np.ndarray
    omega: np.ndarray
    zeta: np.ndarray
    psi_pvp: np.ndarray
    dpsi_pvp: np.ndarray
    psi_ins: np.ndarray
    dpsi_ins: np.ndarray
    mac_min: np.ndarray
    n_elements: int

    @property
    def n_modes(self) -> int:
        """Number of modes ``k``."""
        return self.omega.shape[1]

    def to_pandas(self) -> pd.DataFrame:
        """The table in ``bending.csv`` column order.

        Returns
        -------
        pandas.DataFrame
            ``t`` [s], then per mode ``omega_i`` [rad/s], ``zeta_i``, ``psi_pvp_i``,
            ``dpsi_pvp_i``, ``psi_ins_i``, ``dpsi_ins_i`` (kg^-0.5, kg^-0.5/m).
        """
        cols = {"t": self.t}
        for i in range(self.n_modes):
            cols[f"omega_{i + 1}"] = self.omega[:, i]
            cols[f"zeta_{i + 1}"] = np.full(len(self.t), self.zeta[i])
            cols[f"psi_pvp_{i + 1}"] = self.psi_pvp[:, i]
            cols[f"dpsi_pvp_{i + 1}"] = self.dpsi_pvp[:, i]
            cols[f"psi_ins_{i + 1}"] = self.psi_ins[:, i]
            cols[f"dpsi_ins_{i + 1}"] = self.dpsi_ins[:, i]
        return pd.DataFrame(cols)


def bending_modes(stack: Stack, t=None, n_modes: int | None = None, element_length: float | None = None,
                  progress: bool = False) -> BendingModes:
    """Free-free modes of the stack at each time, tracked, at the pivot and the INS.

    Parameters
    ----------
    stack : Stack
        The stack description (:func:`~vegasim.structure.load_stack`).
    t : array_like, optional
        Times from ignition [s] (default: the 1 s grid over the burn); increasing.
    n_modes : int, optional
        Modes kept (default: one per ``zeta_k`` of ``mission.toml [structure]``).
    element_length : float, optional
        Largest element [m] (default: ``structure.element_length``).
    progress : bool, optional
        Show a tqdm progress bar (default False).

    Returns
    -------
    BendingModes
        The tracked modes at the pivot and the INS.

    Raises
    ------
    ValueError
        If ``n_modes`` is below 1, exceeds the damping values of ``mission.toml [structure]``
        or the flexible modes of the mesh.
    """
    from tqdm.auto import tqdm

    t = stack.time_grid() if t is None else np.atleast_1d(np.asarray(t, float))
    k = stack.n_modes if n_modes is None else int(n_modes)
    if k < 1:
        raise ValueError(f"n_modes = {k}: must be >= 1")
    if k > stack.n_modes:
        raise ValueError(f"n_modes = {k}: mission.toml [structure] gives the damping of {stack.n_modes} modes "
                         f"(zeta_1..zeta_{stack.n_modes})")
    nt = len(t)
    out = {c: np.empty((nt, k)) for c in ("omega", "psi_pvp", "dpsi_pvp", "psi_ins", "dpsi_ins")}
    mac_min = np.ones(nt)
    prev = None
    n_el = 0
    for it, tk in enumerate(tqdm(t, desc="bending modes", disable=not progress)):
        beam = beam_model(stack, tk, element_length)
        n_el = beam.n_nodes - 1
        if k > beam.n_flexible:
            raise ValueError(f"n_modes = {k}: the mesh ({beam.n_nodes} nodes) has only {beam.n_flexible} flexible "
                             f"modes; refine structure.element_length")
        extra = min(k + _N_EXTRA, beam.n_flexible)
        modes = free_free_modes(beam, extra)
        phi, om = modes.shapes, modes.omega
        if prev is None:
            order = np.arange(k)
            sel = phi[:, order].copy()
            i_ins = 2 * beam.node(stack.x_ins)
            for c in range(k):
                # sign: Psi_ins > 0 (the forward-end translation if the INS sits on a node of the mode)
                s = sel[i_ins, c] if abs(sel[i_ins, c]) > 1e-3 * np.abs(sel[0::2, c]).max() else sel[0, c]
                if s < 0:
                    sel[:, c] *= -1
        else:
            order, sel, mac_min[it] = track_modes(prev, phi, beam.M)
        prev = sel
        out["omega"][it] = om[order]
        i_p, i_i = beam.node(stack.x_pvp), beam.node(stack.x_ins)
        out["psi_pvp"][it] = sel[2 * i_p]
        out["dpsi_pvp"][it] = -sel[2 * i_p + 1]
        out["psi_ins"][it] = sel[2 * i_i]
        out["dpsi_ins"][it] = -sel[2 * i_i + 1]
    return BendingModes(t=t, zeta=np.array(stack.damping[:k]), mac_min=mac_min, n_elements=n_el, **out)


def derive_bending_table(name_or_path, write: bool = True, progress: bool = False,
                         by: str | None = None) -> pd.DataFrame:
    """Derive ``bending.csv`` from the mission's stack description.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        Mission name or folder (``stack.csv``, ``stack_items.csv``, ``mission.toml
        [structure]`` and ``thrust.csv`` must exist; the derived tables need not).
    write : bool, optional
        Write ``bending.csv`` into the mission folder and register it in ``derived.json``
        (:func:`vegasim.mission.check_derived`: ``vega mission`` then refuses it once an input
        changes); default True.
    progress : bool, optional
        Show a progress bar (default False).
    by : str, optional
        The command that regenerates it, recorded (default: this function).

    Returns
    -------
    pandas.DataFrame
        The columns of ``bending.csv`` (SI).

    Raises
    ------
    MissionError
        If the stack description is invalid (:func:`~vegasim.structure.load_stack`).
    RuntimeError
        If the mode tracking is ambiguous (a MAC below 0.8 between two times).
    """
    from ..mission import write_derived_csv

    stack = load_stack(name_or_path)
    res = bending_modes(stack, progress=progress)
    if res.mac_min.min() < 0.8:
        i = int(np.argmin(res.mac_min))
        raise RuntimeError(f"derive_bending_table: mode tracking ambiguous at t = {res.t[i]:g} s "
                           f"(MAC {res.mac_min[i]:.2f}); refine the time grid")
    df = res.to_pandas()
    if write:
        k = res.n_modes
        shear = any(math.isfinite(sg.kGA) for sg in stack.segments)
        kind = "Timoshenko (shear moduli G of stack.csv)" if shear else "Hermite cubic Euler-Bernoulli"
        zs = ", ".join(f"zeta_{i + 1} = {z:g}" for i, z in enumerate(res.zeta))
        title = [
            "Bending modes versus time: natural frequency, damping, modal translation psi and rotation dpsi at the "
            "PVP and the INS.",
            "Modes are mass-normalised (unit generalised mass): q_i is in kg^0.5 m, psi in kg^-0.5, dpsi in "
            "kg^-0.5/m. Slopes are d/dx with x positive towards the nose.",
            f"derived: FE beam (vegasim.bending): free-free beam, {kind} elements with section rotary "
            f"inertia, {res.n_elements} elements over the spine {stack.x_fwd:g}-{stack.x_aft:g} m of stack.csv, "
            f"items of stack_items.csv as rigid masses (the nozzle locked to the pivot at x_pvp = {stack.x_pvp:g} m), "
            f"the grain (mass.{stack.propellant}) burning from the bore; scipy.linalg.eigh at each time, rigid pair "
            "removed, modes tracked "
            f"by MAC (sign: psi_ins > 0 at t = 0, then continuity); {k} modes kept",
        ]
        docs = {
            "t": ("s", "derived: 1 s grid over the burn time"),
            "omega_*": ("rad/s", "derived: FE beam, see above (stiffness and mass estimates in stack.csv, "
                        "stack_items.csv)"),
            "zeta_*": ("-", f"mission.toml [structure] ({zs}): see its sources"),
            "psi_pvp_*, psi_ins_*": ("kg^-0.5", f"derived: FE beam mode translation at the PVP (x = {stack.x_pvp:g} m) "
                                     f"and the INS (x = {stack.x_ins:g} m)"),
            "dpsi_pvp_*, dpsi_ins_*": ("kg^-0.5/m", "derived: FE beam mode rotation at the PVP and the INS as a slope "
                                       "d/dx towards the nose (minus the FE section rotation along the aft-positive "
                                       "stations)"),
        }
        write_derived_csv(stack.folder / "bending.csv", df, title, docs, stack.folder, bending_inputs(stack),
                          by or DERIVE_BY, float_format="%.8g")
    return df


#: how the bundled tables are regenerated (a user's mission passes its own ``by``)
DERIVE_BY = "vegasim.structure.derive_bending_table(<mission folder>)"

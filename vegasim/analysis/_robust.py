"""Robust stability of the TVC loop by the structured singular value (paper Sec. 4.2.3, Fig. 18).

The closed loop of the uncertain launcher, delay (Pade) and actuator with a fixed control law
(:func:`vegasim.analysis.uncertain_loop`, closed by ``u = -y`` in the negative-feedback convention of
:func:`vegasim.analysis.open_loop`) is ``Fu(M_cl(s), Delta)``; by the small-gain theorem for structured
perturbations it is stable for every ``Delta`` in the unit box iff it is nominally stable and
``mu_Delta(M(j w)) < 1`` at every frequency (eq. 36-37), ``M = M_cl,11`` the map ``w -> z`` of the
``Delta`` channels.

Block structure: one real repeated scalar per flag (Table 1, ``tau``, ``TVC``: ``[-r, 0]`` rows as
:func:`synthesis.mussv` takes them) and, as the paper does, a **1 % complex regularisation** on
the TVC parameter: ``delta_TVC -> delta_TVC + 0.01 c`` with ``c`` a complex repeated scalar
(``[r, 0]``), realised by duplicating the TVC channels (``z_c = z_TVC``, ``w_TVC += 0.01 w_c``).
Purely real mu is discontinuous in ``M``; the small complex part makes it continuous and the
bounds computable, at the price of a slightly conservative (larger) mu.

Worst case: the perturbation behind the peak lower bound makes ``I - M(j w) Delta`` singular,
i.e. puts a closed-loop pole at ``j w``. Its real blocks give flag values; :meth:`RobustStability-
Model.stability_boundary` then scales that direction (without the complex part, which is no
physical flag) to the exact boundary -- the smallest scale at which a closed-loop eigenvalue
reaches the imaginary axis -- so that the case is a marginally stable linear worst case, ready
to be flown by ``vega simulate --delta``.

What the numbers are: the upper bound at each grid frequency is certified by its scalings (a true
upper bound of the regularised mu there); the lower bound is achieved by a perturbation (a true
lower bound); between grid frequencies nothing is bounded, and the lower-bound search can stop in
a local optimum, so a gap between the two says the lower bound may be low, not that mu is unknown
beyond it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np
import pandas as pd

from synthesis.lft import UncertainStateSpace, close_loop

from ..controller import ControllerPoint
from ..mission import Mission
from ._uncertain_loop import LOOP_BLOCKS, uncertain_loop

__all__ = ["RobustStabilityModel", "robust_stability_model", "REGULARISATION", "RobustStabilityResult",
           "robust_stability", "worst_case_from_delta", "mu_grid"]

#: size of the complex regularisation on the TVC parameter (paper: 1 %)
REGULARISATION = 0.01


@dataclass(frozen=True)
class RobustStabilityModel:
    """The mu-analysis interconnection of one design point; :func:`robust_stability_model` makes it.

    Parameters
    ----------
    t : float
        Design time [s].
    loop : synthesis.lft.UncertainStateSpace
        The uncertain open loop ``L`` (Pade delay), blocks in :data:`LOOP_BLOCKS` order.
    closed : synthesis.lft.UncertainStateSpace
        ``L`` closed by ``u = -y + r`` (inputs ``[w; r]``, outputs ``[z; y]``).
    M : control.StateSpace
        ``w -> z`` with the regularisation channels appended last (channels balanced by powers
        of 2, which leaves mu unchanged).
    blocks : tuple of tuple
        ``(name, repetitions, "real" | "complex")`` in the order of ``M``'s channels; the
        complex block is named ``"<flag>~"``.
    regularisation : float
        Size of the complex part (0: none).
    """

    t: float
    loop: UncertainStateSpace
    closed: UncertainStateSpace
    M: control.StateSpace
    blocks: tuple[tuple[str, int, str], ...]
    regularisation: float

    @property
    def blk(self) -> np.ndarray:
        """The block structure as MATLAB ``mussv`` rows.

        Returns
        -------
        numpy.ndarray
            ``(n_blocks, 2)`` integers: ``[-r, 0]`` real repeated, ``[r, 0]`` complex repeated.
        """
        return np.array([[-r, 0] if kind == "real" else [r, 0] for _, r, kind in self.blocks], dtype=int)

    @property
    def flags(self) -> tuple[str, ...]:
        """The real blocks' names: the uncertainty flags of the loop.

        Returns
        -------
        tuple of str
            The flags in channel order (the complex regularisation block left out).
        """
        return tuple(b for b, _, kind in self.blocks if kind == "real")

    def nominally_stable(self, tol: float = 1e-9) -> bool:
        """Whether the nominal closed loop is stable.

        Parameters
        ----------
        tol : float
            Stability threshold [1/s].

        Returns
        -------
        bool
            True when every eigenvalue of the nominal closed loop has ``Re < -tol``.
        """
        return bool(np.all(np.linalg.eigvals(np.asarray(self.M.A, float)).real < -tol))

    def frequency_response(self, omega) -> np.ndarray:
        """The frequency response ``M(j w)``.

        Parameters
        ----------
        omega : float or array_like
            Frequencies [rad/s].

        Returns
        -------
        numpy.ndarray
            Complex array ``(n_omega, nw, nw)``.
        """
        from synthesis._freq import freq_resp_matrices, ss_matrices

        return freq_resp_matrices(*ss_matrices(self.M), np.atleast_1d(np.asarray(omega, dtype=float)))

    def delta_matrix(self, values: dict) -> np.ndarray:
        """The structured ``Delta = diag(delta_i I_ri)`` for given block values.

        Parameters
        ----------
        values : dict
            ``{block name: value}`` (a complex block by its name ``"<flag>~"``); missing blocks 0.

        Returns
        -------
        numpy.ndarray
            Complex diagonal matrix ``(nw, nw)`` in the order of ``M``'s channels.
        """
        return np.diag(np.concatenate([np.full(r, complex(values.get(b, 0.0))) for b, r, _ in self.blocks]))

    def block_values(self, Delta: np.ndarray) -> dict[str, complex]:
        """The scalar of each repeated block of a structured ``Delta``.

        Parameters
        ----------
        Delta : numpy.ndarray
            ``(nw, nw)`` matrix with the block structure of :attr:`blocks` on its diagonal.

        Returns
        -------
        dict
            ``{block name: complex}``: the mean of each block's diagonal entries.
        """
        d = np.diag(np.asarray(Delta))
        out, k = {}, 0
        for b, r, _ in self.blocks:
            out[b] = complex(np.mean(d[k:k + r]))
            k += r
        return out

    def closed_loop_poles(self, delta: dict) -> np.ndarray:
        """Closed-loop eigenvalues at given flag values, through the LFT.

        Parameters
        ----------
        delta : dict
            ``{flag: value}`` (real; flags not in the loop are ignored, missing ones are 0).

        Returns
        -------
        numpy.ndarray
            Complex eigenvalues [1/s].
        """
        cl = self.closed.evaluate({k: v for k, v in delta.items() if k in self.closed.params})
        return np.linalg.eigvals(np.asarray(cl.A, float))

    def stability_boundary(self, direction: dict, alpha_max: float = 64.0, rtol: float = 1e-10) -> float:
        """Smallest scale ``alpha > 0`` of a flag direction that puts a closed-loop eigenvalue on the axis.

        Parameters
        ----------
        direction : dict
            ``{flag: value}``, the direction in flag space (flags not in the loop are ignored).
        alpha_max : float
            Largest scale searched.
        rtol : float
            Relative tolerance of the bisection on ``alpha``.

        Returns
        -------
        float
            ``alpha`` (the closed loop at ``alpha * direction`` is marginally stable), or ``inf``
            if it stays stable up to ``alpha_max``.

        Raises
        ------
        ValueError
            The nominal closed loop is unstable.

        Notes
        -----
        A scan in steps of 2 % of the running scale (0.02 steps below 1) finds the first unstable
        ``alpha``; bisection then brackets the crossing to ``rtol`` relative. The first crossing
        along the direction, up to the scan's resolution: a stable window narrower than one scan
        step can be stepped over.
        """
        d = {k: float(v) for k, v in direction.items() if k in self.closed.params}

        def growth(a: float) -> float:
            return float(np.max(self.closed_loop_poles({k: a * v for k, v in d.items()}).real))

        if growth(0.0) >= 0.0:
            raise ValueError(f"t = {self.t:g} s: the nominal closed loop is unstable (no stability boundary)")
        lo, a = 0.0, 0.02
        while a <= alpha_max:
            if growth(a) >= 0.0:
                break
            lo, a = a, a * 1.02 if a >= 1.0 else a + 0.02
        else:
            return math.inf
        hi = a
        while hi - lo > rtol * hi:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if growth(mid) < 0.0 else (lo, mid)
        return 0.5 * (lo + hi)


def robust_stability_model(mission: Mission, t: float, point: ControllerPoint, modes: int = 2,
                           regularisation: float = REGULARISATION, regularise: str = "TVC") -> RobustStabilityModel:
    """The mu-analysis interconnection at time ``t`` for the control law ``point`` (module docstring).

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Design time [s].
    point : vegasim.controller.ControllerPoint
        The control law.
    modes : int
        Number of bending modes in the launcher model.
    regularisation : float
        Size of the complex part added to the flag ``regularise``, in [0, 1) (0: purely real mu).
    regularise : str
        The block that gets the complex part (the paper: ``"TVC"``).

    Returns
    -------
    RobustStabilityModel
        The interconnection ``M`` (Pade delay) and its block structure.

    Raises
    ------
    ValueError
        ``regularisation`` outside [0, 1), or ``regularise`` is not a block of the loop.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Sec. 4.2.3, eq. 36-37 (1 % complex part on a
    TVC parameter).
    """
    if not 0.0 <= regularisation < 1.0:
        raise ValueError(f"regularisation must be in [0, 1), got {regularisation}")
    L = uncertain_loop(mission, t, point, modes, delay="pade")
    cl = close_loop(L, -1.0)
    A, Bw, _, Cz, _, Dzw, _, _, _ = cl._parts()
    blocks = [(b, r, "real") for b, r in L.blocks]
    if regularisation:
        names = [b for b, _ in L.blocks]
        if regularise not in names:
            raise ValueError(f"regularise: '{regularise}' is not a block of the loop ({', '.join(names)})")
        k0 = int(sum(r for b, r in L.blocks[:names.index(regularise)]))
        r = dict(L.blocks)[regularise]
        idx = np.arange(k0, k0 + r)
        # delta -> delta + eps c on the channels of `regularise`: z_c = z[idx], w[idx] += eps w_c
        Bw = np.hstack([Bw, regularisation * Bw[:, idx]])
        Cz = np.vstack([Cz, Cz[idx]])
        Dzw = np.block([[Dzw, regularisation * Dzw[:, idx]], [Dzw[idx], regularisation * Dzw[np.ix_(idx, idx)]]])
        blocks.append((f"{regularise}~", r, "complex"))
    labels = [f"{b}[{i}]" for b, r, _ in blocks for i in range(r)]
    # channel scaling (commutes with Delta = diag(delta_i I)): the LFT's channels carry physical
    # scales over many decades; balance |M(j w)| so that mu's scalings start well conditioned
    f = _channel_balance(A, Bw, Cz, Dzw)
    Bw, Cz, Dzw = Bw / f[None, :], f[:, None] * Cz, (f[:, None] * Dzw) / f[None, :]
    M = control.ss(A, Bw, Cz, Dzw, inputs=["w_" + s for s in labels], outputs=["z_" + s for s in labels],
                   name=f"mu_t{t:g}".replace(".", "_"))
    assert [b for b, _ in L.blocks] == [b for b in LOOP_BLOCKS if b in dict(L.blocks)]
    return RobustStabilityModel(float(t), L, cl, M, tuple(blocks), float(regularisation))


def _channel_balance(A, B, C, D, omega=np.logspace(-1, 2.5, 40)) -> np.ndarray:
    """Powers of 2 ``f`` (one per channel) making ``diag(f) |M| diag(1/f)`` balanced (Osborne
    iteration on the entry-wise maximum of ``|M(j w)|`` over ``omega``)."""
    from synthesis._freq import freq_resp_matrices

    H = np.max(np.abs(freq_resp_matrices(A, B, C, D, omega)), axis=0)
    n = H.shape[0]
    f = np.ones(n)
    for _ in range(50):
        changed = False
        for i in range(n):
            Hs = (f[:, None] * H) / f[None, :]
            r = np.sum(Hs[i]) - Hs[i, i]
            c = np.sum(Hs[:, i]) - Hs[i, i]
            if r > 0 and c > 0:
                g = 2.0 ** np.round(0.5 * np.log2(c / r))
                if g != 1.0:
                    f[i] *= g
                    changed = True
        if not changed:
            break
    return f


def mu_grid(model: RobustStabilityModel, n: int = 100, w_lo: float = 0.1, w_hi: float = 300.0) -> np.ndarray:
    """The mu analysis grid of a design point.

    Parameters
    ----------
    model : RobustStabilityModel
        The interconnection (its nominal closed-loop poles place extra points).
    n : int
        Number of log-spaced points.
    w_lo : float
        Lowest log-spaced frequency [rad/s].
    w_hi : float
        Highest log-spaced frequency [rad/s].

    Returns
    -------
    numpy.ndarray
        Sorted frequencies [rad/s]: ``omega = 0`` (where a real closed-loop pole crosses into
        the right half-plane: the rigid-body divergence of a launcher), ``n`` log-spaced points
        over ``[w_lo, w_hi]`` and the frequencies of the lightly damped (damping < 0.3) nominal
        closed-loop poles in that range, where mu peaks sharply.

    Notes
    -----
    The grid is explicit: the bounds of :func:`robust_stability` hold at these frequencies only.
    """
    w = np.logspace(math.log10(w_lo), math.log10(w_hi), int(n))
    p = np.linalg.eigvals(np.asarray(model.M.A, float))
    wn = np.abs(p)
    light = (wn > 0) & (-p.real < 0.3 * wn) & (p.imag > 0) & (wn >= w_lo) & (wn <= w_hi)
    return np.unique(np.r_[0.0, w, np.abs(p[light].imag)])


def worst_case_from_delta(model: RobustStabilityModel, Delta: np.ndarray) -> dict:
    """The flag case behind a destabilising ``Delta`` (module docstring).

    The real blocks of ``Delta`` give a flag direction; it is scaled to the exact stability boundary
    (:meth:`RobustStabilityModel.stability_boundary`, without the complex regularisation).

    Parameters
    ----------
    model : RobustStabilityModel
        The interconnection ``Delta`` belongs to.
    Delta : numpy.ndarray
        A structured perturbation ``(nw, nw)`` (e.g. the one behind mu's lower bound).

    Returns
    -------
    dict
        ``{"delta": {flag: value}, "boundary": {flag: value}, "boundary_scale": s,
        "inside_box": bool, "alpha": a}``: ``boundary`` is the marginally stable case (the real
        direction times ``a``); ``delta`` equals it when it lies in the unit box (``inside_box``),
        else it is the boundary scaled back onto the box (``boundary / s``,
        ``s = max |boundary| > 1``): the worst direction at the edge of the uncertainty set,
        still stable. Flag values dimensionless.

    Raises
    ------
    ValueError
        ``Delta`` has no real part, or the closed loop stays stable along its direction.
    """
    vals = model.block_values(Delta)
    direction = {b: float(vals[b].real) for b in model.flags}
    if not any(direction.values()):
        raise ValueError("worst case: Delta has no real (flag) part")
    alpha = model.stability_boundary(direction)
    if not math.isfinite(alpha):
        raise ValueError("worst case: the closed loop stays stable along the direction of Delta")
    boundary = {b: alpha * v for b, v in direction.items()}
    scale = max(abs(v) for v in boundary.values())
    inside = scale <= 1.0
    delta = boundary if inside else {b: v / scale for b, v in boundary.items()}
    delta = {b: float(np.clip(v, -1.0, 1.0)) for b, v in delta.items()}  # round-off at +-1
    return {"delta": delta, "boundary": boundary, "boundary_scale": float(scale), "inside_box": bool(inside),
            "alpha": float(alpha)}


@dataclass(frozen=True)
class RobustStabilityResult:
    """mu bounds of one design point and the worst case behind the peak lower bound.

    Parameters
    ----------
    t : float
        Design time [s].
    controller : str
        Label of the controller.
    omega : numpy.ndarray
        The grid [rad/s].
    upper : numpy.ndarray
        mu upper bound per frequency, certified by its scalings (:func:`synthesis.mussv`).
    lower : numpy.ndarray
        mu lower bound per frequency, achieved by a perturbation.
    nominally_stable : bool
        Whether the nominal closed loop is stable.
    peak_omega : float
        Frequency of the largest lower bound [rad/s].
    peak_lower : float
        The largest lower bound.
    peak_upper : float
        The upper bound at ``peak_omega``.
    worst_case : dict
        As :func:`worst_case_from_delta` (``{"error": message}`` when it failed, ``{}`` without
        a destabilising perturbation).
    certificate : numpy.ndarray
        Per frequency, how the upper bound is certified (``"DG"``, or a looser ``"D"`` /
        ``"sigma_max"`` fallback); empty if unknown.
    mu : object
        The :func:`synthesis.mussv` result.

    Notes
    -----
    ``robustly_stable`` is True only when the nominal loop is stable and every upper bound is
    below 1 *on the grid*: between grid points mu is not bounded.

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Sec. 4.2.3, Fig. 18.
    """

    t: float
    controller: str
    omega: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    nominally_stable: bool
    peak_omega: float
    peak_lower: float
    peak_upper: float
    worst_case: dict
    certificate: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=object))
    mu: object = field(repr=False, compare=False, default=None)

    @property
    def robustly_stable(self) -> bool:
        """Nominally stable and every upper bound below 1 on the grid.

        Returns
        -------
        bool
            The verdict on the grid frequencies (not between them).
        """
        return bool(self.nominally_stable and np.all(self.upper < 1.0))

    def to_pandas(self) -> pd.DataFrame:
        """The bounds as a table.

        Returns
        -------
        pandas.DataFrame
            ``omega`` [rad/s], ``upper``, ``lower`` and, when known, the upper bound's
            ``certificate`` (``"DG"`` the optimised D-G scalings, ``"D"``/``"sigma_max"`` a looser
            fallback where the D-G check failed).
        """
        df = pd.DataFrame({"omega": self.omega, "upper": self.upper, "lower": self.lower})
        if len(self.certificate) == len(self.omega):
            df["certificate"] = list(self.certificate)
        return df

    def case(self) -> dict:
        """The ``worst_case.json`` content.

        Returns
        -------
        dict
            ``delta``, ``boundary``, ``boundary_scale``, ``inside_box`` (as
            :func:`worst_case_from_delta`), ``t`` [s], ``controller``, ``omega`` [rad/s],
            ``mu_lower``, ``mu_upper`` and a ``note`` saying whether ``delta`` is marginally
            stable or the boundary scaled onto the box.
        """
        wc = self.worst_case
        return {"delta": wc.get("delta", {}), "boundary": wc.get("boundary", {}),
                "boundary_scale": wc.get("boundary_scale"), "inside_box": wc.get("inside_box"),
                "t": self.t, "controller": self.controller, "omega": self.peak_omega,
                "mu_lower": self.peak_lower, "mu_upper": self.peak_upper,
                "note": ("delta is marginally stable (linear closed loop, Pade delay)" if wc.get("inside_box")
                         else "the boundary lies outside the unit box: delta is the worst direction scaled onto "
                              "the box (stable); boundary = delta * boundary_scale")}


def robust_stability(mission: Mission, t: float, point: ControllerPoint, omega=None, modes: int = 2,
                     regularisation: float = REGULARISATION, controller: str = "", **mussv_options
                     ) -> RobustStabilityResult:
    """mu upper and lower bounds of the closed loop at ``t``, and the worst case of the peak lower bound.

    Parameters
    ----------
    mission : Mission
        The mission.
    t : float
        Design time [s].
    point : vegasim.controller.ControllerPoint
        The control law.
    omega : array_like or int, optional
        Frequencies [rad/s], or a number of log-spaced points for :func:`mu_grid`; default 100
        points.
    modes : int
        Number of bending modes in the launcher model.
    regularisation : float
        Complex part on the TVC flag (:func:`robust_stability_model`).
    controller : str
        Label of the controller in the result.
    **mussv_options
        Passed to :func:`synthesis.mussv` (e.g. ``workers``).

    Returns
    -------
    RobustStabilityResult
        Bounds per frequency and the worst case (:func:`worst_case_from_delta`).

    Raises
    ------
    ValueError
        ``synthesis.mussv`` is not installed, or a bad ``regularisation``.

    Notes
    -----
    The upper bounds are certified at the grid frequencies (a bound, for the regularised
    problem); the lower bounds are achieved by a perturbation (a local optimum of the search);
    neither says anything between grid points (module docstring).

    References
    ----------
    Navarro-Tapia et al. (the reference paper): Sec. 4.2.3, eq. 36-37, Fig. 18.
    """
    try:
        from synthesis.mu import mussv
    except ImportError:  # pragma: no cover - until synthesis.mu is merged
        raise ValueError("mu analysis needs synthesis.mussv (synthesis/mu/), which this installation "
                         "lacks") from None

    model = robust_stability_model(mission, t, point, modes, regularisation)
    if omega is None or np.isscalar(omega):
        w = mu_grid(model, n=100 if omega is None else int(omega))
    else:
        w = np.asarray(omega, dtype=float)
    res = mussv(model.frequency_response(w), model.blk, omega=w, **mussv_options)
    upper, lower = np.asarray(res.upper, float), np.asarray(res.lower, float)
    k = int(np.argmax(lower))
    wc: dict = {}
    if res.delta is not None and lower[k] > 0:
        try:
            wc = worst_case_from_delta(model, np.asarray(res.delta))
        except ValueError as exc:
            wc = {"error": str(exc)}
    cert = np.asarray(getattr(res, "certificate", np.full(w.size, "")), dtype=object)
    return RobustStabilityResult(float(t), controller, w, upper, lower, model.nominally_stable(), float(w[k]),
                                 float(lower[k]), float(upper[k]), wc, cert, res)

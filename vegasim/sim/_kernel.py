"""The compiled flight kernel: the control periods of a closed-loop flight as one CasADi Function.

The launcher is the symbolic model of :mod:`vegasim.plant` (:func:`vegasim.plant.build_model`):
the kernel calls its ``dynamics``, ``outputs`` and ``aux`` Functions symbolically inside one
CasADi Function per control period (RK4 sub-steps), ``mapaccum``-ed over a chunk of
:data:`CHUNK` periods and code-generated to C (compiled by ``$CC``, default gcc, with
``$VEGASIM_CFLAGS``; a shared object cached on disk; the CasADi VM when no compiler works).
There is no second copy of the equations. :func:`vegasim.sim.simulate` prepares the inputs of
every period and reads the outputs.

One control period (``T = 1/rate``, ``t_k = t0 + k T``)::

    y_k      = INS outputs at t_k + white noise (given per period)
    beta_c,k = discrete law (Tustin, as :func:`vegasim.controller.discrete_law`)
               with the coefficients of the period (:func:`_law_coefficients`)
    actuator input = ZOH command delayed by tau (a true transport delay)
    [t_k, t_k+1]: RK4 sub-steps of launcher + TVC actuator ODE with limits

Modelling choices of the step:

* **Delay.** ``tau = n T + tau_f`` (``0 <= tau_f < T``): in ``[t_k, t_k + tau_f)``
  the actuator sees ``beta_c,k-n-1``, afterwards ``beta_c,k-n`` (a buffer of
  :data:`N_BUFFER` commands, so ``tau < N_BUFFER T``). The sub-step grid of each
  period is the uniform grid ``{j T/n_sub}`` with ``t_k + tau_f`` inserted as one
  extra node, so the switch falls exactly on a sub-step boundary (``n_sub + 1`` RK4
  steps per period).
* **Actuator.** ``beta_ddot = wn^2 (sat(u) - beta) - 2 zeta wn beta_dot`` with
  ``sat`` the deflection limit on the command; the rate limit is an integrator clamp
  (``beta_ddot = 0`` while ``|beta_dot| = max_rate`` and pushing outwards) followed by
  a projection of ``beta_dot`` onto ``[-max_rate, max_rate]`` and of ``beta`` onto
  ``[-max_deflection, max_deflection]`` (mechanical stop, ``beta_dot = 0`` there)
  after every sub-step. ``beta_ddot`` feeds the tail-wag-dog input.
* **Control law.** The gains and filter *parameters* of each period (interpolated in ``v_ng``
  by :func:`vegasim.sim.simulate`) are discretised in the step, every period, exactly as
  :func:`~vegasim.controller.discrete_law` does (Tustin; H3 and H4 prewarped at their own
  frequencies, :func:`_law_coefficients`); the filters run in direct form II transposed
  with the time-varying coefficients.
* **Parameters and wind** are given at ``t_k`` and ``t_k+1``. The parameters are held inside
  each period at the mean of the two (the midpoint rule, second order: the rhs does not
  re-interpolate every parameter at every RK4 stage; against the linear interpolation it replaces
  the metrics of dispersed flights move by about 3e-5, ``docs/benchmarks.md``) and enter
  ``dynamics`` as ``p0`` with ``sigma = 0``; the outputs at ``t_k`` use ``p(t_k)``; the wind
  varies linearly inside the period.
* **Timing.** ``beta_c,k`` is computed from the sample at ``t_k`` with no extra latency:
  the computer, sensor and TVC latencies are all inside ``tau`` (paper Sec. 2.3).
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import pathlib
import platform
import shutil
import subprocess
import tempfile
import threading

import casadi as ca
import numpy as np

from ..controller import FILTER_COLUMNS, GAIN_COLUMNS
from ..mission import FLAGS
from ..plant import build_model
from ._cache import cached_library, store_library
from .._io import source_digest

__all__ = ["CHUNK", "N_BUFFER", "N_SUB", "controller_coefficients", "flight_kernel"]


#: length of the delay buffer: supports tau < N_BUFFER / rate (120 ms at 25 Hz)
N_BUFFER = 3


#: default RK4 sub-steps per control period (plus one node at the delay switch)
N_SUB = 4


#: control periods per compiled chunk (one call of the compiled code; the divergence check runs
#: between chunks, every 10 s of flight at 25 Hz)
CHUNK = 250


_N_COEF = 17  # Kp Kd Kz Kzd | H1 b0 b1 a1 | H3 b0 b1 b2 a1 a2 | H4 b0 b1 b2 a1 a2

_N_LAW = len(GAIN_COLUMNS) + len(FILTER_COLUMNS)  # the law's parameters per period (11), discretised in the step


_KERNELS: dict = {}


#: compiler flags (override with $VEGASIM_CFLAGS, e.g. add -march=native; part of the cache key)
_CFLAGS = "-O3 -fno-math-errno"


def _law_coefficients(par, dt: float):
    """The discrete law's coefficients from its parameters, as CasADi SX (one period).

    ``par``: the 11 parameters ``GAIN_COLUMNS + FILTER_COLUMNS``; returns the 17 coefficients
    ``Kp Kd Kz Kzd | H1 b0 b1 a1 | H3 b0 b1 b2 a1 a2 | H4 b0 b1 b2 a1 a2`` (normalised by ``a0``),
    the discretisation of :func:`vegasim.controller.discrete_law`: Tustin, H3 and H4 prewarped at
    their own frequencies, H1 not. ``h1_wz == h1_wp`` makes H1 the identity, ``notch_w <= 0`` or
    ``lp_w <= 0`` disables that filter (coefficients ``1 0 0 | 0 0``). The flight step evaluates
    it every period on the scheduled parameters; :func:`controller_coefficients` evaluates the same
    expression on numbers.
    """
    K = par[:4]
    wz, wp, w3, zn, zd, w4, zl = (par[i] for i in range(4, 11))
    c = 2.0 / dt
    ident = wz == wp
    wz1, wp1 = ca.if_else(ident, 1.0, wz), ca.if_else(ident, 1.0, wp)
    b0, b1 = c / wz1 + 1, 1 - c / wz1
    a0, a1 = c / wp1 + 1, 1 - c / wp1
    h1 = [ca.if_else(ident, 1.0, b0 / a0), ca.if_else(ident, 0.0, b1 / a0), ca.if_else(ident, 0.0, a1 / a0)]

    def biquad(n2, n1, n0, d2, d1, d0, w):
        """Tustin s = cw (z-1)/(z+1), cw prewarped at w, of (n2 s^2 + n1 s + n0)/(d2 s^2 + d1 s + d0)."""
        on = w > 0
        ws = ca.if_else(on, w, 1.0)
        cw = ca.if_else(on, ws / ca.tan(ws * dt / 2), c)
        c2 = cw * cw
        B = [n2 * c2 + n1 * cw + n0, 2 * (n0 - n2 * c2), n2 * c2 - n1 * cw + n0]
        A = [d2 * c2 + d1 * cw + d0, 2 * (d0 - d2 * c2), d2 * c2 - d1 * cw + d0]
        off = [1.0, 0.0, 0.0, 0.0, 0.0]
        return [ca.if_else(on, v, o) for v, o in zip([B[0] / A[0], B[1] / A[0], B[2] / A[0], A[1] / A[0],
                                                      A[2] / A[0]], off)]

    h3 = biquad(1.0, 2 * zn * w3, w3 * w3, 1.0, 2 * zd * w3, w3 * w3, w3)
    h4 = biquad(0.0, 0.0, w4 * w4, 1.0, 2 * zl * w4, w4 * w4, w4)
    return ca.vertcat(K, *h1, *h3, *h4)


_COEF_FN: dict = {}


def controller_coefficients(tab: np.ndarray, dt: float) -> np.ndarray:
    """Discrete-law coefficients of each control period from its gain and filter parameters.

    The expression the flight kernel evaluates every period (:func:`_law_coefficients`), here
    on numbers: the discretisation of :func:`vegasim.controller.discrete_law` (Tustin; H3, H4
    prewarped). Used by the ``scipy`` peer and the tests.

    Parameters
    ----------
    tab : numpy.ndarray
        ``(n, 11)`` parameter rows, columns :data:`~vegasim.controller.GAIN_COLUMNS` +
        :data:`~vegasim.controller.FILTER_COLUMNS` (gains in SI; filter frequencies [rad/s],
        dampings); ``h1_wz == h1_wp`` makes H1 the identity, ``notch_w = 0`` or ``lp_w = 0``
        disables that filter.
    dt : float
        The control period [s].

    Returns
    -------
    numpy.ndarray
        ``(n, 17)``: ``Kp Kd Kz Kzd | H1 b0 b1 a1 | H3 b0 b1 b2 a1 a2 | H4 b0 b1 b2 a1 a2``
        (discrete coefficients normalised by ``a0``).
    """
    tab = np.asarray(tab, dtype=float)
    if tab.ndim != 2 or tab.shape[1] != _N_LAW:
        raise ValueError(f"controller_coefficients: rows of {_N_LAW} parameters expected, got shape {tab.shape}")
    f = _COEF_FN.get(float(dt))
    if f is None:
        par = ca.SX.sym("par", _N_LAW)
        f = _COEF_FN[float(dt)] = ca.Function("law_coefficients", [par], [_law_coefficients(par, float(dt))])
    if len(tab) == 0:
        return np.zeros((0, _N_COEF))
    return np.asarray(f.map(len(tab))(tab.T)).T


def _build_step(modes: int, T: float, n_sub: int) -> ca.Function:
    """One control period as an SX Function (calls the model's Functions symbolically).

    step(X, w, c) -> (X_next, out). ``X = [x (nx), beta, beta_dot, xc (5), buffer (N_BUFFER)]``;
    ``w`` per period: ``p_a, p_b`` (parameters at t_k, t_k+1), ``v_w,a, v_w,b``, noise (4), the
    law's 11 parameters (discretised here, :func:`_law_coefficients`); ``c`` per flight: ``tau_f, wn, zeta, max_def, max_rate,
    sel (N_BUFFER one-hot of n = floor(tau/T))``.
    """
    mdl = build_model(modes)
    nx, npar = mdl.nx, mdl.np
    nX = nx + 2 + 5 + N_BUFFER
    X = ca.SX.sym("X", nX)
    nw = 2 * npar + 2 + 4 + _N_LAW
    w = ca.SX.sym("w", nw)
    c = ca.SX.sym("c", 5 + N_BUFFER)
    zs, zd = ca.DM.zeros(npar, len(FLAGS)), ca.DM.zeros(len(FLAGS))
    pa, pb = w[:npar], w[npar:2 * npar]
    vwa, vwb = w[2 * npar], w[2 * npar + 1]
    noise = w[2 * npar + 2:2 * npar + 6]
    k = _law_coefficients(w[2 * npar + 6:], T)
    tau_f, wn, zeta, bmax, rmax = c[0], c[1], c[2], c[3], c[4]
    sel = c[5:]

    x, beta, beta_dot = X[:nx], X[nx], X[nx + 1]
    xc = X[nx + 2:nx + 7]
    buf = X[nx + 7:]

    # --- measurement at t_k and the discrete law
    u0 = ca.vertcat(beta, beta_dot, 0.0, vwa)
    y = mdl.outputs(x, u0, pa, zs, zd)
    e = y[1:5] + noise  # errors: measured minus zero reference
    Kp, Kd, Kz, Kzd = k[0], k[1], k[2], k[3]
    h1b0, h1b1, h1a1 = k[4], k[5], k[6]
    B3, A3, B4, A4 = k[7:10], k[10:12], k[12:15], k[15:17]
    p1 = h1b0 * e[0] + xc[0]
    xc0n = h1b1 * e[0] - h1a1 * p1
    s = Kp * p1 + Kd * e[1] + Kz * e[2] + Kzd * e[3]
    n3 = B3[0] * s + xc[1]
    xc1n = B3[1] * s - A3[0] * n3 + xc[2]
    xc2n = B3[2] * s - A3[1] * n3
    bc = B4[0] * n3 + xc[3]
    xc3n = B4[1] * n3 - A4[0] * bc + xc[4]
    xc4n = B4[2] * n3 - A4[1] * bc
    newbuf = ca.vertcat(bc, buf)  # newest first, length N_BUFFER + 1
    cmd_new = ca.dot(sel, newbuf[:N_BUFFER])
    cmd_old = ca.dot(sel, newbuf[1:])

    # --- continuous part: launcher + actuator, sub-steps with a node at tau_f. The parameters are
    # held at the period's midpoint value (the midpoint rule: second order, as the linear
    # interpolation it replaces, and the rhs does not re-interpolate all of p at every stage); the
    # wind (one number) still varies linearly over the period
    pm = 0.5 * (pa + pb)

    def rhs(xa, tr, cmd):
        s_ = tr / T
        p = pm
        vw = vwa + s_ * (vwb - vwa)
        b, bd = xa[nx], xa[nx + 1]
        raw = wn**2 * (ca.fmin(ca.fmax(cmd, -bmax), bmax) - b) - 2 * zeta * wn * bd
        bdd = ca.if_else(ca.logic_or(ca.logic_and(bd >= rmax, raw > 0), ca.logic_and(bd <= -rmax, raw < 0)),
                         0.0, raw)
        xd = mdl.dynamics(xa[:nx], ca.vertcat(b, bd, bdd, vw), p, zs, zd)
        return ca.vertcat(xd, bd, bdd)

    def project(xa):
        b = ca.fmin(ca.fmax(xa[nx], -bmax), bmax)
        bd = ca.fmin(ca.fmax(xa[nx + 1], -rmax), rmax)
        stop = ca.logic_or(ca.logic_and(b >= bmax, bd > 0), ca.logic_and(b <= -bmax, bd < 0))
        return ca.vertcat(xa[:nx], b, ca.if_else(stop, 0.0, bd))

    h = T / n_sub
    nodes = [0.0] + [ca.fmin(ca.fmax(tau_f, (j - 1) * h), j * h) for j in range(1, n_sub + 1)] + [T]
    xa = ca.vertcat(x, beta, beta_dot)
    for j in range(n_sub + 1):
        ta, tb = nodes[j], nodes[j + 1]
        hh = tb - ta
        cmd = ca.if_else(0.5 * (ta + tb) < tau_f, cmd_old, cmd_new)
        k1 = rhs(xa, ta, cmd)
        k2 = rhs(xa + 0.5 * hh * k1, ta + 0.5 * hh, cmd)
        k3 = rhs(xa + 0.5 * hh * k2, ta + 0.5 * hh, cmd)
        k4 = rhs(xa + hh * k3, tb, cmd)
        xa = project(xa + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4))

    Xn = ca.vertcat(xa, xc0n, xc1n, xc2n, xc3n, xc4n, newbuf[:N_BUFFER])
    aux = mdl.aux(x, u0, pa, zs, zd)
    out = ca.vertcat(y, aux[0], bc, cmd_old, e)  # Qalpha, 4 INS, alpha_cg, beta_c, beta_u(t_k), 4 meas.
    Xn, out = ca.cse(Xn), ca.cse(out)
    return ca.Function("vegasim_step", [X, w, c], [Xn, out], ["X", "w", "c"], ["X_next", "out"])


def _kernel_key(modes: int, T: float, n_sub: int) -> str:
    mdl = build_model(modes)
    hsh = hashlib.sha256()
    for f in (mdl.dynamics, mdl.outputs, mdl.aux):
        hsh.update(f.serialize().encode())
    hsh.update(source_digest(pathlib.Path(__file__)).encode())  # the code, not its docstrings
    flags = os.environ.get("VEGASIM_CFLAGS", _CFLAGS)
    hsh.update(f"{modes}|{T!r}|{n_sub}|{CHUNK}|{N_BUFFER}|{ca.__version__}|{flags}|{platform.machine()}".encode())
    return hsh.hexdigest()[:16]


def _compile(chunk: ca.Function, key: str) -> pathlib.Path | None:
    """Code-generate ``chunk`` and compile it (``$CC``, ``$VEGASIM_CFLAGS``); returns the .so path or None."""
    so = cached_library(f"flight_{key}")
    if so is not None:
        return so
    cc = shutil.which(os.environ.get("CC", "gcc"))
    if cc is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"flight_{key}.c", {"with_header": False})
        cg.add(chunk)
        cg.generate(tmp + os.sep)
        src = pathlib.Path(tmp) / f"flight_{key}.c"
        tmp_so = pathlib.Path(tmp) / "out.so"
        flags = os.environ.get("VEGASIM_CFLAGS", _CFLAGS).split()
        r = subprocess.run([cc, *flags, "-fPIC", "-shared", str(src), "-o", str(tmp_so), "-lm"],
                           capture_output=True, text=True)
        if r.returncode != 0:
            return None
        return store_library(tmp_so, f"flight_{key}")  # with its digest, checked on every load


class _CKernel:
    """Direct ctypes call of the code-generated chunk (no numpy <-> DM copies).

    Inputs/outputs are dense column-major, so chunk ``i`` of a Fortran-ordered
    ``(nw, n)`` array is one contiguous block: the kernel walks the flight in place.
    """

    def __init__(self, so: pathlib.Path, name: str):
        self.lib = ctypes.CDLL(str(so))
        self.f = getattr(self.lib, name)
        work = getattr(self.lib, name + "_work")
        ci = ctypes.c_longlong
        sz = [ci() for _ in range(4)]
        work.argtypes = [ctypes.POINTER(ci)] * 4
        if work(*[ctypes.byref(v) for v in sz]) != 0:  # pragma: no cover
            raise RuntimeError("casadi work query failed")
        self.n = tuple(max(v.value, 1) for v in sz)
        if getattr(self.lib, name + "_casadi_int_size")() != ctypes.sizeof(ci):  # pragma: no cover
            raise OSError("unexpected casadi_int size in the generated code")
        self.f.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        self.f.restype = ctypes.c_int
        self._local = threading.local()  # ctypes releases the GIL: work buffers per thread

    def _buffers(self):
        b = getattr(self._local, "buf", None)
        if b is None:
            n_arg, n_res, n_iw, n_w = self.n
            b = self._local.buf = ((ctypes.c_void_p * n_arg)(), (ctypes.c_void_p * n_res)(),
                                   (ctypes.c_longlong * n_iw)(), (ctypes.c_double * n_w)())
        return b

    def run(self, X0: np.ndarray, W: np.ndarray, c: np.ndarray, Xs: np.ndarray, O: np.ndarray, i: int) -> None:
        """Chunk ``i``: reads ``W[:, i*CHUNK:...]``, writes ``Xs``/``O`` columns (all F-ordered)."""
        arg, res, iw, w = self._buffers()
        dbl = 8
        arg[0] = X0.ctypes.data
        arg[1] = W.ctypes.data + i * CHUNK * W.shape[0] * dbl
        arg[2] = c.ctypes.data
        res[0] = Xs.ctypes.data + i * CHUNK * Xs.shape[0] * dbl
        res[1] = O.ctypes.data + i * CHUNK * O.shape[0] * dbl
        if self.f(arg, res, iw, w, 0) != 0:  # pragma: no cover
            raise RuntimeError("flight kernel failed")


class _VMKernel:
    """The same chunk evaluated by the CasADi VM (no compiler available)."""

    def __init__(self, fn: ca.Function):
        self.fn = fn

    def run(self, X0, W, c, Xs, O, i) -> None:
        sl = slice(i * CHUNK, (i + 1) * CHUNK)
        xs, o = self.fn(X0, W[:, sl], c)
        Xs[:, sl] = np.asarray(xs)
        O[:, sl] = np.asarray(o)


def flight_kernel(modes: int, T: float, n_sub: int = N_SUB, backend: str = "auto"):
    """The kernel for one chunk of :data:`CHUNK` control periods.

    Wraps ``(X0, W (nw x CHUNK), c) -> (X (nX x CHUNK), OUT (nout x CHUNK))`` built from
    one control period's step with ``mapaccum``.

    Parameters
    ----------
    modes : int
        Number of bending modes in the launcher model.
    T : float
        The control period [s].
    n_sub : int
        RK4 sub-steps per period (plus one node at the delay switch).
    backend : {"auto", "c", "vm"}
        ``"auto"``: code-generated C, compiled by ``$CC`` (default gcc) with
        ``$VEGASIM_CFLAGS`` (default ``-O3 -fno-math-errno``) and cached on disk under
        ``$VEGASIM_CACHE`` or ``~/.cache/vegasim``, keyed by a hash of the model Functions,
        this module's code (not its docstrings) and the settings, each library loaded only
        when it matches the SHA-256 stored beside it, else rebuilt (:mod:`vegasim.sim._cache`);
        the CasADi VM if no compiler works. ``"c"``: C or an error; ``"vm"``: the CasADi VM.

    Returns
    -------
    kernel : object
        With ``run(X0, W, c, Xs, O, i)``, which integrates chunk ``i`` in place.
    backend_used : str
        ``"c"`` or ``"vm"``. Both are cached per process.

    Raises
    ------
    RuntimeError
        ``backend="c"`` and the compilation failed.
    vegasim.sim._cache.KernelCacheError
        ``$VEGASIM_CACHE`` (or the default folder) cannot be a folder (a ``ValueError``).
    """
    mkey = (modes, float(T), int(n_sub), backend)
    if mkey in _KERNELS:
        return _KERNELS[mkey]
    key = _kernel_key(modes, T, n_sub)
    name = f"flight_{key}"
    kern, used = None, "vm"
    cached = cached_library(name) if backend in ("auto", "c") else None  # None when absent or damaged
    if cached is not None:
        try:
            kern, used = _CKernel(cached, name), "c"  # no need to rebuild the graph
        except OSError:  # not loadable here (e.g. another libc): rebuild below
            cached.unlink(missing_ok=True)
    if kern is None:
        step = _build_step(modes, T, n_sub)
        acc = step.mapaccum("acc", CHUNK)
        X0 = ca.MX.sym("X0", step.size1_in(0))
        W = ca.MX.sym("W", step.size1_in(1), CHUNK)
        C = ca.MX.sym("c", step.size1_in(2))
        Xs, outs = acc(X0, W, ca.repmat(C, 1, CHUNK))
        chunk = ca.Function(name, [X0, W, C], [Xs, outs])
        if backend in ("auto", "c"):
            so = _compile(chunk, key)
            if so is not None:
                kern, used = _CKernel(so, name), "c"
            elif backend == "c":
                raise RuntimeError("C backend requested but compilation failed (is gcc installed?)")
        if kern is None:
            kern = _VMKernel(chunk.expand())
    _KERNELS[mkey] = (kern, used)
    return kern, used


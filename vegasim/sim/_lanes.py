"""The lane kernel: several flights in lockstep, one SIMD lane each (the flight kernel, vectorised).

The scalar kernel of :mod:`vegasim.sim._kernel` runs one flight per call, and its time goes to
the transcendentals (one control period: 80 ``sin``, 60 ``cos``, 21 ``atan2`` of the model's
kinematics and aerodynamics among 3097 SX instructions). Flights of one campaign share the control
grid and the step's code, only their numbers differ, so ``L`` flights can run in the ``L`` lanes
of a vector register: every instruction of the period's step becomes one vector instruction, and
the transcendentals are glibc's vector math library (libmvec, the x86-64 vector function ABI
``_ZGV<isa>N<L>v_<fn>``, accurate to 4 ulp against libm's 1).

The C source is generated here from the *same* SX Function as the scalar kernel
(:func:`vegasim.sim._kernel._build_step`), instruction by instruction
(``Function.instruction_id/input/output/constant``): there is still one copy of the equations.
Each SX operation maps to GCC's vector extensions (``vector_size``) with the semantics of CasADi's
own code generation: comparisons and logic give 0/1, ``if_else_zero(c, x)`` is a bitwise select
(``x`` where ``c != 0``, else +0, so a NaN in the unused arm does not leak), ``fmin``/``fmax`` are
``x < y ? x : y`` and ``x > y ? x : y`` (C99 ``fmin`` differs only for NaN operands and the sign of
a zero result). An operation outside that list makes the generator raise, and the flights fall back
to the scalar kernel.

Inputs. The driver around the step (:func:`_driver`) forms each period's step input from the
flight's parts rather than from per-flight tables: the dispersed parameters ``p0 + sigma delta``
from the control grid's nominal rows and sigma columns (shared by a campaign's flights: in vector
operations when a group shares its grid) and the flight's flags, the law's rows by interpolating
the schedule's table in the flight's ``v_ng``, with the operations (and so the bits) of the numpy
set-up the scalar kernel is given (tests/test_lanes.py compares them period by period). It forms
period k+1's input before running period k, so the step never loads what was just stored.

Determinism. A lane's result depends only on its own inputs: vector arithmetic and libmvec work
lane by lane with the same code for every lane. A group that is not full is padded with copies of
its first flight. So a flight gives the same bits whichever group, lane or worker count it runs
in, and ``simulate`` of one flight equals its row in a campaign. Against the scalar kernel the
results differ at round-off (libmvec against libm): the tests bound it.

The instruction set is chosen from the CPU (``/proc/cpuinfo``): AVX2 (4 lanes, ISA ``d``) or
SSE4.2 (2 lanes, ISA ``b``); ``$VEGASIM_SIMD=off`` disables the lane kernel (``avx2``/``sse``
forces one). No x86-64 Linux with glibc >= 2.35 (libmvec with ``atan2``), no compiler, or a
failing build: no lane kernel, and ``simulate`` uses the scalar kernel as before. The shared
object is cached like the scalar one (:mod:`vegasim.sim._cache`: digest-checked on every load).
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
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ._cache import cached_library, store_library
from .._io import source_digest

__all__ = ["LaneInput", "LaneKernel", "lane_kernel", "lane_source", "vector_isa"]


#: compiler flags of the lane kernel besides the ISA's (no FMA contraction: the same bits with or
#: without -mfma; math functions never set errno)
_CFLAGS = "-O3 -fno-math-errno -ffp-contract=off"

#: the ISAs, best first: name -> (cpuinfo flags required, libmvec ISA letter, lanes, gcc flags)
_ISAS = {
    "avx2": (("avx2",), "d", 4, "-mavx2"),
    "sse": (("sse4_2",), "b", 2, "-msse4.2"),
}

_BIN = {ca.OP_ADD: "+", ca.OP_SUB: "-", ca.OP_MUL: "*", ca.OP_DIV: "/"}
_CMP = {ca.OP_LT: "<", ca.OP_LE: "<=", ca.OP_EQ: "==", ca.OP_NE: "!="}
_MATH1 = {ca.OP_SIN: "sin", ca.OP_COS: "cos", ca.OP_EXP: "exp", ca.OP_LOG: "log", ca.OP_TAN: "tan",
          ca.OP_TANH: "tanh", ca.OP_ATAN: "atan", ca.OP_ASIN: "asin", ca.OP_ACOS: "acos"}
_MATH2 = {ca.OP_ATAN2: "atan2", ca.OP_POW: "pow"}

_CACHE: dict = {}


def vector_isa() -> str | None:
    """The instruction set of the lane kernel on this machine, or None.

    Returns
    -------
    str or None
        ``"avx2"`` or ``"sse"`` (the best the CPU reports in ``/proc/cpuinfo``, or
        ``$VEGASIM_SIMD``); None when ``$VEGASIM_SIMD=off``, on a machine other than x86-64 Linux,
        or with a glibc older than 2.35 (no vector ``atan2`` in libmvec).
    """
    want = os.environ.get("VEGASIM_SIMD", "").strip().lower()
    if want in ("off", "0", "no", "none"):
        return None
    if want not in _ISA_SEEN:
        _ISA_SEEN[want] = _detect(want)
    return _ISA_SEEN[want]


_ISA_SEEN: dict = {}


def _detect(want: str) -> str | None:
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        return None
    libc, ver = platform.libc_ver()
    try:
        if libc != "glibc" or tuple(int(v) for v in ver.split(".")[:2]) < (2, 35):
            return None
    except ValueError:
        return None
    try:
        flags = set()
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                break
    except OSError:
        return None
    for name, (need, *_rest) in _ISAS.items():
        if want and want != name:
            continue
        if all(f in flags for f in need):
            return name
    return None


def lane_source(fn: ca.Function, name: str, lanes: int, isa_letter: str) -> str:
    """C source of ``fn`` (an SX Function) evaluated on ``lanes`` inputs at once.

    Parameters
    ----------
    fn : casadi.Function
        An SX Function (dense inputs and outputs).
    name : str
        The C name of the step function (``static inline void <name>(in0.., out0..)``).
    lanes : int
        Lanes per vector (4 for AVX2, 2 for SSE).
    isa_letter : str
        The vector-ABI ISA letter of the libmvec variants (``d`` AVX2, ``b`` SSE).

    Returns
    -------
    str
        Element ``j`` of lane ``l`` of every argument lives at ``[j * lanes + l]``.

    Raises
    ------
    NotImplementedError
        An SX operation the generator does not translate.
    """
    if not fn.is_a("SXFunction"):
        raise NotImplementedError("the lane kernel needs an SX Function")
    body, used1, used2 = [], set(), set()
    for k in range(fn.n_instructions()):
        op, i, o = fn.instruction_id(k), fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
            body.append(f"w{o[0]} = LOAD(in{i[0]} + {i[1]}*L);")
        elif op == ca.OP_OUTPUT:
            body.append(f"STORE(out{o[0]} + {o[1]}*L, w{i[0]});")
        elif op == ca.OP_CONST:
            body.append(f"w{o[0]} = ZERO + {float(fn.instruction_constant(k))!r};")
        elif op in _BIN:
            body.append(f"w{o[0]} = w{i[0]} {_BIN[op]} w{i[1]};")
        elif op == ca.OP_NEG:
            body.append(f"w{o[0]} = -w{i[0]};")
        elif op == ca.OP_TWICE:
            body.append(f"w{o[0]} = w{i[0]} + w{i[0]};")
        elif op == ca.OP_SQ:
            body.append(f"w{o[0]} = w{i[0]} * w{i[0]};")
        elif op in _CMP:
            body.append(f"w{o[0]} = B(w{i[0]} {_CMP[op]} w{i[1]});")
        elif op == ca.OP_NOT:
            body.append(f"w{o[0]} = B(w{i[0]} == 0);")
        elif op == ca.OP_AND:
            body.append(f"w{o[0]} = B((w{i[0]} != 0) & (w{i[1]} != 0));")
        elif op == ca.OP_OR:
            body.append(f"w{o[0]} = B((w{i[0]} != 0) | (w{i[1]} != 0));")
        elif op == ca.OP_IF_ELSE_ZERO:
            body.append(f"w{o[0]} = (V)((VI)w{i[1]} & (w{i[0]} != 0));")
        elif op == ca.OP_FMIN:
            body.append(f"w{o[0]} = SEL(w{i[0]} < w{i[1]}, w{i[0]}, w{i[1]});")
        elif op == ca.OP_FMAX:
            body.append(f"w{o[0]} = SEL(w{i[0]} > w{i[1]}, w{i[0]}, w{i[1]});")
        elif op == ca.OP_FABS:
            body.append(f"w{o[0]} = SEL(w{i[0]} < 0, -w{i[0]}, w{i[0]});")
        elif op == ca.OP_SQRT:
            body.append(f"w{o[0]} = VSQRT(w{i[0]});")
        elif op in _MATH1:
            used1.add(_MATH1[op])
            body.append(f"w{o[0]} = _ZGV{isa_letter}N{lanes}v_{_MATH1[op]}(w{i[0]});")
        elif op in _MATH2:
            used2.add(_MATH2[op])
            body.append(f"w{o[0]} = _ZGV{isa_letter}N{lanes}vv_{_MATH2[op]}(w{i[0]}, w{i[1]});")
        else:
            raise NotImplementedError(f"SX operation {op} (instruction {k} of {fn.name()}) has no lane translation")
    decl = [f"V _ZGV{isa_letter}N{lanes}v_{f}(V);" for f in sorted(used1)]
    decl += [f"V _ZGV{isa_letter}N{lanes}vv_{f}(V, V);" for f in sorted(used2)]
    args = [f"const double* restrict in{j}" for j in range(fn.n_in())]
    args += [f"double* restrict out{j}" for j in range(fn.n_out())]
    work = ", ".join(f"w{j}" for j in range(fn.sz_w()))
    lines = "\n  ".join(body)
    return f"""/* {fn.name()} on {lanes} lanes (generated by vegasim.sim._lanes from its SX instructions).
   Element j of lane l of every argument is at [j*{lanes} + l]. */
#include <string.h>
#define L {lanes}
typedef double V __attribute__((vector_size({8 * lanes})));
typedef long long VI __attribute__((vector_size({8 * lanes})));
static const V ZERO = {{0}};
#define B(m) __builtin_convertvector(-(m), V)
#define SEL(m, a, b) ((V)(((VI)(a) & (m)) | ((VI)(b) & ~(m))))
static inline V LOAD(const double* p) {{ V v; memcpy(&v, p, sizeof v); return v; }}
static inline void STORE(double* p, V v) {{ memcpy(p, &v, sizeof v); }}
double sqrt(double);
static inline V VSQRT(V a) {{ V r; for (int l = 0; l < L; l++) r[l] = sqrt(a[l]); return r; }}
{chr(10).join(decl)}
static inline void {name}({", ".join(args)}) {{
  V {work};
  {lines}
}}
"""


def _driver(step_name: str, name: str, nX: int, npar: int, n_noise: int, n_law: int, nout: int, nc: int) -> str:
    """The chunk loop over each flight's own arrays (row-major, one row per control instant).

    Per lane a :class:`_Lane` record (the C ``lane_t``): the state rows ``xs`` ``(npad+1, nX)``
    (row k = state at t_k; row k0 read, rows k0+1 .. k0+nper written) and outputs ``o``
    ``(npad, nout)``; the grid's nominal parameters ``p0`` ``(n+1, npar)`` and sigma columns
    ``sig`` ``(n+1, nnz)`` with their parameter ``sp`` and flag value ``dv`` (``nnz = 0``: no
    flag set); the wind ``vw`` ``(n+1,)``, sensor noise ``nz`` ``(n, n_noise)``, the dispersed
    ``vng`` ``(n+1,)`` and the law's table (``xp`` ``(nk,)``, rows ``fp`` ``(nk, n_law)``,
    segment slopes ``slope`` ``(nk-1, n_law)``); ``C`` ``(nc, L)`` interleaved.

    Period k's step input is the scalar kernel's ``w``, ``[p_k, p_k+1, v_w,k, v_w,k+1, noise_k,
    law_k]``, formed here with the operations of :class:`vegasim.sim._flight._Setup`'s ``p``
    (``p0`` plus each sigma column times its flag, in column order) and ``law`` (its
    ``_interp_rows``: the segment ``i`` of ``searchsorted(xp, v, "right") - 1`` clipped to
    ``[0, nk-2]``, ``slope_i (v - xp_i) + fp_i``, the end rows outside ``xp``), so a lane's
    numbers are the same bits as the scalar kernel's inputs. Past the flight's end (``k >= n``)
    the last period again without noise (as the scalar kernel's padding). A few hundred moves per
    period against the step's thousands of vector operations.
    """
    nw = 2 * npar + 2 + n_noise + n_law
    return f"""
typedef struct {{
  const double *p0, *sig, *dv; const int* sp; long nnz;
  const double *vw, *nz, *vng, *xp, *fp, *slope; long nk, n;
  double *xs, *o;
}} lane_t;

static inline void lane_params(const lane_t* a, long row, double* wp) {{  /* wp[j*L] = p_j(row) */
  const double* p0 = a->p0 + row*{npar};
  for (int j = 0; j < {npar}; j++) wp[j*L] = p0[j];
  const double* sg = a->sig + row*a->nnz;
  for (long c = 0; c < a->nnz; c++) wp[a->sp[c]*L] += sg[c]*a->dv[c];
}}

static inline void lane_law(const lane_t* a, double v, double* wl) {{  /* wl[j*L] = law_j(v) */
  const long nk = a->nk;
  if (nk == 1) {{ for (int j = 0; j < {n_law}; j++) wl[j*L] = a->fp[j]; return; }}
  if (v >= a->xp[nk - 1]) {{ for (int j = 0; j < {n_law}; j++) wl[j*L] = a->fp[(nk - 1)*{n_law} + j]; return; }}
  if (v <= a->xp[0]) {{ for (int j = 0; j < {n_law}; j++) wl[j*L] = a->fp[j]; return; }}
  long lo = 0, hi = nk;  /* lo = the number of breakpoints <= v */
  while (lo < hi) {{ const long mid = (lo + hi) / 2; if (a->xp[mid] <= v) lo = mid + 1; else hi = mid; }}
  long i = lo - 1;
  if (i < 0) i = 0;
  if (i > nk - 2) i = nk - 2;
  const double dx = v - a->xp[i];
  for (int j = 0; j < {n_law}; j++) wl[j*L] = a->slope[i*{n_law} + j]*dx + a->fp[i*{n_law} + j];
}}

static void gather(const lane_t* lanes, const V* dv, int k, double* w, const double* prev) {{
  /* period k's step input; prev: period k-1's, or 0 */
  const int shared = dv != 0;
  if (shared) {{  /* the lanes share p0, sig and sp, each with its flags (dv): p in vector operations */
    const lane_t* a = lanes;
    const long nnz = a->nnz;
    int r0 = 0;
    if (prev && k < a->n) {{  /* p at t_k is period k-1's end value */
      memcpy(w, prev + {npar}*L, sizeof(double)*{npar}*L);
      r0 = 1;
    }}
    for (int r = r0; r < 2; r++) {{
      const long row = (k >= a->n ? a->n - 1 : k) + r;
      const double* p0 = a->p0 + row*{npar};
      const double* sg = a->sig + row*nnz;
      V p[{npar}];
      for (int j = 0; j < {npar}; j++) p[j] = ZERO + p0[j];
      for (long c = 0; c < nnz; c++) p[a->sp[c]] += (ZERO + sg[c])*dv[c];
      for (int j = 0; j < {npar}; j++) STORE(w + (r*{npar} + j)*L, p[j]);
    }}
  }}
  for (int l = 0; l < L; l++) {{
    const lane_t* a = lanes + l;
    const int pad = k >= a->n;
    const long kk = pad ? a->n - 1 : k;
    if (!shared) {{
      lane_params(a, kk, w + l);
      lane_params(a, kk + 1, w + {npar}*L + l);
    }}
    w[{2 * npar}*L + l] = a->vw[kk];
    w[{2 * npar + 1}*L + l] = a->vw[kk + 1];
    for (int j = 0; j < {n_noise}; j++) w[({2 * npar + 2} + j)*L + l] = pad ? 0.0 : a->nz[kk*{n_noise} + j];
    lane_law(a, a->vng[kk], w + {2 * npar + 2 + n_noise}*L + l);
  }}
}}

int {name}(int k0, int nper, const lane_t* lanes, const double* C) {{
  double x[2][{nX}*L], w[2][{nw}*L], o[{nout}*L];
  int cur = 0, wc = 0;
  /* the vector path when every lane has the first lane's grid (p0, sig, sp) and flags */
  int shared = lanes[0].nnz > 0;
  for (int l = 1; l < L; l++)
    shared &= lanes[l].p0 == lanes[0].p0 && lanes[l].sig == lanes[0].sig && lanes[l].sp == lanes[0].sp
              && lanes[l].nnz == lanes[0].nnz && lanes[l].n == lanes[0].n;
  const long nnz = lanes[0].nnz;
  V dvv[nnz > 0 ? nnz : 1];
  for (long c = 0; c < nnz; c++)
    for (int l = 0; l < L; l++) dvv[c][l] = lanes[l].dv[c];
  const V* dv = shared ? dvv : 0;
  for (int l = 0; l < L; l++)
    for (int j = 0; j < {nX}; j++) x[0][j*L + l] = lanes[l].xs[(long)k0*{nX} + j];
  gather(lanes, dv, k0, w[0], 0);
  for (int k = k0; k < k0 + nper; k++) {{
    /* the next period's input first: its scalar stores are long retired when the step loads them */
    if (k + 1 < k0 + nper) gather(lanes, dv, k + 1, w[1 - wc], w[wc]);
    {step_name}(x[cur], w[wc], C, x[1 - cur], o);
    cur = 1 - cur;
    wc = 1 - wc;
    for (int l = 0; l < L; l++) {{
      for (int j = 0; j < {nX}; j++) lanes[l].xs[(long)(k + 1)*{nX} + j] = x[cur][j*L + l];
      for (int j = 0; j < {nout}; j++) lanes[l].o[(long)k*{nout} + j] = o[j*L + l];
    }}
  }}
  return 0;
}}
int {name}_lanes(void) {{ return L; }}
void {name}_dims(int* d) {{ d[0] = {nX}; d[1] = {npar}; d[2] = {n_noise}; d[3] = {n_law}; d[4] = {nout}; d[5] = {nc}; }}
"""


class _Lane(ctypes.Structure):
    """One lane's inputs and outputs (the driver's ``lane_t``): pointers into numpy arrays."""

    _fields_ = [("p0", ctypes.c_void_p), ("sig", ctypes.c_void_p), ("dv", ctypes.c_void_p),
                ("sp", ctypes.c_void_p), ("nnz", ctypes.c_long),
                ("vw", ctypes.c_void_p), ("nz", ctypes.c_void_p), ("vng", ctypes.c_void_p),
                ("xp", ctypes.c_void_p), ("fp", ctypes.c_void_p), ("slope", ctypes.c_void_p),
                ("nk", ctypes.c_long), ("n", ctypes.c_long), ("xs", ctypes.c_void_p), ("o", ctypes.c_void_p)]


@dataclass(frozen=True)
class LaneInput:
    """One flight's inputs to the lane kernel (see :func:`_driver`); float64 C-contiguous arrays.

    Attributes
    ----------
    p0 : numpy.ndarray
        ``(n+1, npar)`` nominal parameters at the control instants.
    sig : numpy.ndarray
        ``(n+1, nnz)`` the nonzero sigma columns.
    sig_param : numpy.ndarray
        ``(nnz,)`` the parameter of each sigma column (``numpy.intc``).
    dv : numpy.ndarray or None
        ``(nnz,)`` each column's flag value; None when no flag is set (``p = p0``).
    v_w : numpy.ndarray
        ``(n+1,)`` wind [m/s].
    noise : numpy.ndarray
        ``(n, n_noise)`` sensor noise.
    v_ng : numpy.ndarray
        ``(>= n,)`` the velocity the law is scheduled on [m/s].
    law_xp, law_fp, law_slope : numpy.ndarray
        The law's breakpoints ``(nk,)``, rows ``(nk, n_law)`` and segment slopes ``(nk-1, n_law)``.
    """

    p0: np.ndarray
    sig: np.ndarray
    sig_param: np.ndarray
    dv: np.ndarray | None
    v_w: np.ndarray
    noise: np.ndarray
    v_ng: np.ndarray
    law_xp: np.ndarray
    law_fp: np.ndarray
    law_slope: np.ndarray


class LaneKernel:
    """The compiled lane kernel of one ``(modes, T, n_sub)``; see :func:`lane_kernel`.

    Attributes
    ----------
    lanes : int
        Flights per call.
    isa : str
        ``"avx2"`` or ``"sse"``.
    """

    def __init__(self, so: pathlib.Path, name: str, isa: str):
        self.lib = ctypes.CDLL(str(so))
        self.f = getattr(self.lib, name)
        self.f.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
        self.f.restype = ctypes.c_int
        self.lanes = int(getattr(self.lib, name + "_lanes")())
        dims = (ctypes.c_int * 6)()
        getattr(self.lib, name + "_dims")(dims)
        self.isa = isa
        self.nX, self.npar, self.n_noise, self.n_law, self.nout, self.nc = (int(v) for v in dims)

    def bind(self, Xs: list, inputs: list, C: np.ndarray, O: list):
        """Check a group's arrays once and return ``run(k0, nper)``, which integrates periods
        ``k0 .. k0+nper-1`` of every lane in place.

        Per lane: ``Xs`` ``(npad+1, nX)`` (row k = state at t_k; row k0 is read, rows
        k0+1 .. k0+nper written), a :class:`LaneInput` and ``O`` ``(npad, nout)``; ``C``
        ``(nc, lanes)`` C-contiguous (lane index fastest). Periods past a flight's ``n`` repeat
        its last one without noise. The arrays must stay alive while ``run`` is used.
        """
        L = self.lanes
        if len(Xs) != L or len(inputs) != L or len(O) != L:
            raise ValueError(f"lane kernel: expects {L} lanes")
        if C.shape != (self.nc, L) or C.dtype != np.float64 or not C.flags.c_contiguous:
            raise ValueError(f"lane kernel: constants {C.shape}, expected ({self.nc}, {L})")

        def arr(a, shape, what, dtype=np.float64):
            if (not isinstance(a, np.ndarray) or a.dtype != dtype or not a.flags.c_contiguous
                    or a.shape != shape):
                raise ValueError(f"lane kernel: {what} must be a C-contiguous {np.dtype(dtype).name} array "
                                 f"of shape {shape}, got {getattr(a, 'shape', None)} {getattr(a, 'dtype', type(a))}")
            return a.ctypes.data

        recs = (_Lane * L)()
        npad = None
        for r, x, li, o in zip(recs, Xs, inputs, O):
            n = len(li.noise)
            nnz, nk = len(li.sig_param), len(li.law_xp)
            if n < 1 or nk < 1:
                raise ValueError("lane kernel: a flight needs one period and one law row at least")
            r.p0 = arr(li.p0, (n + 1, self.npar), "p0")
            r.sig = arr(li.sig, (n + 1, nnz), "sig")
            r.sp = arr(li.sig_param, (nnz,), "sig_param", np.intc)
            if nnz and (li.sig_param.min() < 0 or li.sig_param.max() >= self.npar):
                raise ValueError(f"lane kernel: sig_param outside [0, {self.npar})")
            if li.dv is None:
                r.dv, r.nnz = li.p0.ctypes.data, 0
            else:
                r.dv, r.nnz = arr(li.dv, (nnz,), "dv"), nnz
            r.vw = arr(li.v_w, (n + 1,), "v_w")
            r.nz = arr(li.noise, (n, self.n_noise), "noise")
            r.vng = arr(li.v_ng, (max(len(li.v_ng), n),), "v_ng")
            r.xp = arr(li.law_xp, (nk,), "law_xp")
            r.fp = arr(li.law_fp, (nk, self.n_law), "law_fp")
            r.slope = arr(li.law_slope, (nk - 1, self.n_law), "law_slope") if nk > 1 else li.law_fp.ctypes.data
            r.nk, r.n = nk, n
            if x.ndim != 2 or o.ndim != 2:
                raise ValueError("lane kernel: Xs and O must be 2-D")
            r.xs = arr(x, (len(x), self.nX), "Xs")
            r.o = arr(o, (len(o), self.nout), "O")
            npad = min(len(o), len(x) - 1) if npad is None else min(npad, len(o), len(x) - 1)
        keep = (recs, Xs, inputs, C, O)  # the arrays stay alive with run
        f, pr, pc = self.f, ctypes.addressof(recs), C.ctypes.data

        def run(k0: int, nper: int) -> None:
            if k0 < 0 or k0 + nper > npad:
                raise ValueError(f"lane kernel: periods {k0}..{k0 + nper - 1} outside the arrays ({npad})")
            if f(k0, nper, pr, pc) != 0 or keep is None:  # pragma: no cover
                raise RuntimeError("lane kernel failed")

        return run


def _key(modes: int, T: float, n_sub: int, isa: str) -> str:
    from ._kernel import _kernel_key  # the model's Functions, the step's code and its settings

    hsh = hashlib.sha256(_kernel_key(modes, T, n_sub).encode())
    hsh.update(source_digest(pathlib.Path(__file__)).encode())
    hsh.update(f"{isa}|{_ISAS[isa]}|{_CFLAGS}|{ca.__version__}|{platform.machine()}".encode())
    return hsh.hexdigest()[:16]


def _build(modes: int, T: float, n_sub: int, isa: str, key: str) -> pathlib.Path | None:
    name = f"lanes_{key}"
    so = cached_library(name)
    if so is not None:
        return so
    cc = shutil.which(os.environ.get("CC", "gcc"))
    if cc is None:
        return None
    from ._kernel import _N_LAW, _build_step

    step = _build_step(modes, T, n_sub)
    _need, letter, lanes, isa_flags = _ISAS[isa]
    src = lane_source(step, "vegasim_lane_step", lanes, letter)
    n_noise = 4
    npar = (step.size1_in(1) - 2 - n_noise - _N_LAW) // 2  # w = [p_a, p_b, v_w,a, v_w,b, noise, law]
    src += _driver("vegasim_lane_step", name, step.size1_in(0), npar, n_noise, _N_LAW, step.size1_out(1),
                   step.size1_in(2))
    with tempfile.TemporaryDirectory() as tmp:
        c = pathlib.Path(tmp) / f"{name}.c"
        c.write_text(src)
        out = pathlib.Path(tmp) / "out.so"
        r = subprocess.run([cc, *_CFLAGS.split(), *isa_flags.split(), "-fPIC", "-shared", str(c), "-o", str(out),
                            "-lmvec", "-lm"], capture_output=True, text=True)
        if r.returncode != 0:
            return None
        return store_library(out, name)


def lane_kernel(modes: int, T: float, n_sub: int) -> LaneKernel | None:
    """The lane kernel of the flight step ``(modes, T, n_sub)``, or None where there is none.

    Built from :func:`vegasim.sim._kernel._build_step` (the scalar kernel's step), compiled once
    per machine and cached on disk (key: the scalar kernel's key, i.e. the model's Functions, the
    step's code and settings, plus this module's code, the ISA and the flags); cached per process.

    Parameters
    ----------
    modes : int
        Bending modes.
    T : float
        Control period [s].
    n_sub : int
        RK4 sub-steps per period.

    Returns
    -------
    LaneKernel or None
        None without a vector ISA (:func:`vector_isa`), without a compiler, when an SX operation
        has no translation, or when the build or the load fails.
    """
    isa = vector_isa()
    ck = (int(modes), float(T), int(n_sub), isa)
    if ck in _CACHE:
        return _CACHE[ck]
    kern = None
    if isa is not None:
        key = _key(int(modes), float(T), int(n_sub), isa)
        try:
            so = _build(int(modes), float(T), int(n_sub), isa, key)
            if so is not None:
                kern = LaneKernel(so, f"lanes_{key}", isa)
        except NotImplementedError:
            kern = None
        except OSError:  # not loadable (e.g. no libmvec at run time): the scalar kernel
            kern = None
    _CACHE[ck] = kern
    return kern

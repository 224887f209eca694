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

import casadi as ca
import numpy as np

from ._cache import cached_library, store_library
from .._io import source_digest

__all__ = ["LaneKernel", "lane_kernel", "lane_source", "vector_isa"]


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

    Per lane ``l``: ``Xs[l]`` ``(npad+1, nX)`` (row k = state at t_k; row k0 read, rows
    k0+1 .. k0+nper written), ``P[l]`` ``(n+1, npar)`` parameters, ``VW[l]`` ``(n+1,)`` wind,
    ``NZ[l]`` ``(n, n_noise)`` sensor noise, ``LAW[l]`` ``(n, n_law)`` the law's parameters, ``N[l] = n``
    and ``O[l]`` ``(npad, nout)``; ``C`` ``(nc, L)`` interleaved. Period k's step input is
    ``[p_k, p_k+1, v_w,k, v_w,k+1, noise_k, law_k]`` (the scalar kernel's ``w``); past the flight's
    end (``k >= n``) the last period again without noise (as the scalar kernel's padding). The rows
    are gathered into the step's interleaved layout and its outputs scattered back: a few hundred
    moves per period against the step's thousands of vector operations.
    """
    nw = 2 * npar + 2 + n_noise + n_law
    return f"""
int {name}(int k0, int nper, double* const* Xs, const double* const* P, const double* const* VW,
           const double* const* NZ, const double* const* LAW, const int* N, const double* C, double* const* O) {{
  double x[2][{nX}*L], w[{nw}*L], o[{nout}*L];
  int cur = 0;
  for (int l = 0; l < L; l++)
    for (int j = 0; j < {nX}; j++) x[0][j*L + l] = Xs[l][(long)k0*{nX} + j];
  for (int k = k0; k < k0 + nper; k++) {{
    for (int l = 0; l < L; l++) {{
      const int pad = k >= N[l];
      const long kk = pad ? N[l] - 1 : k;
      const double* pa = P[l] + kk*{npar};
      for (int j = 0; j < {npar}; j++) {{ w[j*L + l] = pa[j]; w[({npar} + j)*L + l] = pa[{npar} + j]; }}
      w[{2 * npar}*L + l] = VW[l][kk];
      w[{2 * npar + 1}*L + l] = VW[l][kk + 1];
      for (int j = 0; j < {n_noise}; j++) w[({2 * npar + 2} + j)*L + l] = pad ? 0.0 : NZ[l][kk*{n_noise} + j];
      for (int j = 0; j < {n_law}; j++) w[({2 * npar + 2 + n_noise} + j)*L + l] = LAW[l][kk*{n_law} + j];
    }}
    {step_name}(x[cur], w, C, x[1 - cur], o);
    cur = 1 - cur;
    for (int l = 0; l < L; l++) {{
      for (int j = 0; j < {nX}; j++) Xs[l][(long)(k + 1)*{nX} + j] = x[cur][j*L + l];
      for (int j = 0; j < {nout}; j++) O[l][(long)k*{nout} + j] = o[j*L + l];
    }}
  }}
  return 0;
}}
int {name}_lanes(void) {{ return L; }}
void {name}_dims(int* d) {{ d[0] = {nX}; d[1] = {npar}; d[2] = {n_noise}; d[3] = {n_law}; d[4] = {nout}; d[5] = {nc}; }}
"""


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
        self.f.argtypes = [ctypes.c_int, ctypes.c_int] + [ctypes.c_void_p] * 8
        self.f.restype = ctypes.c_int
        self.lanes = int(getattr(self.lib, name + "_lanes")())
        dims = (ctypes.c_int * 6)()
        getattr(self.lib, name + "_dims")(dims)
        self.isa = isa
        self.nX, self.npar, self.n_noise, self.n_law, self.nout, self.nc = (int(v) for v in dims)

    def bind(self, Xs: list, P: list, VW: list, NZ: list, LAW: list, C: np.ndarray, O: list):
        """Check a group's arrays once and return ``run(k0, nper)``, which integrates periods
        ``k0 .. k0+nper-1`` of every lane in place.

        One C-contiguous float64 array per lane in each list: ``Xs`` ``(npad+1, nX)`` (row k =
        state at t_k; row k0 is read, rows k0+1 .. k0+nper written), ``P`` ``(n+1, npar)``,
        ``VW`` ``(n+1,)``, ``NZ`` ``(n, n_noise)``, ``LAW`` ``(n, n_law)``, ``O`` ``(npad, nout)``;
        ``C`` ``(nc, lanes)`` C-contiguous (lane index fastest). Periods past a flight's ``n``
        repeat its last one without noise. The arrays must stay alive while ``run`` is used.
        """
        L = self.lanes
        ns = [len(c) for c in LAW]
        checks = ((Xs, self.nX, None), (P, self.npar, 1), (NZ, self.n_noise, 0), (LAW, self.n_law, 0),
                  (O, self.nout, None))
        for arrs, width, extra in checks:
            if len(arrs) != L or any(a.dtype != np.float64 or not a.flags.c_contiguous or a.ndim != 2
                                     or a.shape[1] != width for a in arrs):
                raise ValueError(f"lane kernel: expects {L} C-contiguous float64 arrays of width {width}")
            if extra is not None and any(len(a) != n + extra for a, n in zip(arrs, ns)):
                raise ValueError("lane kernel: a flight's input arrays disagree on its length")
        if any(v.dtype != np.float64 or not v.flags.c_contiguous or v.shape != (n + 1,)
               for v, n in zip(VW, ns)) or min(ns) < 1:
            raise ValueError("lane kernel: wind arrays must be C-contiguous float64 of n + 1 samples")
        if C.shape != (self.nc, L) or C.dtype != np.float64 or not C.flags.c_contiguous:
            raise ValueError(f"lane kernel: constants {C.shape}, expected ({self.nc}, {L})")
        npad = min(min(len(o) for o in O), min(len(x) for x in Xs) - 1)
        ptr = ctypes.c_void_p * L
        args = [ptr(*(a.ctypes.data for a in arrs)) for arrs in (Xs, P, VW, NZ, LAW)]
        args += [(ctypes.c_int * L)(*ns), C.ctypes.data, ptr(*(a.ctypes.data for a in O))]
        f = self.f

        def run(k0: int, nper: int) -> None:
            if k0 < 0 or k0 + nper > npad:
                raise ValueError(f"lane kernel: periods {k0}..{k0 + nper - 1} outside the arrays ({npad})")
            if f(k0, nper, *args) != 0:  # pragma: no cover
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

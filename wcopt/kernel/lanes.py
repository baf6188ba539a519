"""The SIMD lane kernel: scenarios as lanes of one flat block buffer.

Scenarios are run in blocks of ``L`` lanes (L fixed when the kernel is
generated). A block keeps all its state in one flat structure-of-arrays
buffer ``B`` of ``n_rows * L`` floats, element ``B[row * L + lane]``: the
parameters, the continuous and discrete states, the holds, the noise, the
residuals, theta, and the values hoisted out of the time loop. Every
generated statement block (:func:`wcopt.codegen.generate_lane_source`) is one
loop over the lanes with constant offsets into ``B``; with one array and no
libm call (:mod:`wcopt.vecmath`, :data:`wcopt.rng.normal_lane`) LLVM turns it
into packed vector code. The batch is padded to a multiple of L with copies
of its last scenario, so every scenario runs the same vector instructions:
a scenario's bits do not depend on its batch, its position or the padding.

Per block and run: ``init``, then the parameter-only parts of ``sample`` and
``substep`` once; per frame: the noise, ``sample``, the summaries, and
``n_substeps`` times ``substep``. Blocks run in parallel (``prange``).

This module writes the kernel's source; :mod:`wcopt.nonlinear` compiles it
into the kernel cache and runs it.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from wcopt.kernel.codegen import LANE_HEADER, SOURCE_HEADER, generate_lane_source

__all__ = ["LANES", "LLVM_OPTIONS", "LaneLayout", "lane_layout", "lane_kernel_source", "MachineCode",
           "inspect_machine_code"]

#: Lanes per block: 64 measured fastest on AVX-512 (8 vectors of 8 doubles per statement).
LANES = 64

#: LLVM options for compiling the kernel (in the child process that writes the cache): 8-wide
#: vectors (LLVM's cost model otherwise keeps 256-bit vectors on AVX-512 CPUs), and an inlining
#: threshold that inlines every elementary function (atan2, expm1 and the noise generator are
#: above the default; a call left in a lane loop keeps it scalar).
LLVM_OPTIONS = ("-force-vector-width=8", "-inline-threshold=1000")

_STATE = ("P", "XC", "XC2", "XD", "XD2", "HOLD", "E", "R", "TH", "ST", "T", "K")


@dataclass(frozen=True, slots=True)
class LaneLayout:
    """Rows of the block buffer.

    Attributes
    ----------
    lanes : int
        L, lanes per block.
    rows : tuple of (str, int, int)
        ``(name, first row, n_rows)`` of every region: ``P`` parameters,
        ``XC``/``XC2`` continuous state and its next value, ``XD``/``XD2``
        discrete state, ``HOLD``, ``E`` noise, ``R``, ``TH`` theta, ``ST``
        stall flag, ``T`` time [s], ``K`` the noise key of the seed (its
        bits), ``HS``/``HU`` hoisted values of
        ``sample`` and ``substep``.
    n_rows : int
        Rows of the buffer (it holds ``n_rows * lanes`` floats).
    """

    lanes: int
    rows: tuple
    n_rows: int

    def row(self, name: str) -> int:
        """First row of a region."""
        return next(r for n, r, _ in self.rows if n == name)

    def to_dict(self) -> dict:
        """JSON-safe fields."""
        return {"lanes": self.lanes, "rows": [list(r) for r in self.rows], "n_rows": self.n_rows}

    @classmethod
    def from_dict(cls, d: dict) -> "LaneLayout":
        """Inverse of :meth:`to_dict`."""
        return cls(int(d["lanes"]), tuple(tuple(r) for r in d["rows"]), int(d["n_rows"]))


def lane_layout(dims, n_params: int, n_hoisted_sample: int, n_hoisted_substep: int,
                lanes: int = LANES) -> LaneLayout:
    """Layout of the block buffer.

    Parameters
    ----------
    dims : tuple of int
        ``(n_xc, n_xd, n_hold, n_noise, n_residuals)``.
    n_params : int
        Parameters per scenario.
    n_hoisted_sample, n_hoisted_substep : int
        Rows of hoisted values.
    lanes : int
        L.

    Returns
    -------
    LaneLayout
    """
    nc, nd, nh, ne, nr = dims
    sizes = dict(P=n_params, XC=nc, XC2=nc, XD=nd, XD2=nd, HOLD=nh, E=ne, R=nr, TH=nr, ST=1, T=1, K=1,
                 HS=n_hoisted_sample, HU=n_hoisted_substep)
    rows, r = [], 0
    for name in _STATE + ("HS", "HU"):
        rows.append((name, r, sizes[name]))
        r += sizes[name]
    return LaneLayout(int(lanes), tuple(rows), r)


def lane_kernel_source(model, dims, lanes: int = LANES) -> str:
    """Module source of a model's lane kernel (generated functions, block runner, kernel).

    Parameters
    ----------
    model : NonlinearModel
        The model (its ``init``, ``sample``, ``substep``).
    dims : tuple of int
        ``(n_xc, n_xd, n_hold, n_noise, n_residuals)``.
    lanes : int
        L.

    Returns
    -------
    str
        Defines ``kernel`` with the arguments of the scalar kernel, and ``NR``, ``NP``.
    """
    n_params = len(model.param_names)
    # first pass for the hoisted row counts, second with the final layout (offsets only change)
    probe = lane_layout(dims, n_params, 0, 0, lanes)
    sample, substep = (_sources(model, probe, 0, 0))[1:]
    lay = lane_layout(dims, n_params, sample.n_hoisted_rows, substep.n_hoisted_rows, lanes)
    init, sample, substep = _sources(model, lay, lay.row("HS"), lay.row("HU"))
    consts = "\n".join(f"R{name} = {first}" for name, first, _ in lay.rows)
    return (SOURCE_HEADER + LANE_HEADER
            + "NC, ND, NH, NE, NR = {}, {}, {}, {}, {}\n".format(*dims)
            + f"NP = {n_params}\nL = {lay.lanes}\nNROWS = {lay.n_rows}\n{consts}\n"
            + f"# operations per frame: sample {sample.n_ops} ({sample.n_hoisted_ops} hoisted), "
              f"substep {substep.n_ops} ({substep.n_hoisted_ops} hoisted)\n\n"
            + init.frame + "\n" + sample.frame + "\n" + sample.hoisted + "\n"
            + substep.frame + "\n" + substep.hoisted + "\n" + _KERNEL)


@dataclass(frozen=True, slots=True)
class MachineCode:
    """Double-precision instructions of the kernel's lane loops, as numba's ``inspect_asm`` shows them.

    Attributes
    ----------
    functions : tuple of str
        The lane functions inspected (``sample_l``, ``substep_l``, ``noise_l``).
    packed : tuple of int
        Per function: packed double instructions (``...pd`` on ymm/zmm registers).
    scalar : tuple of int
        Per function: scalar double instructions (``...sd`` on xmm registers).
    widest_bits : tuple of int
        Per function: the widest vector register used (512 for zmm, 256 for ymm, 128, 64 none).
    """

    functions: tuple
    packed: tuple
    scalar: tuple
    widest_bits: tuple

    @property
    def packed_share(self) -> tuple:
        """Per function: packed / (packed + scalar) instructions."""
        return tuple(p / max(p + s, 1) for p, s in zip(self.packed, self.scalar))

    def to_dict(self) -> dict:
        """JSON-safe fields."""
        return {k: list(getattr(self, k)) for k in self.__slots__}

    @classmethod
    def from_dict(cls, d: dict) -> "MachineCode":
        """Inverse of :meth:`to_dict`."""
        return cls(*(tuple(d[k]) for k in cls.__slots__))


def _count_instructions(asm: str) -> tuple:
    packed = scalar = 0
    widest = 64
    for op, args in re.findall(r"^\s+(v?[a-z][a-z0-9]*)\s+([^\n]*)", asm, re.M):
        if op.endswith("pd") and ("zmm" in args or "ymm" in args):
            packed += 1
        elif op.endswith("sd") and "xmm" in args:
            scalar += 1
        widest = max(widest, 512 if "zmm" in args else 256 if "ymm" in args else 128 if "xmm" in args else 64)
    return packed, scalar, widest


_INSPECT = """
import json, sys
import llvmlite.binding as llvm
for o in sys.argv[3:]:
    llvm.set_option('', o)
import numpy as np
from wcopt.kernel.codegen import import_source
from wcopt.kernel.lanes import _count_instructions
from pathlib import Path
mod = import_source(Path(sys.argv[1]).read_text(), sys.argv[2])
B = np.zeros(mod.NROWS * mod.L)
mod.sample_l(B)
mod.substep_l(B)
mod.noise_l(B, 0)
out = {}
for name in ("sample_l", "substep_l", "noise_l"):
    f = getattr(mod, name)
    out[name] = _count_instructions(f.inspect_asm(f.signatures[0]))
print(json.dumps(out))
"""


def inspect_machine_code(path: str, stem: str = "lanes", llvm_options=LLVM_OPTIONS) -> MachineCode:
    """Compile a lane-kernel file afresh in a child process and count its packed instructions.

    The child compiles into a throw-away numba cache (so the code is fresh and
    inspectable, and the kernel cache is left alone), with the options the
    kernel is built with.

    Parameters
    ----------
    path : str
        The kernel's file in the kernel cache (``module.__file__``).
    stem : str
        Its stem as given to :func:`wcopt.codegen.import_source`.
    llvm_options : sequence of str
        LLVM options of the compile.

    Returns
    -------
    MachineCode
        Fields ``functions``, ``packed``, ``scalar``, ``widest_bits``.
    """
    root = str(Path(__file__).resolve().parents[2])
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache,
                   PYTHONPATH=os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]))
        res = subprocess.run([sys.executable, "-c", _INSPECT, path, stem, *llvm_options], env=env,
                             capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"inspecting {path} failed:\n{res.stderr[-3000:]}")
    counts = json.loads(res.stdout.strip().splitlines()[-1])
    names = tuple(counts)
    return MachineCode(names, *(tuple(int(counts[n][i]) for n in names) for i in range(3)))


def _sources(model, lay: LaneLayout, hs: int, hu: int):
    r, fns = lay.row, model.kernel_functions
    init = generate_lane_source(fns.init, "init_l", lay.lanes, (r("P"),), (r("XC"), r("XD")))
    sample = generate_lane_source(fns.sample, "sample_l", lay.lanes, (r("XC"), r("XD"), r("E"), r("P"), r("T")),
                                  (r("XD2"), r("HOLD"), r("R"), r("TH")), hoist_input=3, hoist_row=hs)
    substep = generate_lane_source(fns.substep, "substep_l", lay.lanes, (r("XC"), r("HOLD"), r("P"), r("T")),
                                   (r("XC2"), r("ST")), hoist_input=2, hoist_row=hu)
    return init, sample, substep


# The block runner and the kernel. The generated functions get the project's fast-math flags
# (contract/arcp/nsz, never nnan/ninf: a diverging lane still shows as non-finite); the
# bookkeeping is compiled strictly so that its times and counts match the scalar kernel's.
_KERNEL = '''
import numba
from wcopt.rng import normal_lane as _rng, seed_key as _seed_key
from wcopt.vecmath import as_float64 as _as_float64, as_int64 as _as_int64

_fast = numba.njit(cache=True, error_model="numpy", fastmath={"contract", "arcp", "nsz"})
_jit = numba.njit(cache=True, error_model="numpy")
init_l = _fast(init_l)
sample_l = _fast(sample_l)
sample_l_hoisted = _fast(sample_l_hoisted)
substep_l = _fast(substep_l)
substep_l_hoisted = _fast(substep_l_hoisted)


@_jit
def noise_l(B, k):
    for c in range(NE):
        for l in range(L):       # the key's bits are kept in B: one array, no overlap checks
            B[(RE + c) * L + l] = _rng(np.uint64(_as_int64(B[RK * L + l])), k, c)


@_jit
def set_time_l(B, t):
    for l in range(L):
        B[RT * L + l] = t


@_jit
def copy_rows_l(B, dst, src, n):
    for i in range(n * L):
        B[dst * L + i] = B[src * L + i]


@_jit
def load_block(B, blk, P, seeds, k_win0, k_win1, thr, kw0, kw1, lthr):
    N = P.shape[0]
    for l in range(L):
        b = min(blk * L + l, N - 1)           # padding: copies of the last scenario
        for i in range(NP):
            B[(RP + i) * L + l] = P[b, i]
        B[RK * L + l] = _as_float64(np.int64(_seed_key(seeds[b])))
        kw0[l] = k_win0[b]
        kw1[l] = k_win1[b]
        for j in range(NR):
            lthr[j * L + l] = thr[b, j]


@_jit
def summarize_l(B, k, alive, kw0, kw1, lthr, lsup, lsup_k, lwmin, lwmin_k, lwend, lfirst):
    for j in range(NR):
        for l in range(L):
            if alive[l]:
                q = j * L + l
                v = B[(RTH + j) * L + l]
                if v > lsup[q]:
                    lsup[q] = v
                    lsup_k[q] = k
                if k >= kw0[l] and k <= kw1[l]:
                    if v < lwmin[q]:
                        lwmin[q] = v
                        lwmin_k[q] = k
                    if k == kw1[l]:
                        lwend[q] = v
                if lfirst[q] < 0 and v >= lthr[q]:
                    lfirst[q] = k


@_jit
def check_finite_l(B, alive):
    n_alive = 0
    for l in range(L):
        for i in range(NC):
            if not math.isfinite(B[(RXC + i) * L + l]):
                alive[l] = False
        n_alive += alive[l]
    return n_alive


@_jit
def run_block(blk, P, seeds, n_frames, n_sub, dt, h, k_win0, k_win1, thr, traces,
              sup, sup_k, wmin, wmin_k, wend, first_k, stall, diverged, tr_r, tr_th):
    N = P.shape[0]
    B = np.zeros(NROWS * L)
    kw0 = np.zeros(L, dtype=np.int64)
    kw1 = np.zeros(L, dtype=np.int64)
    lthr = np.zeros(NR * L)
    load_block(B, blk, P, seeds, k_win0, k_win1, thr, kw0, kw1, lthr)
    init_l(B)
    sample_l_hoisted(B)
    substep_l_hoisted(B)
    lsup = np.full(NR * L, -np.inf)
    lsup_k = np.zeros(NR * L, dtype=np.int64)
    lwmin = np.full(NR * L, np.inf)
    lwmin_k = np.full(NR * L, -1, dtype=np.int64)
    lwend = np.full(NR * L, np.nan)
    lfirst = np.full(NR * L, -1, dtype=np.int64)
    n_stall = np.zeros(L, dtype=np.int64)
    alive = np.ones(L, dtype=np.bool_)
    for k in range(n_frames):
        noise_l(B, k)
        set_time_l(B, k * dt)
        sample_l(B)
        summarize_l(B, k, alive, kw0, kw1, lthr, lsup, lsup_k, lwmin, lwmin_k, lwend, lfirst)
        if traces:
            for l in range(L):
                b = blk * L + l
                if b < N and alive[l]:
                    for j in range(NR):
                        tr_r[b, j, k] = B[(RR + j) * L + l]
                        tr_th[b, j, k] = B[(RTH + j) * L + l]
        copy_rows_l(B, RXD, RXD2, ND)
        for i in range(n_sub):
            set_time_l(B, k * dt + i * h)
            substep_l(B)
            for l in range(L):
                if alive[l]:
                    n_stall[l] += int(B[RST * L + l])
            copy_rows_l(B, RXC, RXC2, NC)
        if check_finite_l(B, alive) == 0:
            break
    for l in range(L):
        b = blk * L + l
        if b < N:
            for j in range(NR):
                q = j * L + l
                sup[b, j] = lsup[q]
                sup_k[b, j] = lsup_k[q]
                wmin[b, j] = lwmin[q]
                wmin_k[b, j] = lwmin_k[q]
                wend[b, j] = lwend[q]
                first_k[b, j] = lfirst[q]
            stall[b] = n_stall[l]
            diverged[b] = not alive[l]


@numba.njit(parallel=True, error_model="numpy", cache=True)
def kernel(P, seeds, n_frames, n_sub, dt, h, k_win0, k_win1, thr, traces,
           sup, sup_k, wmin, wmin_k, wend, first_k, stall, diverged, tr_r, tr_th):
    n_blocks = (P.shape[0] + L - 1) // L
    for blk in numba.prange(n_blocks):
        run_block(blk, P, seeds, n_frames, n_sub, dt, h, k_win0, k_win1, thr, traces,
                  sup, sup_k, wmin, wmin_k, wend, first_k, stall, diverged, tr_r, tr_th)
'''

"""Generate Python kernels from casadi SX functions: one source of truth.

The model equations are written once, as casadi ``SX`` expressions. This
module walks the SX algorithm of a :class:`casadi.Function`
(``instruction_id``/``instruction_input``/``instruction_output``) and
emits Python source in one of two dialects:

* ``"scalar"``: straight-line scalar code on floats, for ``numba.njit``;
  the batched kernel calls it once per scenario and step;
* ``"numpy"``: the same operations on arrays whose last axis is the
  scenario, i.e. a numpy simulation vectorized across scenarios;
* lanes (:func:`generate_lane_source`): the same operations inside one loop
  over the L lanes of a flat structure-of-arrays buffer (element
  ``B[row * L + lane]``), libm calls replaced by :mod:`wcopt.vecmath`, so
  that LLVM vectorizes the loop; work that depends only on the parameters
  is split off into a function run once per block.

Both dialects evaluate the same operations in the same order, so they agree
with each other and with casadi to rounding (tests hold them to 1e-12).
Inputs and outputs must be dense vectors (column ``SX``).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

__all__ = ["generate_source", "generate_lane_source", "LaneSource", "compile_function", "import_source",
           "cache_root", "kernel_cache_dir"]

_OPS = {getattr(ca, k): k[3:] for k in dir(ca) if k.startswith("OP_")}

# (scalar template, numpy template); {0}, {1} are the operands
_BINARY = {
    "ADD": ("{0} + {1}", "{0} + {1}"),
    "SUB": ("{0} - {1}", "{0} - {1}"),
    "MUL": ("{0} * {1}", "{0} * {1}"),
    "DIV": ("{0} / {1}", "{0} / {1}"),
    "POW": ("{0} ** {1}", "np.power({0}, {1})"),
    "CONSTPOW": ("{0} ** {1}", "np.power({0}, {1})"),
    "FMIN": ("min({0}, {1})", "np.minimum({0}, {1})"),
    "FMAX": ("max({0}, {1})", "np.maximum({0}, {1})"),
    "ATAN2": ("math.atan2({0}, {1})", "np.arctan2({0}, {1})"),
    "LT": ("1.0 if {0} < {1} else 0.0", "np.where({0} < {1}, 1.0, 0.0)"),
    "LE": ("1.0 if {0} <= {1} else 0.0", "np.where({0} <= {1}, 1.0, 0.0)"),
    "EQ": ("1.0 if {0} == {1} else 0.0", "np.where({0} == {1}, 1.0, 0.0)"),
    "NE": ("1.0 if {0} != {1} else 0.0", "np.where({0} != {1}, 1.0, 0.0)"),
    "AND": ("1.0 if ({0} != 0.0 and {1} != 0.0) else 0.0", "np.where(({0} != 0.0) & ({1} != 0.0), 1.0, 0.0)"),
    "OR": ("1.0 if ({0} != 0.0 or {1} != 0.0) else 0.0", "np.where(({0} != 0.0) | ({1} != 0.0), 1.0, 0.0)"),
    "IF_ELSE_ZERO": ("{1} if {0} != 0.0 else 0.0", "np.where({0} != 0.0, {1}, 0.0)"),
    "COPYSIGN": ("math.copysign({0}, {1})", "np.copysign({0}, {1})"),
    "FMOD": ("math.fmod({0}, {1})", "np.fmod({0}, {1})"),
    "HYPOT": ("math.hypot({0}, {1})", "np.hypot({0}, {1})"),
}
_UNARY = {
    "NEG": ("-{0}", "-{0}"),
    "SQ": ("{0} * {0}", "{0} * {0}"),
    "TWICE": ("{0} + {0}", "{0} + {0}"),
    "INV": ("1.0 / {0}", "1.0 / {0}"),
    "SQRT": ("math.sqrt({0})", "np.sqrt({0})"),
    "FABS": ("abs({0})", "np.abs({0})"),
    "SIGN": ("(1.0 if {0} > 0.0 else (-1.0 if {0} < 0.0 else 0.0))", "np.sign({0})"),
    "NOT": ("1.0 if {0} == 0.0 else 0.0", "np.where({0} == 0.0, 1.0, 0.0)"),
    "SIN": ("math.sin({0})", "np.sin({0})"),
    "COS": ("math.cos({0})", "np.cos({0})"),
    "TAN": ("math.tan({0})", "np.tan({0})"),
    "ASIN": ("math.asin({0})", "np.arcsin({0})"),
    "ACOS": ("math.acos({0})", "np.arccos({0})"),
    "ATAN": ("math.atan({0})", "np.arctan({0})"),
    "SINH": ("math.sinh({0})", "np.sinh({0})"),
    "COSH": ("math.cosh({0})", "np.cosh({0})"),
    "TANH": ("math.tanh({0})", "np.tanh({0})"),
    "EXP": ("math.exp({0})", "np.exp({0})"),
    "EXPM1": ("math.expm1({0})", "np.expm1({0})"),
    "LOG": ("math.log({0})", "np.log({0})"),
    "LOG1P": ("math.log1p({0})", "np.log1p({0})"),
    "FLOOR": ("math.floor({0})", "np.floor({0})"),
    "CEIL": ("math.ceil({0})", "np.ceil({0})"),
    "ERF": ("math.erf({0})", "_erf({0})"),
    "ASSIGN": ("{0}", "{0}"),
}


def generate_source(f: ca.Function, dialect: str = "scalar", name: str | None = None) -> str:
    """Python source of a casadi SX function.

    Parameters
    ----------
    f : casadi.Function
        An SX function with dense vector inputs and outputs.
    dialect : {"scalar", "numpy"}
        ``scalar``: ``def name(in_0, ..., out_0, ...)`` on 1-D float arrays,
        writing the outputs in place (numba-compilable). ``numpy``: the same
        on arrays of shape ``(n_elements, n_scenarios)``.
    name : str, optional
        Function name (default: ``f.name()``).

    Returns
    -------
    str
    """
    if not f.is_a("SXFunction"):
        raise TypeError(f"{f.name()} is not an SX function; expand it first (f.expand())")
    if dialect not in ("scalar", "numpy"):
        raise ValueError(f"unknown dialect {dialect!r}")
    _check_dense(f)
    k = 0 if dialect == "scalar" else 1
    name = name or f.name()
    ins = [f"in_{i}" for i in range(f.n_in())]
    outs = [f"out_{i}" for i in range(f.n_out())]
    lines = [f"def {name}({', '.join(ins + outs)}):"]
    for n in range(f.n_instructions()):
        op = _OPS[f.instruction_id(n)]
        i_in = f.instruction_input(n)
        i_out = f.instruction_output(n)
        w = [f"w{j}" for j in i_in]
        if op == "INPUT":
            lines.append(f"    w{i_out[0]} = in_{i_in[0]}[{i_in[1]}]")
        elif op == "OUTPUT":
            lines.append(f"    out_{i_out[0]}[{i_out[1]}] = w{i_in[0]}")
        elif op == "CONST":
            c = float(f.instruction_constant(n))
            lines.append(f"    w{i_out[0]} = {c!r}" if c == c and abs(c) != float("inf")
                         else f"    w{i_out[0]} = float('{c}')")
        elif op in _BINARY:
            lines.append(f"    w{i_out[0]} = " + _BINARY[op][k].format(*w))
        elif op in _UNARY:
            lines.append(f"    w{i_out[0]} = " + _UNARY[op][k].format(*w))
        else:
            raise NotImplementedError(f"casadi operation OP_{op} is not supported by wcopt.codegen")
    if len(lines) == 1:
        lines.append("    pass")
    return "\n".join(lines) + "\n"


# lane dialect: the scalar templates, with vectorizable elementary functions and plain selects
_LANE = dict({**{k: v[0] for k, v in _BINARY.items()}, **{k: v[0] for k, v in _UNARY.items()}},
             ATAN2="_vm.atan2({0}, {1})", SIN="_vm.sin({0})", COS="_vm.cos({0})", EXP="_vm.exp({0})",
             EXPM1="_vm.expm1({0})", LOG="_vm.log({0})", FLOOR="_vm.floor({0})",
             AND="1.0 if (({0} != 0.0) & ({1} != 0.0)) else 0.0",
             OR="1.0 if (({0} != 0.0) | ({1} != 0.0)) else 0.0")

#: Imports a lane source needs (besides :data:`SOURCE_HEADER`).
LANE_HEADER = "from wcopt import vecmath as _vm\n"


@dataclass(frozen=True, slots=True)
class LaneSource:
    """Python source of one casadi function in the lane dialect.

    Attributes
    ----------
    frame : str
        ``def name(B)``: the per-step operations, in one loop over the lanes.
    hoisted : str
        ``def name_hoisted(B)``: the operations that depend on the hoisted
        input (the parameters) and constants only; run once per block, it
        writes ``n_hoisted_rows`` rows from ``hoist_row`` on.
    n_ops : int
        Operations of the function (casadi instructions but inputs, outputs and constants).
    n_hoisted_ops : int
        Of those, the ones moved into ``hoisted``.
    n_hoisted_rows : int
        Buffer rows the hoisted values take.
    """

    frame: str
    hoisted: str
    n_ops: int
    n_hoisted_ops: int
    n_hoisted_rows: int

    def to_dict(self) -> dict:
        """JSON-safe fields."""
        return {k: getattr(self, k) for k in self.__slots__}

    @classmethod
    def from_dict(cls, d: dict) -> "LaneSource":
        """Inverse of :meth:`to_dict`."""
        return cls(**d)


def _instructions(f: ca.Function):
    """(op, output slot, input slots, constant) of every instruction."""
    for n in range(f.n_instructions()):
        op = _OPS[f.instruction_id(n)]
        c = float(f.instruction_constant(n)) if op == "CONST" else None
        yield op, f.instruction_output(n), f.instruction_input(n), c


def _const(c: float) -> str:
    return repr(c) if c == c and abs(c) != float("inf") else f"float('{c}')"


def generate_lane_source(f: ca.Function, name: str, lanes: int, in_rows, out_rows, hoist_input: int | None = None,
                         hoist_row: int = 0) -> LaneSource:
    """Lane-dialect source of a casadi SX function on a flat block buffer.

    Parameters
    ----------
    f : casadi.Function
        An SX function with dense column-vector inputs and outputs.
    name : str
        Name of the generated function (``name`` and ``name_hoisted``).
    lanes : int
        L, the lanes of a block (a compile-time constant of the loop).
    in_rows, out_rows : sequence of int
        First buffer row of every input and output: element ``i`` of input
        ``j`` is ``B[(in_rows[j] + i) * L + lane]``.
    hoist_input : int, optional
        Index of an input that is constant over the simulation (the
        parameters); the operations that depend on it and on constants only
        go into ``name_hoisted``.
    hoist_row : int
        First buffer row of the hoisted values.

    Returns
    -------
    LaneSource
        Fields ``frame``, ``hoisted``, ``n_ops``, ``n_hoisted_ops``, ``n_hoisted_rows``.
    """
    if not f.is_a("SXFunction"):
        raise TypeError(f"{f.name()} is not an SX function; expand it first (f.expand())")
    _check_dense(f)
    L = int(lanes)
    slot = {}                     # work slot -> (variable, hoistable)
    frame, hoisted, rows = [], [], {}
    n_ops = n_hoisted = 0

    def use(j, hoist_ctx):
        var, hoistable = slot[j]
        if hoist_ctx or not hoistable or var[0] in "cp":   # constants and parameters: defined in both
            return var
        if var not in rows:       # first use in the frame of a hoisted value: store it there, load it here
            rows[var] = hoist_row + len(rows)
            hoisted.append(f"        B[{rows[var] * L} + l] = {var}")
            frame.append(f"        {var}_ = B[{rows[var] * L} + l]")
        return var + "_"

    for n, (op, i_out, i_in, c) in enumerate(_instructions(f)):
        if op == "INPUT":
            hoist = i_in[0] == hoist_input
            var = f"p{n}" if hoist else f"v{n}"
            line = f"        {var} = B[{(in_rows[i_in[0]] + i_in[1]) * L} + l]"
            frame.append(line)
            if hoist:
                hoisted.append(line)
            slot[i_out[0]] = (var, hoist)
        elif op == "OUTPUT":
            frame.append(f"        B[{(out_rows[i_out[0]] + i_out[1]) * L} + l] = {use(i_in[0], False)}")
        elif op == "CONST":
            slot[i_out[0]] = (f"c{n}", True)
            for block in (frame, hoisted):
                block.append(f"        c{n} = {_const(c)}")
        elif op in _LANE:
            n_ops += 1
            args = [j for j in i_in if j >= 0][:2 if op in _BINARY else 1]
            hoist = hoist_input is not None and all(slot[j][1] for j in args)
            var = f"v{n}"
            expr = _LANE[op].format(*(use(j, hoist) for j in args))
            (hoisted if hoist else frame).append(f"        {var} = {expr}")
            n_hoisted += hoist
            slot[i_out[0]] = (var, hoist)
        else:
            raise NotImplementedError(f"casadi operation OP_{op} is not supported by wcopt.codegen")

    def body(fname, lines):
        return "\n".join([f"def {fname}(B):", f"    for l in range({L}):"] + (lines or ["        pass"])) + "\n"
    return LaneSource(body(name, frame), body(name + "_hoisted", hoisted), n_ops, n_hoisted, len(rows))


def _check_dense(f: ca.Function) -> None:
    for i in range(f.n_in()):
        if not f.sparsity_in(i).is_dense() or f.size2_in(i) != 1:
            raise ValueError(f"input {i} of {f.name()} must be a dense column vector")
    for i in range(f.n_out()):
        if not f.sparsity_out(i).is_dense() or f.size2_out(i) != 1:
            raise ValueError(f"output {i} of {f.name()} must be a dense column vector")


def cache_root() -> Path:
    """wcopt's writable cache folder: ``$WCOPT_CACHE``, else the user cache, else a temporary folder.

    Generated kernels (with numba's compiled code next to them) go to its
    ``kernels/`` and the model files that dask tasks carry to its ``models/``.
    A folder that cannot be written (a read-only home, a read-only shared
    cache), or that another user owns (its kernels would run as their
    code), is passed over for the next one.
    """
    candidates = [os.environ.get("WCOPT_CACHE"),
                  os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
                               "wcopt"),
                  os.path.join(tempfile.gettempdir(), f"wcopt-cache-{os.getuid() if hasattr(os, 'getuid') else 0}")]
    for base in filter(None, candidates):
        path = Path(base)
        try:
            (path / "kernels").mkdir(parents=True, exist_ok=True)
            if not _own(path) or not _own(path / "kernels"):
                continue      # another user's folder (a shared /tmp): its kernels would be their code
            probe = path / "kernels" / f".probe-{os.getpid()}"
            probe.write_text("")
            probe.unlink()
            return path
        except OSError:
            continue
    raise OSError("no writable cache folder for wcopt's kernels: set WCOPT_CACHE to a writable folder")


def _own(path: Path) -> bool:
    """Whether ``path`` belongs to this user."""
    return not hasattr(os, "getuid") or path.stat().st_uid == os.getuid()


def kernel_cache_dir() -> Path:
    """Folder for generated kernels (``cache_root() / "kernels"``)."""
    return cache_root() / "kernels"


def import_source(text: str, stem: str):
    """Write Python source to the kernel cache under its hash and import it.

    The file name carries the hash of the text, so an unchanged source maps to
    the same file in every process, and numba's on-disk cache (``cache=True``,
    kept in ``__pycache__`` next to the file) is reused instead of recompiling.

    Parameters
    ----------
    text : str
        Module source.
    stem : str
        Readable prefix of the file name.

    Returns
    -------
    module
    """
    digest = hashlib.sha256(text.encode()).hexdigest()[:20]
    path = kernel_cache_dir() / f"{stem}_{digest}.py"
    if not path.exists():
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    mod_name = f"wcopt_kernel_{stem}_{digest}"
    if mod_name in sys.modules:
        return sys.modules[mod_name]
    spec = importlib.util.spec_from_file_location(mod_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[mod_name]
        raise
    return module


#: Imports every generated source needs.
SOURCE_HEADER = "import math\nimport numpy as np\nfrom math import erf as _erf_scalar\n" \
                "_erf = np.vectorize(_erf_scalar)\n\n"


def compile_function(f: ca.Function, dialect: str = "scalar"):
    """Generate, write to the kernel cache and import a function's Python twin.

    Returns
    -------
    callable
        A plain Python function (for ``dialect="scalar"``, wrap it with
        ``numba.njit``).
    """
    text = SOURCE_HEADER + generate_source(f, dialect, name="generated")
    return import_source(text, f"k_{f.name()}_{dialect}").generated

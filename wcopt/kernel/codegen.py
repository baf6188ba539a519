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

import atexit
import glob
import hashlib
import importlib.util
import os
import shutil
import stat
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

__all__ = ["CACHE_SUBFOLDERS", "generate_source", "generate_lane_source", "LaneSource", "compile_function", "import_source",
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
#: The flat path of before the layers (wcopt._package serves it): the kernel text, and so its identity, stays.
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
    slot: dict[int, tuple[str, bool]] = {}     # work slot -> (variable, hoistable)
    frame: list[str] = []
    hoisted: list[str] = []
    rows: dict[str, int] = {}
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
    cache) is passed over for the next one; so is, with a one-line warning,
    a folder that someone else could write: one that another user owns, or
    that is writable by its group or by others (its kernels would be their
    code). So is one whose ``kernels/``, ``models/``, ``proofs/`` or
    ``trusted/`` (:data:`CACHE_SUBFOLDERS`, made 0700 here) is not private,
    one below a folder that others can write without the sticky bit (they
    could swap the cache), and a relative ``$WCOPT_CACHE``. When none is
    left, a fresh private folder of this process is used.
    """
    candidates = [os.environ.get("WCOPT_CACHE"),
                  os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
                               "wcopt"),
                  os.path.join(tempfile.gettempdir(), f"wcopt-cache-{os.getuid() if hasattr(os, 'getuid') else 0}")]
    for i, base in enumerate(candidates):
        if not base:
            continue
        path = Path(base)
        if not path.is_absolute():     # it would name another folder whenever the working directory changes
            _warn(f"cache {base} passed over: not an absolute path")
            continue
        try:
            why = _ancestor_issue(path) or _make_private_folders(path, *(path / sub for sub in CACHE_SUBFOLDERS))
            if why is not None:
                _warn(f"cache {path} passed over: {why}")
                continue
            probe = path / "kernels" / f".probe-{os.getpid()}"
            probe.write_text("")
            probe.unlink()
            return path
        except OSError as exc:
            if i == 0:                  # the folder the user named: say why it is not used
                why = "it is not a folder" if isinstance(exc, FileExistsError) else str(exc.strerror or exc)
                _warn(f"cache {path} (WCOPT_CACHE) passed over: {why}")
            continue
    return _private_root()


#: The folders of the cache root, each private: kernels (code), the model files workers import (code), proofs
#: of bounds (results) and the campaigns this user ran (which models a folder may import).
CACHE_SUBFOLDERS = ("kernels", "models", "proofs", "trusted")


def _ancestor_issue(path: Path) -> str | None:
    """Why someone else could replace ``path`` through a folder above it, or None.

    A folder that others can write, without the sticky bit (``/tmp`` has
    it), lets them rename the cache away and put their own in its place.
    Both the folders above the path as given and those above where it
    leads (a link) are checked.
    """
    if not hasattr(os, "geteuid"):
        return None
    seen = set()
    for start in (path.parent, Path(os.path.realpath(path)).parent):
        for folder in (start, *start.parents):
            if folder in seen:
                continue
            seen.add(folder)
            try:
                st = folder.stat()
            except OSError:
                continue            # not there yet: made by this user, with the folders below it
            if stat.S_ISDIR(st.st_mode) and st.st_mode & 0o002 and not st.st_mode & stat.S_ISVTX:
                return (f"{folder}, a folder above it, is writable by others without the sticky bit "
                        f"(mode {stat.S_IMODE(st.st_mode):o}): they could put their own cache in its place")
    return None


#: This process's private cache (a fresh ``mkdtemp`` folder), once every shared one was passed over.
_PRIVATE_ROOT: Path | None = None
_WARNED: set = set()


def _private_root() -> Path:
    """This process's own cache folder (mode 0700, removed at exit), made on first use."""
    global _PRIVATE_ROOT
    if _PRIVATE_ROOT is None or not _PRIVATE_ROOT.is_dir():
        try:
            root = Path(tempfile.mkdtemp(prefix="wcopt-private-cache-"))
            (root / "kernels").mkdir(mode=0o700)
        except OSError:
            raise OSError("no writable cache folder for wcopt's kernels: set WCOPT_CACHE to a writable folder "
                          "that only you can write") from None
        atexit.register(shutil.rmtree, root, True)
        _PRIVATE_ROOT = root
    return _PRIVATE_ROOT


def _warn(message: str) -> None:
    """One line on stderr, ``wcopt: warning: ...``, once per process."""
    from wcopt.files.untrusted import printable
    line = "wcopt: warning: " + printable(message).replace("\n", "?").replace("\t", " ")
    if line not in _WARNED:
        _WARNED.add(line)
        print(line, file=sys.stderr, flush=True)


def _write_issue(path: Path, folder: bool) -> str | None:
    """Why someone but this user could write ``path``, or None.

    A folder must be this user's (a link to one is followed) and not writable
    by its group or others; a file must moreover be a regular file, not a link.
    """
    st = path.stat() if folder else path.lstat()
    if not (stat.S_ISDIR if folder else stat.S_ISREG)(st.st_mode):
        return f"{path} is not a {'folder' if folder else 'regular file'}"
    if not hasattr(os, "geteuid"):
        return None                 # no owners and mode bits to check (Windows)
    if st.st_uid != os.geteuid():
        return f"{path} belongs to another user (uid {st.st_uid})"
    if st.st_mode & 0o022:
        who = " and ".join(w for w, bit in (("its group", 0o020), ("others", 0o002)) if st.st_mode & bit)
        return f"{path} is writable by {who} (mode {stat.S_IMODE(st.st_mode):o})"
    return None


def _make_private_folders(*folders: Path) -> str | None:
    """Create the folders (mode 0700) where missing; why one of them is not private, or None."""
    for folder in folders:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        why = _write_issue(folder, folder=True)
        if why is not None:
            return why
    return None


def kernel_cache_dir() -> Path:
    """Folder for generated kernels (``cache_root() / "kernels"``)."""
    return cache_root() / "kernels"


def _cache_issue(folder: Path, name: str) -> str | None:
    """Why the kernel folder cannot be trusted with kernel ``name``, or None.

    The cache root, the folder and numba's ``__pycache__`` in it must be
    private (:func:`_write_issue`), and so must numba's files of the kernel
    there: its index is a pickle, which runs code when loaded.
    """
    try:
        why = _make_private_folders(folder.parent, folder, folder / "__pycache__")
        return why or _files_issue(folder / "__pycache__", name)
    except OSError as exc:
        return f"{exc.filename or folder}: {exc.strerror or exc}"


def _files_issue(folder: Path, name: str) -> str | None:
    """Why one of the files ``name.*`` in ``folder`` (numba's cache of a kernel) is not private, or None."""
    for path in sorted(folder.glob(glob.escape(name) + ".*")):
        why = _write_issue(path, folder=False)
        if why is not None:
            return why
    return None


def _place(path: Path, data: bytes) -> None:
    """Make ``path`` a private regular file holding ``data`` (its folder is private)."""
    if os.path.lexists(path):
        why = _write_issue(path, folder=False) or (None if path.read_bytes() == data else
                                                   f"{path} does not hold the generated source")
        if why is None:
            return
        _warn(f"kernel cache {path.parent}: {why}; the kernel file is written anew")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp")     # mode 0600
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _trusted_folder(name: str) -> Path:
    """The kernel folder to hold kernel ``name``: the cache's if private, else this process's own."""
    folder = kernel_cache_dir()
    why = _cache_issue(folder, name)
    if why is None:
        return folder
    private = _private_root() / "kernels"
    _warn(f"kernel cache {folder} passed over: {why}; compiling into the private cache {private}")
    why = _cache_issue(private, name)
    if why is not None:
        raise OSError(f"the private kernel cache {private} is not private: {why}")
    return private


def _chain(top, where: Path) -> list:
    """The folders from ``top`` down to ``where`` (``where``'s parent and itself when not under ``top``)."""
    if not top or not where.is_relative_to(top):
        return [where.parent, where]
    parts = where.relative_to(top).parts
    return [Path(top).joinpath(*parts[:i]) for i in range(len(parts) + 1)]


def _numba_cache_issues(module, path: Path) -> None:
    """Turn numba's disk cache off for the module's functions whose cache folder others could write.

    numba keeps the cache next to the file (checked before the import) unless
    configured otherwise (``NUMBA_CACHE_DIR``): that folder, from numba's
    cache root down, and the kernel's files in it must be private as well.
    """
    for name, obj in list(vars(module).items()):
        where = getattr(getattr(obj, "_cache", None), "cache_path", None)
        code = getattr(getattr(obj, "py_func", None), "__code__", None)
        if not where or code is None or code.co_filename != str(path) or \
                Path(where) == path.parent / "__pycache__":
            continue
        from numba.core import config
        from numba.core.caching import NullCache
        where = Path(where)
        cache_dir = config.CACHE_DIR  # type: ignore[attr-defined]    # set by numba.core.config at import
        try:
            why = next(filter(None, (_write_issue(p, folder=True) for p in _chain(cache_dir, where))), None) \
                or _files_issue(where, path.stem)
        except OSError as exc:
            why = f"{exc.filename or where}: {exc.strerror or exc}"
        if why is not None:
            obj._cache = NullCache()
            _warn(f"numba cache {where} passed over for {name} of {path.name}: {why}; compiled in this process")


def import_source(text: str, stem: str):
    """Write Python source to the kernel cache under its hash and import it.

    The file name carries the hash of the text, so an unchanged source maps to
    the same file in every process, and numba's on-disk cache (``cache=True``,
    kept in ``__pycache__`` next to the file) is reused instead of recompiling.

    The cache is verified, not trusted: the code run is ``text`` itself, never
    the file's bytes (nor a ``.pyc``); the file must hold exactly ``text``, or
    it is written anew; the folders from the cache root down and numba's
    files of the kernel must be this user's and writable by no one else, or
    the kernel goes to a private cache of this process, with a one-line
    warning on stderr naming the cache passed over and why.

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
    data = text.encode()
    digest = hashlib.sha256(data).hexdigest()[:20]
    mod_name = f"wcopt_kernel_{stem}_{digest}"
    if mod_name in sys.modules:
        return sys.modules[mod_name]
    path = _trusted_folder(f"{stem}_{digest}") / f"{stem}_{digest}.py"
    _place(path, data)
    spec = importlib.util.spec_from_file_location(mod_name, path)
    assert spec is not None                 # a .py path always has one
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module
    try:
        exec(compile(text, str(path), "exec", dont_inherit=True), module.__dict__)   # the verified text
        _numba_cache_issues(module, path)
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

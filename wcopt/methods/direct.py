"""Batched, deterministic DIRECT and DIRECT-L on the unit cube, as ask/tell.

DIRECT (Jones, Perttunen and Stuckman 1993) keeps a partition of the unit cube
``[0, 1]^dim`` into hyperrectangles, each with the objective's value at its
centre. Every iteration here

1. selects **all** potentially optimal rectangles: the rectangles on the
   lower-right convex hull of the points (size, value) for which some rate
   constant ``K > 0`` gives ``f_j - K d_j <= f_i - K d_i`` for every ``i`` and
   ``f_j - K d_j <= f_min - eps |f_min|`` (Jones' rule; ``eps`` default
   :data:`DEFAULT_EPS` = 0, as nlopt's DIRECT-L, see below);
2. asks for **all** their new centres at once: ``c +- delta e_i`` for every
   longest side ``i`` of each selected rectangle, ``delta`` a third of that
   side (2 points per divided side), in one batch;
3. when told the values, trisects every longest side of each selected
   rectangle, the side with the lowest ``min(f(c - delta e_i), f(c + delta e_i))``
   first (ties: the lower side index), so the best new centres keep the
   largest rectangles.

The first batch holds the cube's centre and its ``2 dim`` neighbours (the
centre's value does not change where they lie), so a run of budget ``n``
makes about ``n / batch`` calls, never one call per point.

Variants (``locally_biased``)
-----------------------------
- ``True``: DIRECT-L (Gablonsky and Kelley 2001). A rectangle's size is the
  length of its longest side, ``3^-k``, so the size classes are the levels
  ``k``, and at most **one** rectangle per size class is selected: among the
  class's lowest values, the one created first.
- ``False``: DIRECT as Jones wrote it. A rectangle's size is its diagonal,
  ``sqrt(p 9^-k + (dim - p) 9^-(k+1))`` with ``p`` sides of length ``3^-k``
  and the others ``3^-(k+1)``, and every rectangle of a class on the hull
  whose value equals the class's lowest is selected.

Jones and ``scipy.optimize.direct`` take ``eps = 1e-4``; nlopt's DIRECT-L, which wcopt
ran until now, takes 0. Measured on ``benchmarks/worstcase.py --known`` (12 problems
with known minima), ``eps = 0`` needs the same evaluations and calls to 0.1 % (1538
against 1534 over all 12, 182 calls each) but keeps refining the best rectangle: at the
budget it is within 1e-12 where ``1e-4`` stalls at 4e-5 (J^f of the paper's linear
model, as scipy's direct does), and its batches are larger (8.8 against 6.9 points on
that problem, 21.7 against 10 on the 1-D one): the refinement rides in the same calls.

Points on a hull edge (collinear) count as on the hull (Jones' rule has
``<=``). Rectangles whose longest side is ``3^-max_level`` are not divided
again; when no rectangle can be, the box is exhausted and the search stops.

Rules
-----
- **Budget.** ``nfev <= budget`` always. When the next iteration asks for
  more points than the budget leaves, its batch is **truncated**
  deterministically to the first ``budget - nfev`` points of its order
  (rectangles by value, then size class from the largest, then creation;
  within a rectangle its longest sides in index order, ``c - delta e_i``
  before ``c + delta e_i``). Sides with both points told are divided; a lone
  last point is evaluated (it counts and may be the best) but divides
  nothing. The search then stops: the budget is used up.
- **Non-finite values.** NaN counts as ``+inf``. For the hull, ``+inf``
  takes the value ``f_max + max(1, f_max - f_min)`` over the finite values
  of the iteration (0 when there are none), so a rectangle whose centre failed
  is the worst of its class and is still divided when its class is the
  largest. A value of ``-inf`` is the best there can be: the search stops.
- **Determinism.** No random numbers; the same told values give the same
  asks, bit for bit. Ties for the best point: the earlier evaluation stays.

Ask/tell
--------
:class:`DirectSearch` is the method; ``ask()`` gives a batch ``(n, dim)``,
``tell(values)`` takes its ``n`` values in the same order. Many searches can
run in lock-step, their asks concatenated into one call of a kernel.
:func:`batched_direct` is the loop over ask/tell with one function.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from wcopt.errors import SpecError
from wcopt.files.codec import decode_float, encode_float

__all__ = ["DEFAULT_EPS", "MAX_LEVEL", "STATUS_BUDGET", "STATUS_EXHAUSTED", "STATUS_MINUS_INF", "STATUS_RUNNING",
           "DirectResult", "DirectSearch", "batched_direct"]

#: ``eps`` of Jones' potential-optimality rule: 0, as nlopt's DIRECT-L (Jones and scipy: 1e-4).
DEFAULT_EPS = 0.0

#: A rectangle whose longest side is ``3**-MAX_LEVEL`` (about 1.2e-12 of the box) is not divided again.
MAX_LEVEL = 25

STATUS_RUNNING = -1     #: the search can go on
STATUS_BUDGET = 0       #: the evaluation budget was used up
STATUS_EXHAUSTED = 1    #: no rectangle can be divided any more
STATUS_MINUS_INF = 2    #: a value of -inf was told: nothing can be lower

_MESSAGES = {STATUS_RUNNING: "running", STATUS_BUDGET: "budget used", STATUS_EXHAUSTED: "box exhausted",
             STATUS_MINUS_INF: "a value of -inf was found"}


@dataclass(frozen=True, slots=True)
class DirectResult:
    """Outcome of a batched DIRECT run, in unit-cube coordinates.

    Attributes
    ----------
    x : ndarray, shape (dim,)
        Best point in ``[0, 1]^dim``, exactly the point whose value is ``fun``.
        Read-only.
    fun : float
        Best value told (NaN counted as ``+inf``); ``inf`` if none was finite.
    nfev : int
        Points evaluated (rows over all batches), at most the budget.
    nit : int
        Iterations, i.e. batches (calls of the objective).
    batch_sizes : tuple of int
        Points per batch, in order; they sum to ``nfev``.
    history : tuple of (int, float)
        ``(nfev, f)`` at every strict improvement of the best value: ``nfev``
        counts the evaluations up to and including the improving point.
    status : int
        :data:`STATUS_BUDGET`, :data:`STATUS_EXHAUSTED`,
        :data:`STATUS_MINUS_INF`, or :data:`STATUS_RUNNING` for a search
        stopped from outside.
    message : str
        The reason in words.
    locally_biased : bool
        DIRECT-L (``True``) or DIRECT (``False``).
    """

    x: np.ndarray
    fun: float
    nfev: int
    nit: int
    batch_sizes: tuple
    history: tuple
    status: int
    message: str
    locally_biased: bool = field(default=True)

    def __post_init__(self):
        x = np.array(self.x, dtype=float).reshape(-1)
        x.setflags(write=False)
        object.__setattr__(self, "x", x)

    def __eq__(self, other):
        if not isinstance(other, DirectResult):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    @property
    def mean_batch(self) -> float:
        """Mean points per batch (``nfev / nit``; 0 before the first batch)."""
        return self.nfev / self.nit if self.nit else 0.0

    def to_dict(self) -> dict:
        """JSON-safe form; floats as ``float.hex`` strings, so exact.

        Returns
        -------
        dict
            The field names as keys; ``x`` a list of hex strings, ``history``
            a list of ``[nfev, hex]`` pairs, ``batch_sizes`` a list of ints.
        """
        return {"x": [encode_float(v) for v in self.x], "fun": encode_float(self.fun), "nfev": int(self.nfev),
                "nit": int(self.nit), "batch_sizes": [int(b) for b in self.batch_sizes],
                "history": [[int(n), encode_float(f)] for n, f in self.history], "status": int(self.status),
                "message": str(self.message), "locally_biased": bool(self.locally_biased)}

    @classmethod
    def from_dict(cls, d: dict) -> "DirectResult":
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            As made by :meth:`to_dict`.

        Returns
        -------
        DirectResult
            The result, bit for bit.

        Raises
        ------
        SpecError
            On missing or unknown keys or values of the wrong type.
        """
        fields = set(cls.__dataclass_fields__)
        if set(d) != fields:
            raise SpecError(f"DirectResult: missing keys {sorted(fields - set(d))}, unknown keys {sorted(set(d) - fields)}")
        try:
            return cls(x=np.array([decode_float(v) for v in d["x"]], dtype=float), fun=decode_float(d["fun"]),
                       nfev=int(d["nfev"]), nit=int(d["nit"]), batch_sizes=tuple(int(b) for b in d["batch_sizes"]),
                       history=tuple((int(n), decode_float(f)) for n, f in d["history"]), status=int(d["status"]),
                       message=str(d["message"]), locally_biased=bool(d["locally_biased"]))
        except (TypeError, ValueError) as exc:
            raise SpecError(f"DirectResult: invalid value: {exc}") from None


@dataclass(frozen=True, slots=True)
class _Batch:
    """One asked batch: ``points`` (n, dim); pair ``j`` is rows ``offset + 2 j`` (minus) and ``+ 1`` (plus)."""

    points: np.ndarray
    offset: int                 # 1 when row 0 is the cube's centre (first batch), else 0
    pair_rect: np.ndarray       # (n_pairs,) rectangle of each pair
    pair_dim: np.ndarray        # (n_pairs,) side of each pair


def _check_int(name: str, v, lo: int, hi: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise SpecError(f"{name} must be an integer (got {v!r})")
    if v < lo or (hi is not None and v > hi):
        raise SpecError(f"{name} must be in [{lo}, {hi if hi is not None else 'inf'}) (got {v})")
    return int(v)


class DirectSearch:
    """Batched DIRECT / DIRECT-L on ``[0, 1]^dim`` as ask/tell.

    Parameters
    ----------
    dim : int
        Number of variables (>= 1).
    budget : int
        Most points ever asked (>= 1); the last batch is truncated to fit.
    locally_biased : bool
        DIRECT-L (default) or Jones' DIRECT (see the module docstring).
    eps : float
        Jones' ``eps`` (>= 0, dimensionless): a rectangle is selected only if
        it could improve on ``f_min`` by at least ``eps |f_min|``.
    max_level : int
        Rectangles with longest side ``3**-max_level`` are not divided
        (1 to 30).

    Raises
    ------
    SpecError
        On an argument out of range.

    Examples
    --------
    >>> s = DirectSearch(dim=2, budget=100)
    >>> while not s.done:
    ...     U = s.ask()
    ...     s.tell(((U - 0.7) ** 2).sum(axis=1))
    >>> res = s.result()
    >>> res.nfev, [round(float(v), 2) for v in res.x], res.batch_sizes[0]
    (100, [0.7, 0.7], 5)
    """

    def __init__(self, dim: int, budget: int, locally_biased: bool = True, eps: float = DEFAULT_EPS,
                 max_level: int = MAX_LEVEL) -> None:
        self.dim = _check_int("dim", dim, 1)
        self.budget = _check_int("budget", budget, 1)
        self.max_level = _check_int("max_level", max_level, 1, 30)
        if not (isinstance(eps, (int, float)) and math.isfinite(eps) and eps >= 0):
            raise SpecError(f"eps must be a finite number >= 0 (got {eps!r})")
        self.eps = float(eps)
        self.locally_biased = bool(locally_biased)
        self._thirds = 3.0 ** -np.arange(self.max_level + 2, dtype=float)
        cap = 64
        self._c = np.empty((cap, self.dim))
        self._f = np.empty(cap)
        self._lvl = np.zeros((cap, self.dim), dtype=np.int16)
        self._n = 0
        self.nfev = 0
        self.nit = 0
        self._sizes: list[int] = []
        self._history: list[tuple[int, float]] = []
        self._best_x = np.full(self.dim, 0.5)
        self._best_f = math.inf
        self._status = STATUS_RUNNING
        self._insert(np.full(self.dim, 0.5), math.inf, np.zeros(self.dim, dtype=np.int16))   # the cube, told later
        self._pending: _Batch | None = self._prepare(np.array([0]), first=True)

    # ------------------------------------------------------------------ public state
    @property
    def done(self) -> bool:
        """True once the budget is used, the box exhausted or ``-inf`` found."""
        return self._status != STATUS_RUNNING

    @property
    def status(self) -> int:
        """One of the ``STATUS_*`` codes (:data:`STATUS_RUNNING` while not done)."""
        return self._status

    @property
    def best(self) -> tuple[np.ndarray, float]:
        """The best point so far (a copy, shape (dim,)) and its value."""
        return self._best_x.copy(), self._best_f

    @property
    def n_rectangles(self) -> int:
        """Rectangles of the partition (each centre told once)."""
        return self._n

    def ask(self) -> np.ndarray:
        """The points to evaluate next.

        Returns
        -------
        ndarray, shape (n, dim)
            Points in ``[0, 1]^dim``; ``n = 0`` once :attr:`done`. Asking
            again before :meth:`tell` gives the same points.
        """
        if self._pending is None:
            return np.empty((0, self.dim))
        return self._pending.points.copy()

    def tell(self, values) -> None:
        """Take the values of the last asked points and divide.

        Parameters
        ----------
        values : array_like, shape (n,)
            The objective at the rows of the last :meth:`ask`, in order
            (dimensionless or the caller's unit); NaN counts as ``+inf``.

        Raises
        ------
        SpecError
            If nothing was asked or ``values`` has the wrong shape.
        """
        batch = self._pending
        if batch is None:
            raise SpecError("DirectSearch.tell: no batch was asked (the search is done)")
        v = np.asarray(values, dtype=float)
        n = batch.points.shape[0]
        if v.shape != (n,):
            raise SpecError(f"DirectSearch.tell: got values of shape {v.shape} for {n} asked points; expected ({n},)")
        v = np.where(np.isnan(v), math.inf, v)
        self._book(batch.points, v)
        if batch.offset:
            self._f[0] = v[0]
        self._divide_all(batch, v)
        self.nit += 1
        self._sizes.append(n)
        self._pending = None
        if self._best_f == -math.inf:
            self._status = STATUS_MINUS_INF
        elif self.nfev >= self.budget:
            self._status = STATUS_BUDGET
        else:
            self._pending = self._prepare(self._select(), first=False)

    def result(self) -> DirectResult:
        """The run so far as a :class:`DirectResult`.

        Returns
        -------
        DirectResult
            ``x``, ``fun``, ``nfev``, ``nit``, ``batch_sizes``, ``history``,
            ``status``, ``message``, ``locally_biased``.
        """
        return DirectResult(x=self._best_x.copy(), fun=float(self._best_f), nfev=self.nfev, nit=self.nit,
                            batch_sizes=tuple(self._sizes), history=tuple(self._history), status=self._status,
                            message=_MESSAGES[self._status], locally_biased=self.locally_biased)

    # ------------------------------------------------------------------ the partition
    def _insert(self, c: np.ndarray, f: float, lvl: np.ndarray) -> int:
        if self._n == self._f.size:
            cap = 2 * self._f.size
            self._c = np.concatenate([self._c, np.empty_like(self._c)])[:cap]
            self._f = np.concatenate([self._f, np.empty_like(self._f)])[:cap]
            self._lvl = np.concatenate([self._lvl, np.zeros_like(self._lvl)])[:cap]
        i = self._n
        self._c[i], self._f[i], self._lvl[i] = c, f, lvl
        self._n += 1
        return i

    def _book(self, points: np.ndarray, v: np.ndarray) -> None:
        """Count the evaluations; note every strict improvement of the best value."""
        for j in range(v.size):
            if v[j] < self._best_f:
                self._best_f = float(v[j])
                self._best_x = points[j].copy()
                self._history.append((self.nfev + j + 1, self._best_f))
        self.nfev += int(v.size)

    def _divide_all(self, batch: _Batch, v: np.ndarray) -> None:
        """Trisect the sides of every pair told in full, rectangle by rectangle, in the batch's order."""
        n_full = (v.size - batch.offset) // 2
        rect, dims = batch.pair_rect[:n_full], batch.pair_dim[:n_full]
        start = 0
        while start < n_full:
            stop = start
            while stop < n_full and rect[stop] == rect[start]:
                stop += 1
            rows = batch.offset + 2 * np.arange(start, stop)
            self._divide(int(rect[start]), dims[start:stop], batch.points[rows], v[rows],
                         batch.points[rows + 1], v[rows + 1])
            start = stop

    def _divide(self, r: int, dims: np.ndarray, u_minus: np.ndarray, f_minus: np.ndarray, u_plus: np.ndarray,
                f_plus: np.ndarray) -> None:
        """Trisect rectangle ``r`` along ``dims``: the lowest ``min(f-, f+)`` first, so its centres keep the most."""
        order = np.argsort(np.minimum(f_minus, f_plus), kind="stable")
        lvl = self._lvl[r].copy()
        for j in order:
            lvl[dims[j]] += 1
            self._insert(u_minus[j], float(f_minus[j]), lvl)
            self._insert(u_plus[j], float(f_plus[j]), lvl)
        self._lvl[r] = lvl

    # ------------------------------------------------------------------ selection
    def _hull_values(self, f: np.ndarray) -> np.ndarray:
        """Values for the hull: ``+inf`` as ``f_max + max(1, f_max - f_min)`` of the finite ones."""
        finite = np.isfinite(f)
        if finite.all():
            return f
        if not finite.any():
            return np.zeros_like(f)
        f_max, f_min = float(f[finite].max()), float(f[finite].min())
        stand_in = f_max + max(1.0, f_max - f_min)
        return np.where(finite, f, stand_in if math.isfinite(stand_in) else f_max)

    def _select(self) -> np.ndarray:
        """The potentially optimal rectangles, in the batch's order (empty when none can be divided)."""
        n, dim = self._n, self.dim
        lvl = self._lvl[:n]
        k = lvl.min(axis=1)
        idx = np.flatnonzero(k < self.max_level)
        if idx.size == 0:
            return idx
        fh_all = self._hull_values(self._f[:n])
        f_min = float(fh_all.min())
        kk = k[idx].astype(np.int64)
        fh = fh_all[idx]
        if self.locally_biased:
            key = kk
            d = self._thirds[kk]
        else:
            p = (lvl[idx] == kk[:, None]).sum(axis=1)
            key = kk * (dim + 1) + (dim - p)             # grows as the diagonal shrinks
            d = np.sqrt(p * self._thirds[kk] ** 2 + (dim - p) * self._thirds[kk + 1] ** 2)
        order = np.lexsort((idx, fh, -key))              # size ascending, then value, then creation
        key_s, fh_s, d_s, idx_s = key[order], fh[order], d[order], idx[order]
        first = np.flatnonzero(np.r_[True, key_s[1:] != key_s[:-1]])       # one representative per class
        rd, rf = d_s[first], fh_s[first]
        chosen = self._on_hull(rd, rf, f_min)
        if self.locally_biased:
            picked = idx_s[first[chosen]]
        else:
            ends = np.r_[first[1:], key_s.size]
            picked = np.concatenate([idx_s[first[c]:ends[c]][fh_s[first[c]:ends[c]] == rf[c]] for c in chosen])
        fk = np.lexsort((picked, key[np.searchsorted(idx, picked)], fh_all[picked]))
        return picked[fk]

    def _on_hull(self, rd: np.ndarray, rf: np.ndarray, f_min: float) -> list[int]:
        """Classes (by position, size ascending) on the lower-right hull that pass Jones' eps test."""
        start = rf.size - 1 - int(np.argmin(rf[::-1]))          # the lowest value; of ties, the largest
        hull: list[int] = []
        for j in range(start, rf.size):
            while len(hull) >= 2:
                o, a = hull[-2], hull[-1]
                cross = (rd[a] - rd[o]) * (rf[j] - rf[o]) - (rf[a] - rf[o]) * (rd[j] - rd[o])
                if cross < 0:                                     # a above the segment o-j
                    hull.pop()
                else:
                    break
            hull.append(j)
        target = f_min - self.eps * abs(f_min)
        chosen = []
        for pos, j in enumerate(hull):
            if pos == len(hull) - 1:
                chosen.append(j)                                  # the largest class: any K large enough
                continue
            nxt = hull[pos + 1]
            k_high = (rf[nxt] - rf[j]) / (rd[nxt] - rd[j])
            if k_high > 0 and rf[j] - k_high * rd[j] <= target:
                chosen.append(j)
        return chosen

    def _prepare(self, rects: np.ndarray, first: bool) -> _Batch | None:
        """The batch dividing ``rects`` (all their longest sides), truncated to the budget left."""
        if rects.size == 0:
            self._status = STATUS_EXHAUSTED
            return None
        pair_rect, pair_dim, rows = [], [], []
        if first:
            rows.append(self._c[0].copy())
        for r in rects:
            lvl = self._lvl[r]
            k = int(lvl.min())
            delta = self._thirds[k + 1]
            for i in np.flatnonzero(lvl == k):
                c = self._c[r]
                lo, hi = c.copy(), c.copy()
                lo[i] -= delta
                hi[i] += delta
                rows.extend((lo, hi))
                pair_rect.append(int(r))
                pair_dim.append(int(i))
        points = np.array(rows)[: self.budget - self.nfev]
        return _Batch(points=points, offset=int(first), pair_rect=np.array(pair_rect, dtype=np.int64),
                      pair_dim=np.array(pair_dim, dtype=np.int64))


def batched_direct(fun_batch, dim: int, budget: int, locally_biased: bool = True, eps: float = DEFAULT_EPS,
                   max_level: int = MAX_LEVEL) -> DirectResult:
    """Minimize over the unit cube with batched DIRECT(-L), one call per iteration.

    Parameters
    ----------
    fun_batch : callable
        ``fun_batch(U) -> array, shape (n,)`` for ``U`` of shape (n, dim) in
        ``[0, 1]^dim`` (any unit; ``+inf`` allowed, NaN counts as ``+inf``).
    dim : int
        Number of variables (>= 1).
    budget : int
        Most evaluations (>= 1); never exceeded (the last batch is truncated).
    locally_biased : bool
        DIRECT-L (default) or Jones' DIRECT.
    eps : float
        Jones' ``eps`` (>= 0, dimensionless).
    max_level : int
        Rectangles with longest side ``3**-max_level`` are not divided.

    Returns
    -------
    DirectResult
        ``x``, ``fun``, ``nfev``, ``nit``, ``batch_sizes``, ``history``,
        ``status``, ``message``, ``locally_biased``.

    Raises
    ------
    SpecError
        On an argument out of range or a ``fun_batch`` result of the wrong
        shape.

    Examples
    --------
    >>> res = batched_direct(lambda U: np.abs(U - 0.3).sum(axis=1), dim=3, budget=300)
    >>> res.nfev <= 300, [round(float(v), 3) for v in res.x], res.nit < 40
    (True, [0.3, 0.3, 0.3], True)
    """
    search = DirectSearch(dim, budget, locally_biased=locally_biased, eps=eps, max_level=max_level)
    while not search.done:
        U = search.ask()
        search.tell(np.asarray(fun_batch(U), dtype=float))
    return search.result()

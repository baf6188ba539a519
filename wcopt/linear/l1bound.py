"""Proven brackets J^f <= upper and J^d >= lower for linear models (L1 gains).

For a :class:`~wcopt.model.LinearModel` (through
:class:`~wcopt.adapter.LinearAdapter`) the simulated residual is exactly
linear in its inputs: with the zero-order-hold system ``(Ad, Bd, C, D)`` of
plant and filter bank at the plant parameters p (the filter at nominal, as
:class:`wcopt.simulate.Simulator` builds it), ``r[k] = sum_i h_i w[k - i]``,
``h_0 = D``, ``h_i = C Ad^(i-1) Bd``, on the frames ``k = 0..N`` of
:func:`wcopt.simulate.time_grid`. theta is :func:`wcopt.evaluate.narendra`;
for each frame k it is a seminorm of the sequence r, so

* ``theta_k(a + b) <= theta_k(a) + theta_k(b)`` and
  ``theta_k(a + b) >= theta_k(a) - theta_k(b)`` (triangle inequalities);
* ``theta_k(r) <= K max_m |r_m|`` with the exact discrete gain
  ``K = alpha + beta c (1 - w^N)/(1 - w)`` (:func:`theta_gain`), since
  ``z_k = c sum_{m<k} w^(k-1-m) |r_m|``;
* ``max_k |r_k| <= A sum_{i=0}^{N} |h_i|`` for every input with
  ``|w_k| <= A`` (a finite sum over the horizon: exact, no tail).

**J^f upper bound** of residual j: the max over the families that must not
fire r_j (fault-free, and faults i with S-bar[j, i] = 0), over the family's
whole box, of ``K (A L_u(p) + F L_f(p) + z sigma(p))``: ``A`` the largest
|command amplitude| the family allows (this class holds every step and
doublet), ``F`` a sound bound of |f(t)| over the horizon (bias/step
``|amplitude|``; ramp ``min(|rate| (t_N - onset), limit)``; drift
``|amplitude| (1 - exp(-(t_N - onset)/tau))``), ``L = sum_i |h_i|``, and for
the Gaussian noise ``sigma(p)^2 = sum_ch (scale std_ch)^2 sum_i h_ch,i^2``
(the largest variance of ``r_n[k]``) with ``2 (N + 1) Phi(-z) = p``: a union
bound over frames and sign gives ``max_k |r_n[k]| <= z sigma`` with
probability at least ``1 - p`` for each scenario (any fixed parameters,
command and fault; not uniformly over the box). Noise scale 0: z sigma = 0
and the bound is deterministic.

**J^d lower bound** of residual j (faults with S-bar[j, i] = 1): the min over
the family's box and its detection-window frames of
``theta_k(r_f) - K (A L_u + z sigma)`` (reverse triangle inequality; r_f
the fault's own response, computed at sub-box centres), with
the same probability statement; None ("not proven") when it is <= 0 or when
a fault parameter other than the amplitude is searched.

**Certified max/min over the parameter box** (adaptive bisection,
:func:`certify_l1`). Hypothesis, checked: the connected continuous matrices
``M(p) = (A, B, C, D)`` are multi-affine in the searched plant parameters
(affine in each; ``kp*ka`` is, ``1/m`` is not), tested against the
interpolation of the box's corners at the centre and seeded random points
(relative 1e-9); a model that fails is "not proven". Then on a sub-box with
centre c:

1. *Structure.* An entry of M zero at every vertex is zero on the sub-box.
   The states O a residual can see (closure of its observed states under
   predecessors in A's pattern) satisfy ``A[O, not O] = 0``, so its response
   depends on the O block only, before and after the zero-order hold; a
   residual whose O block does not vary has ``h(p) = h(c)`` exactly (paper:
   r3, r4, r6 do not see the plant state).
2. *One frame.* With ``dM`` the vertex sup of ``|M(v) - M(c)|``
   (elementwise, ``M = [[A, B], [0, 0]]``; the vertex max, since a convex
   function of a multi-affine map peaks at a vertex), ``Mbar = |M(c)| + dM``
   and ``E(p) = expm(M(p) T)``, variation of constants and
   ``|expm(X t)| <= expm(|X| t)`` give elementwise
   ``|E(p) - E(c)| <= T expm(Mbar T) dM expm(Mbar T)``: bounds EA of
   ``|dAd|`` and EB of ``|dBd|``.
3. *Horizon.* With ``x_p[l] = Ad(p)^l b(p)``, ``beta_l = ||x_c[l]||_inf``,
   ``g_l = ||Ad(c)^l||_inf``, ``G = sum g_l``, ``Y_l = |c Ad(c)^l|``,
   ``GA_k = sum_{l<=k} ||Y_l EA||_1``, ``e_A = ||EA||_inf`` and
   ``e_b = max_i EB_iq``, the telescoping identity
   ``Ad(p)^m - Ad(c)^m = sum_l Ad(c)^(m-1-l) dA Ad(p)^l`` and a
   finite-horizon small gain (valid when ``e_A G < 1``) give, for every p
   in the sub-box,

       sum_i |h_i(p) - h_i(c)| <= e_d + e_c (sum beta + S_E)
                                  + sum_l beta_l GA_(N-2-l) + GA_(N-2) S_E + sum_l Y_l EB,
       S_E = (e_b G + e_A G sum beta) / (1 - e_A G),

   ``e_c`` and ``e_d`` the vertex sups of ``||dc||_1`` and ``|dd|``. Then
   ``L(p) <= L(c) + that``, ``||h(p)||_2 <= ||h(c)||_2 + that``, and on the
   detection side ``theta_k(r_f(p)) >= theta_k(r_f(c)) - K F that``.

Bisection stops when the certified value is within ``rtol`` of the best
centre value, or at ``max_boxes`` (then the looser certified value is
reported; it is still sound).

**Rounding.** The centre quantities are computed in floating point (scipy
``expm``, matrix powers by doubling). Each L gets an absolute allowance
``s (|d| + sum_l gamma_l ||b||_inf)``, ``s = max(1e-11, 5 N n 2^-53)`` (a
bound of the |h| sums, whose rounding is of order ``N n 2^-53``: about
2e-12 for 2,000 frames and 9 states, and growing with the horizon), the
elementwise exponential bounds a relative 1e-6, and every final bound a
relative ``ROUNDING_SLACK`` (1e-10). This is an allowance, not interval
arithmetic.

**Cost.** Per sub-box the work is O(N log N) in the frames N: the matrix
powers in log2 N batched products, and the detection side's fault responses
``r_f = h * f`` by FFT (:func:`fft_convolve`) on the frames from the fault's
first nonzero one to the window's end, for the residuals whose J^d uses
them, once per distinct unit signal. Each FFT output is within a stated
bound E of the exact convolution of the same floating-point h and f
(:func:`fft_error_bound`, from the standard FFT error analysis, with a
safety factor 4); the window minimum is lowered by ``K E`` (K the gain of
theta over those frames), so the bracket stays a proof (E is of order
1e-9 relative here, far below the bisection's ``rtol``).
``convolution="direct"`` keeps the O(N^2) numpy.convolve, the reference.
"""

from __future__ import annotations

import contextlib
import ctypes
import heapq
import itertools
import math
import time
from dataclasses import asdict, dataclass, replace
from typing import Callable, Mapping

import numpy as np
from scipy.linalg import expm
from scipy.stats import norm

from wcopt.model.base import Model
from wcopt.model.contract import window_frames
from wcopt.model.evaluate import narendra
from wcopt.linear.signals import FAULT_KINDS, fault_signal
from wcopt.linear.simulate import Simulator, time_grid
from wcopt.scenarios import Side

__all__ = ["ProvenBound", "GainCertificate", "prove_bracket", "certify_l1", "impulse_response", "theta_gain",
           "noise_quantile", "ROUNDING_SLACK", "multi_affine_reason", "fft_convolve", "fft_error_bound"]

#: Relative rounding allowance on every proven figure [-].
ROUNDING_SLACK = 1e-10
#: Least rounding allowance of each L1 sum, times its norm scale |d| + sum_l ||c Ad^l||_1 ||b||_inf [-]
#: (an a priori rounding estimate is N n 2^-53, about 2e-12 for 2,000 frames and 9 states; :func:`_sum_slack`).
_SUM_SLACK = 1e-11
#: Safety factor on the FFT rounding bound of :func:`fft_error_bound` (real transforms, mixed passes) [-].
_FFT_SAFETY = 4.0
#: Least interval between two progress calls of a proof [s].
_TICK_S = 2.0
#: Relative tolerance of the multi-affinity check of the plant's matrices [-].
_AFFINE_RTOL = 1e-9
#: Random points of the multi-affinity check (seeded).
_AFFINE_POINTS = 6
#: Most searched plant parameters (2^n vertices per sub-box).
_MAX_DIMS = 6
_METHOD = ("L1 gain of the exact ZOH impulse response over the horizon, certified over the parameter box "
           "by bisection with a small-gain perturbation bound (multi-affine plant matrices)")


def theta_gain(alpha: float, beta: float, gamma: float, sample_time_s: float, n_frames: int) -> float:
    """Exact discrete gain K with theta_k <= K max_m |r_m| over n_frames frames.

    Parameters
    ----------
    alpha : float
        Weight of |r| [-].
    beta : float
        Weight of the forgetting integral [1/s].
    gamma : float
        Forgetting factor [1/s].
    sample_time_s : float
        Frame T [s].
    n_frames : int
        Frames 0..N of the horizon (N + 1).

    Returns
    -------
    float
        ``alpha + beta c (1 - w^N)/(1 - w)``, ``w = exp(-gamma T)``,
        ``c = (1 - w)/gamma`` as in :func:`wcopt.evaluate.narendra` [-].

    Examples
    --------
    >>> round(theta_gain(0.2, 0.2, 0.2, 0.01, 2001), 4)   # 0.2 + (1 - exp(-4))
    1.1817
    """
    gt = gamma * sample_time_s
    c = -math.expm1(-gt) / gamma
    steps = max(int(n_frames) - 1, 0)
    return alpha + beta * c * (-math.expm1(-gt * steps)) / (-math.expm1(-gt))


def noise_quantile(p: float, n_frames: int) -> float:
    """z with 2 n_frames Phi(-z) = p (union bound over frames and sign).

    Parameters
    ----------
    p : float
        Allowed probability that the noise bound fails, per scenario (0 < p < 1).
    n_frames : int
        Frames of the horizon.

    Returns
    -------
    float
        z [-].

    Examples
    --------
    >>> round(noise_quantile(1e-3, 2001), 3)
    5.026
    """
    if not 0.0 < p < 1.0:
        raise ValueError(f"p must be in (0, 1), got {p}")
    return float(norm.isf(p / (2.0 * n_frames)))


@dataclass(frozen=True, slots=True)
class GainCertificate:
    """A certified max over a box (:func:`certify_l1`).

    Attributes
    ----------
    upper : float
        Proven upper bound of the quantity over the box (its unit).
    best : float
        Largest value found at a sub-box centre (a lower bound of the max).
    best_point : tuple of float
        That centre, in the box's parameter order (model units).
    n_boxes : int
        Sub-boxes evaluated.
    converged : bool
        ``upper <= best (1 + rtol)`` reached within the budget.
    """

    upper: float
    best: float
    best_point: tuple
    n_boxes: int
    converged: bool

    def to_dict(self) -> dict:
        """JSON-safe fields."""
        return {**asdict(self), "best_point": list(self.best_point)}

    @classmethod
    def from_dict(cls, d: Mapping) -> "GainCertificate":
        """Inverse of :meth:`to_dict`."""
        return cls(float(d["upper"]), float(d["best"]), tuple(d["best_point"]), int(d["n_boxes"]),
                   bool(d["converged"]))


@dataclass(frozen=True, slots=True)
class ProvenBound:
    """The proven side of one residual's bracket.

    Attributes
    ----------
    residual : str
        Residual name.
    unit : str
        Its unit (of every figure here).
    j_false_upper : float or None
        Proven upper bound of J^f_j (None: not proven, see ``j_false_reason``).
    j_false_reason : str
        Why not proven ("" when proven; "not converged: ..." when the budget
        left a looser, still sound, bound).
    j_false_family : str
        Family attaining the upper bound.
    j_false_parts : tuple of float
        (command, fault, noise) terms of that bound, each ``K x`` its L1 or
        noise term, before the relative rounding slack.
    j_detect_lower : float or None
        Proven lower bound of J^d_j (None: not proven).
    j_detect_reason : str
        "not proven: ..." when None, else "".
    j_detect_family : str
        Family attaining the lower bound ("" when none).
    probability : float
        p: each noise term holds with probability >= 1 - p per scenario (0: no noise, deterministic).
    statement : str
        One sentence: what the bounds cover.
    method : str
        How they are proven.
    n_boxes : int
        Parameter sub-boxes newly evaluated for this residual (sub-boxes are
        cached and shared by the residuals, in order).
    time_s : float
        Wall time of this residual's proof [s].
    """

    residual: str
    unit: str
    j_false_upper: float | None
    j_false_reason: str
    j_false_family: str
    j_false_parts: tuple
    j_detect_lower: float | None
    j_detect_reason: str
    j_detect_family: str
    probability: float
    statement: str
    method: str
    n_boxes: int
    time_s: float

    def bracket(self, found: float) -> tuple[float, float, float]:
        """J^f bracket [found, proven] and its width relative to found.

        Parameters
        ----------
        found : float
            J^f_j a search found (residual unit).

        Returns
        -------
        tuple of float
            ``(found, upper, (upper - found)/|found|)``; upper nan and width
            nan when not proven, width inf for found 0 < upper, 0 for 0 = upper.
        """
        hi = math.nan if self.j_false_upper is None else float(self.j_false_upper)
        return (float(found), hi, _rel_width(float(found), hi))

    def detect_bracket(self, found: float) -> tuple[float, float, float]:
        """J^d bracket [proven, found] and its width relative to found (nan when not proven)."""
        lo = math.nan if self.j_detect_lower is None else float(self.j_detect_lower)
        return (lo, float(found), _rel_width(lo, float(found)) if self.j_detect_lower is not None else math.nan)

    def to_dict(self) -> dict:
        """JSON-safe fields."""
        return {**asdict(self), "j_false_parts": list(self.j_false_parts)}

    @classmethod
    def from_dict(cls, d: Mapping) -> "ProvenBound":
        """Inverse of :meth:`to_dict`."""
        return cls(**{**d, "j_false_parts": tuple(d["j_false_parts"])})


def _rel_width(lo: float, hi: float) -> float:
    if math.isnan(hi) or math.isnan(lo):
        return math.nan
    if lo == 0.0:
        return 0.0 if hi == 0.0 else math.inf
    return (hi - lo) / abs(lo)


# ----------------------------------------------------------------------------------------- sub-box data


@dataclass(frozen=True, slots=True)
class _Box:
    """Impulse-response sums at a sub-box centre and their perturbation bounds.

    ``L``, ``l2``, ``D``, ``slack``: shape (n_residuals, n_inputs) over the
    plant's inputs: sum |h| [r/w], sqrt(sum h^2), the bound of
    sum |h(p) - h(c)| over the sub-box, the rounding allowance.
    ``wmin``: per fault signal, shape (n_residuals,), min theta over its
    window of the unit-amplitude fault response at the centre.
    """

    centre: tuple
    L: np.ndarray
    l2: np.ndarray
    D: np.ndarray
    slack: np.ndarray
    wmin: tuple


def _norm_inf(M: np.ndarray) -> float:
    return float(np.abs(M).sum(axis=-1).max(initial=0.0))


class _Prover:
    """Sub-box evaluations of one model and horizon, cached by box.

    ``signals``: one entry per distinct unit fault signal (:func:`_terms`),
    ``(input column, unit samples, k0, k1, alpha, beta, gamma)``; ``rows``:
    per signal, the residuals whose detection side uses it (the others'
    window minima are nan, never read); ``convolution``: "fft"
    (:func:`fft_convolve`, O(N log N) with its stated rounding bound) or
    "direct" (:func:`numpy.convolve`, O(N^2): the reference).
    ``progress``: called with the number of sub-boxes evaluated so far, at
    most every :data:`_TICK_S` seconds.
    """

    def __init__(self, model, duration_s: float, signals=(), rows=None, convolution: str = "fft",
                 progress: Callable[[int], None] | None = None):
        if convolution not in ("fft", "direct"):
            raise ValueError(f"convolution must be 'fft' or 'direct', got {convolution!r}")
        self.model = model
        self.dt = float(model.frame_s)
        self.t = time_grid(duration_s, self.dt)
        self.n_frames = self.t.size
        self.sim = Simulator(model.linear, self.dt, "numpy")
        self.nr = len(model.residuals)
        rows = [tuple(range(self.nr))] * len(signals) if rows is None else rows
        self.signals = tuple(_Signal.of(s, tuple(r), self.dt) for s, r in zip(signals, rows))
        self.convolution = convolution
        self.cache: dict = {}
        self.progress = progress
        self._tick = time.perf_counter()

    def system(self, values: Mapping[str, float]):
        """(continuous connected system, Ad, Bd) at plant parameter values."""
        key = tuple(sorted(self.sim.parameter_values((), tuple(values.items())).items()))
        _, sys, Ad, Bd = self.sim.system((), key)
        return sys, Ad, Bd

    def box(self, fixed: Mapping[str, float], names: tuple, lo: tuple, hi: tuple) -> _Box:
        key = (tuple(sorted(fixed.items())), names, lo, hi)
        if key not in self.cache:
            self.cache[key] = self._evaluate(dict(fixed), names, np.array(lo), np.array(hi))
            if self.progress is not None and time.perf_counter() - self._tick >= _TICK_S:
                self._tick = time.perf_counter()
                self.progress(len(self.cache))
        return self.cache[key]

    def _evaluate(self, fixed, names, lo, hi) -> _Box:
        c = 0.5 * (lo + hi)
        sys, Ad, Bd = self.system({**fixed, **dict(zip(names, c))})
        nr, m = self.nr, sys.B.shape[1]
        verts = [self.system({**fixed, **dict(zip(names, v))})[0]
                 for v in (itertools.product(*zip(lo, hi)) if names else ())]
        pattern = sum((np.abs(v.A) for v in verts), np.abs(sys.A)) > 0
        seen = sum((np.abs(v.C[:nr]) for v in verts), np.abs(sys.C[:nr])) > 0
        out = {k: np.zeros((nr, m)) for k in ("D", "slack")}
        h = np.zeros((nr, m, self.n_frames))
        groups: dict = {}
        for j in range(nr):
            groups.setdefault(_observed(pattern, seen[j]), []).append(j)
        for states, rows in groups.items():
            idx = list(states)
            sub = _Sub(sys.A[np.ix_(idx, idx)], sys.B[idx], sys.C[np.ix_(rows, idx)], sys.D[rows])
            subs = [_Sub(v.A[np.ix_(idx, idx)], v.B[idx], v.C[np.ix_(rows, idx)], v.D[rows]) for v in verts]
            hs, seq = _impulse(Ad[np.ix_(idx, idx)], Bd[idx], sub.C, sub.D, self.n_frames)
            h[rows] = hs
            out["D"][rows] = _perturbation(seq, _deltas(sub, subs, self.dt), self.n_frames - 1)
            out["slack"][rows] = _sum_slack(self.n_frames - 1, len(idx)) * (
                np.abs(sub.D) + seq["gamma"].sum(axis=1)[:, None] * seq["beta"].max(axis=1, initial=0.0)[None, :])
        wmin = tuple(self._window_min(h[:, s.column], s) for s in self.signals)
        return _Box(tuple(c), np.abs(h).sum(axis=2), np.sqrt((h * h).sum(axis=2)), out["D"], out["slack"], wmin)

    def _window_min(self, h: np.ndarray, s: "_Signal") -> np.ndarray:
        """Lower bound of min theta over the signal's window of its unit response, per residual (nan: unused row).

        ``h``: shape (n_residuals, n_frames), the impulse response from the
        signal's input. The response is needed on frames 0..k1 only, and is
        zero before the signal's first nonzero frame k_on: frame
        ``k_on + i`` is ``sum_(l <= i) h_l f_(k_on + i - l)``. With the FFT
        its rounding bound E (:func:`fft_convolve`) is taken off, times the
        gain of theta over those frames (triangle inequality:
        ``|theta_k(r') - theta_k(r)| <= K max_m |r'_m - r_m|``).
        """
        out = np.full(self.nr, np.nan)
        rows = list(s.rows)
        if not rows:
            return out
        r = np.zeros((len(rows), s.k1 + 1))
        err = np.zeros(len(rows))
        if s.length > 0:
            seg = h[rows, :s.length]
            if self.convolution == "fft":
                r[:, s.k_on:], err = fft_convolve(seg, s.samples, s.spectrum)
            else:
                r[:, s.k_on:] = np.stack([np.convolve(a, s.samples)[:s.length] for a in seg])
        theta = narendra(r, s.alpha, s.beta, s.gamma, self.dt)
        out[rows] = theta[:, s.k0:s.k1 + 1].min(axis=1) - s.gain * err
        return out


@dataclass(frozen=True, slots=True)
class _Signal:
    """A unit fault signal as the window minima need it: its segment k_on..k1 and that segment's spectrum."""

    column: int            # plant input
    k_on: int              # first nonzero frame (k1 + 1 when none up to k1)
    k0: int                # detection window, frames
    k1: int
    alpha: float
    beta: float
    gamma: float
    rows: tuple            # residuals that use it
    samples: np.ndarray    # f[k_on..k1]
    spectrum: np.ndarray   # its rfft, length n_fft (or empty)
    gain: float            # K of theta over frames 0..k1

    @property
    def length(self) -> int:
        """Frames k_on..k1."""
        return self.samples.size

    @classmethod
    def of(cls, entry: tuple, rows: tuple, dt: float) -> "_Signal":
        """From a ``(column, unit samples, k0, k1, alpha, beta, gamma)`` entry of :func:`_terms`."""
        col, unit, k0, k1, a, b, g = entry
        k1 = int(k1)
        head = np.asarray(unit, dtype=float)[:k1 + 1]
        nz = np.flatnonzero(head)
        k_on = int(nz[0]) if nz.size else k1 + 1
        samples = np.array(head[k_on:])
        spectrum = np.fft.rfft(samples, _fft_size(samples.size)) if samples.size else np.zeros(0, complex)
        return cls(int(col), k_on, int(k0), k1, float(a), float(b), float(g), rows, samples, spectrum,
                   theta_gain(a, b, g, dt, k1 + 1))


def _fft_size(m: int) -> int:
    """The power of two n >= 2 m - 1: a circular convolution of that length is the linear one on m frames."""
    return 1 << max(2 * m - 2, 1).bit_length()


def fft_error_bound(n_fft: int, a1, a2, b1: float, b2: float):
    """Bound of the rounding of one output of :func:`fft_convolve`, from the standard FFT error analysis.

    Higham, *Accuracy and Stability of Numerical Algorithms* (2nd ed.),
    Thm 24.2: a radix-2 FFT of length n computes ``y = F x`` with
    ``||y' - y||_2 <= eps ||y||_2``, ``eps = L eta/(1 - L eta)``,
    ``L = log2 n``, ``eta = mu + gamma_4 (sqrt 2 + mu)``, ``mu`` the error
    of the twiddle factors (taken as 2 u, u = 2^-53) and
    ``gamma_4 = 4u/(1 - 4u)``. With ``A = F a``, ``||A||_2 = sqrt(n) ||a||_2``,
    ``||A||_inf <= ||a||_1``, a complex product's rounding ``<= sqrt 2 gamma_2
    < 3u`` and the inverse's scaling by 1/n (u), the computed circular
    convolution z' of a and b satisfies, for every output k,

        |z'_k - z_k| <= ||z' - z||_2
                     <= (1 + 2 eps) [(2 eps + 4 u)(||a||_2 ||b||_1 + ||a||_1 ||b||_2)
                                     + eps^2 sqrt(n) ||a||_2 ||b||_2],

    z the exact convolution of the same floating-point a and b. The real
    transforms (rfft/irfft: a half-length complex FFT and a pass of
    twiddles; the real part of the inverse, which does not increase the
    error) are covered by the factor :data:`_FFT_SAFETY` (4) on the whole.
    This is the allowance taken off every window minimum; the tests check
    it against a long-double direct convolution.

    Parameters
    ----------
    n_fft : int
        Transform length n (a power of two).
    a1, a2 : float or ndarray
        ||a||_1 and ||a||_2 of the first sequence (the impulse responses; per row).
    b1, b2 : float
        ||b||_1 and ||b||_2 of the second (the fault signal).

    Returns
    -------
    float or ndarray
        The bound, in the unit of a times b.

    Examples
    --------
    >>> e = fft_error_bound(4096, 1.0, 1.0, 2000.0, 45.0)
    >>> bool(1e-12 < e < 1e-9)
    True
    """
    u = 2.0 ** -53
    L = math.log2(n_fft)
    eta = 2.0 * u + 4.0 * u / (1.0 - 4.0 * u) * (math.sqrt(2.0) + 2.0 * u)
    eps = L * eta / (1.0 - L * eta)
    a1, a2 = np.asarray(a1, dtype=float), np.asarray(a2, dtype=float)
    lead = (2.0 * eps + 4.0 * u) * (a2 * b1 + a1 * b2)
    return _FFT_SAFETY * (1.0 + 2.0 * eps) * (lead + eps * eps * math.sqrt(n_fft) * a2 * b2)


def fft_convolve(a: np.ndarray, b: np.ndarray, b_spectrum: np.ndarray | None = None) -> tuple:
    """First m outputs of the linear convolutions of the rows of a with b, by FFT, and their rounding bound.

    Parameters
    ----------
    a : ndarray, shape (n_rows, m)
        Sequences (e.g. impulse responses), frames along the last axis.
    b : ndarray, shape (m,)
        One sequence (e.g. a fault signal).
    b_spectrum : ndarray, optional
        ``numpy.fft.rfft(b, n)`` with n = the power of two >= 2 m - 1
        (computed when not given).

    Returns
    -------
    tuple of ndarray
        ``(z, bound)``: z shape (n_rows, m), ``z[i, k] = sum_(l <= k) a[i, l] b[k - l]``
        up to rounding; bound shape (n_rows,), :func:`fft_error_bound` of each
        row (every output of row i is within ``bound[i]`` of the exact
        convolution of the floating-point inputs).

    Examples
    --------
    >>> z, e = fft_convolve(np.array([[1.0, 2.0, 3.0]]), np.array([1.0, 1.0, 1.0]))
    >>> np.round(z, 12).tolist(), bool(e[0] < 1e-12)
    ([[1.0, 3.0, 6.0]], True)
    """
    a = np.atleast_2d(np.asarray(a, dtype=float))
    b = np.asarray(b, dtype=float)
    m = b.size
    n = _fft_size(m)
    B = np.fft.rfft(b, n) if b_spectrum is None else b_spectrum
    z = np.fft.irfft(np.fft.rfft(a, n, axis=-1) * B, n, axis=-1)[:, :m]
    bound = fft_error_bound(n, np.abs(a).sum(axis=-1), np.sqrt((a * a).sum(axis=-1)),
                            float(np.abs(b).sum()), float(np.sqrt(b @ b)))
    return z, bound


def _sum_slack(steps: int, n_states: int) -> float:
    """Rounding allowance coefficient of the |h| sums: :data:`_SUM_SLACK`, or 5 N n 2^-53 on long horizons."""
    return max(_SUM_SLACK, 5.0 * steps * n_states * 2.0 ** -53)


@dataclass(frozen=True, slots=True)
class _Sub:
    """Continuous (A, B, C, D) of the states a group of residuals observes."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def _observed(pattern: np.ndarray, seen: np.ndarray) -> tuple:
    """States that can reach a residual: the predecessors' closure of its observed states in A's pattern.

    The closure O has ``A[O, not O] = 0`` over the sub-box (zero at every
    vertex of a multi-affine map), so the residual's response depends on
    ``A[O, O]``, ``B[O]``, ``C[:, O]`` and ``D`` only, in continuous time
    and after a zero-order hold alike.
    """
    keep = set(np.flatnonzero(seen).tolist())
    todo = list(keep)
    while todo:
        k = todo.pop()
        for i in np.flatnonzero(pattern[k]).tolist():
            if i not in keep:
                keep.add(i)
                todo.append(i)
    return tuple(sorted(keep))


def _deltas(centre: _Sub, vertices: list, T: float) -> dict:
    """Elementwise bounds of |dAd|, |dBd| and bounds of ||dc_j||_1, |dd_jq| over the sub-box.

    With ``dM`` the elementwise sup of |M(v) - M(c)| over the vertices and
    ``Mbar = |M(c)| + dM`` (``M = [[A, B], [0, 0]]``), variation of
    constants and ``|expm(X t)| <= expm(|X| t)`` give
    ``|E(p) - E(c)| <= T expm(Mbar T) dM expm(Mbar T)`` elementwise.
    """
    n, m = centre.B.shape
    nr = centre.C.shape[0]
    dM = np.zeros((n + m, n + m))
    dc, dd = np.zeros(nr), np.zeros((nr, m))
    for v in vertices:
        dM[:n, :n] = np.maximum(dM[:n, :n], np.abs(v.A - centre.A))
        dM[:n, n:] = np.maximum(dM[:n, n:], np.abs(v.B - centre.B))
        dc = np.maximum(dc, np.abs(v.C - centre.C).sum(axis=1))
        dd = np.maximum(dd, np.abs(v.D - centre.D))
    if not dM.any():
        return {"EA": np.zeros((n, n)), "EB": np.zeros((n, m)), "c": dc, "d": dd}
    Mbar = dM.copy()
    Mbar[:n, :n] += np.abs(centre.A)
    Mbar[:n, n:] += np.abs(centre.B)
    X = expm(Mbar * T)
    E = T * (X @ dM @ X) * (1.0 + 1e-6)          # 1e-6: rounding of expm of a nonnegative matrix
    return {"EA": E[:n, :n], "EB": E[:n, n:], "c": dc, "d": dd}


def _impulse(Ad, Bd, C, D, n_frames: int):
    """h, shape (n_out, n_in, n_frames), and the norm sequences of the perturbation bound.

    The powers ``Ad^l`` (l < N) by doubling: with ``Ad^0..Ad^(s-1)`` known,
    ``Ad^(s+i) = Ad^i (Ad^(s-1) Ad)`` for i < s, one batched product per
    doubling (log2 N Python steps instead of N); each power is a product
    tree of depth at most 2 log2 N, so its rounding is no larger than the
    N-step chain's that the allowance :func:`_sum_slack` assumes.
    """
    n, m, nr = Ad.shape[0], Bd.shape[1], C.shape[0]
    steps = n_frames - 1
    P = np.empty((max(steps, 1), n, n))
    P[0] = np.eye(n)
    flat = P.reshape(-1, n)                      # the stacked powers as one (steps n, n) matrix: one BLAS call each
    s = 1
    while s < steps:
        k = min(s, steps - s)
        np.matmul(flat[:k * n], P[s - 1] @ Ad, out=flat[s * n:(s + k) * n])
        s += k
    P = P[:steps]
    X = (P.reshape(-1, n) @ Bd).reshape(steps, n, m)                          # Ad^l Bd
    Y = (C @ P.transpose(1, 0, 2).reshape(n, -1)).reshape(nr, steps, n)      # C Ad^l, (nr, steps, n)
    h = np.empty((nr, m, n_frames))
    h[:, :, 0] = D
    h[:, :, 1:] = (Y.reshape(-1, n) @ Bd).reshape(nr, steps, m).transpose(0, 2, 1)
    Yabs = np.abs(Y)
    ones = np.ones(n)                            # row sums over a short axis as products (faster than .sum)
    seq = {"beta": np.ascontiguousarray(_max_axis1(np.abs(X)).T),   # (m, steps)
           "gamma": Yabs @ ones,                 # (nr, steps)
           "Yabs": Yabs,                         # (nr, steps, n)
           "g": _max_axis1((np.abs(P) @ ones)[:, :, None])[:, 0]}
    return h, seq


def _max_axis1(a: np.ndarray) -> np.ndarray:
    """``a.max(axis=1)`` of a (k, n, m) array with a small n, as n - 1 vectorized maxima (faster)."""
    out = a[:, 0].copy()
    for i in range(1, a.shape[1]):
        np.maximum(out, a[:, i], out=out)
    return out


def _perturbation(seq: dict, eps: dict, steps: int) -> np.ndarray:
    """Bound of sum_i |h_i(p) - h_i(c)| over the sub-box, shape (n_out, n_in) (module docstring).

    ``gamma_l`` of the docstring's e_A and e_b terms is refined row by row:
    ``|c Ad^l dA x| <= || |c Ad^l| EA ||_1 ||x||_inf`` and
    ``|c Ad^l db| <= |c Ad^l| EB``.
    """
    beta, Y = seq["beta"], seq["Yabs"]                           # (m, steps), (nr, steps, n)
    EA, EB, ec, ed = eps["EA"], eps["EB"], eps["c"], eps["d"]
    if not EA.any() and not EB.any() and not ec.any() and not ed.any():
        return np.zeros_like(ed)
    G = float(seq["g"].sum())
    eA = _norm_inf(EA)
    eb = EB.max(axis=0, initial=0.0)                             # (m,) ||db_q||_inf
    if eA * G >= 1.0:
        return np.full_like(ed, math.inf)
    gA = Y @ EA.sum(axis=1)                                      # (nr, steps): || |c Ad^l| EA ||_1
    GA = np.cumsum(gA, axis=1)
    gB = (np.ones(Y.shape[1]) @ Y) @ EB                                      # (nr, m): sum_l |c Ad^l| EB
    sb = beta.sum(axis=1)
    SE = (eb * G + eA * G * sb) / (1.0 - eA * G)
    if steps >= 2:
        conv = GA[:, steps - 2::-1] @ beta[:, :steps - 1].T      # sum_l beta_l GA_(N-2-l)
        g2 = GA[:, steps - 2]
    else:
        conv, g2 = np.zeros_like(ed), np.zeros(ed.shape[0])
    return ed + ec[:, None] * (sb + SE)[None, :] + conv + g2[:, None] * SE[None, :] + gB


# ----------------------------------------------------------------------------------------- bisection


def _bisect(evaluate: Callable, lo: np.ndarray, hi: np.ndarray, rtol: float, max_boxes: int):
    """Certified max of a function over a box by bisection.

    ``evaluate(lo, hi) -> (value at centre, upper bound over the sub-box, centre)``.
    Returns (upper, best, best centre, n_boxes, converged, (lo, hi) of the leaf attaining upper).
    The leaves always cover the box, so the largest leaf bound bounds the max.
    """
    width = np.where(hi > lo, hi - lo, 0.0)
    root = np.where(width > 0, width, 1.0)
    axis = np.arange(lo.size)
    v, u, c = evaluate(lo, hi)
    best, best_c, n = v, c, 1
    heap = [(-u, 0, lo, hi)]
    counter = itertools.count(1)
    while True:
        u, _, blo, bhi = heap[0]
        u = -u
        if u <= best + rtol * abs(best) or not np.any(width > 0):
            return u, best, best_c, n, True, (blo, bhi)
        if n + 2 > max_boxes or not math.isfinite(best):
            return u, best, best_c, n, False, (blo, bhi)
        heapq.heappop(heap)
        d = int(np.argmax(np.where(width > 0, (bhi - blo) / root, -1.0)))
        mid = 0.5 * (blo[d] + bhi[d])
        for a, b in ((blo, np.where(axis == d, mid, bhi)), (np.where(axis == d, mid, blo), bhi)):
            v, u, c = evaluate(a, b)
            n += 1
            if v > best:
                best, best_c = v, c
            heapq.heappush(heap, (-u, next(counter), a, b))


# ----------------------------------------------------------------------------------------- families


@dataclass(frozen=True, slots=True)
class _Terms:
    """What a family contributes: its plant box and the coefficients of its bounds."""

    id: str
    column: int
    fixed_plant: tuple
    names: tuple
    lo: tuple
    hi: tuple
    gain: float            # K
    command: float         # A
    fault: float           # F, sup |f| over the horizon
    noise: np.ndarray      # (n_noise,) scale * std
    amplitude: tuple       # (min |a|, max |a|) of the fault amplitude (detect side)
    signal: int            # index into the prover's signals (-1: none)
    reason: str            # "" or why this family cannot be proven


def _ranges(model, family) -> dict:
    """(lo, hi) of every kernel parameter of a family: defaults, fixed values, variables."""
    out = {n: (v, v) for n, v in model.param_defaults.items()}
    out.update({n: (float(v), float(v)) for n, v in family.fixed})
    for name, lo, hi, mult in family.variables:
        a, b = mult * lo, mult * hi
        out[name] = (min(a, b), max(a, b))
    return out


def _fault_sup(kind: str, R: dict, t_end: float) -> float:
    """Sound bound of |f(t)| over 0..t_end for a fault kind and parameter ranges."""
    amp = max(abs(R["fault_amplitude"][0]), abs(R["fault_amplitude"][1]))
    span = max(t_end - R["fault_onset_s"][0], 0.0)
    if kind in ("bias", "step"):
        return amp
    if kind == "ramp":
        return min(amp * span, R["fault_limit"][1])
    if kind == "drift":
        return amp * -math.expm1(-span / R["fault_time_constant_s"][0])
    raise ValueError(f"unknown fault kind {kind!r}")


def _terms(model, family, t, signals: list, noise_std: np.ndarray) -> _Terms:
    """The :class:`_Terms` of a family (adds its unit fault signal to ``signals`` if new)."""
    R = _ranges(model, family)
    plant = model.plant_parameters
    names = tuple(n for n in plant if R[n][1] > R[n][0])
    fixed = tuple((n, R[n][0]) for n in plant if n not in names)
    dt, nf = float(model.frame_s), t.size
    gain = theta_gain(R["alpha"][1], R["beta"][1], R["gamma"][0], dt, nf)
    code = R["command_code"]
    command = 0.0 if code == (0.0, 0.0) else max(abs(R["command_amplitude"][0]), abs(R["command_amplitude"][1]))
    base = dict(id=family.id, column=family.column, fixed_plant=fixed, names=names,
                lo=tuple(R[n][0] for n in names), hi=tuple(R[n][1] for n in names), gain=gain, command=command,
                noise=R["noise_scale"][1] * noise_std)
    if family.column < 0 or R["fault_code"][0] == 0.0:
        return _Terms(**base, fault=0.0, amplitude=(0.0, 0.0), signal=-1, reason="")
    kind = FAULT_KINDS[int(R["fault_code"][0]) - 1]    # fault_code c > 0: wcopt.linear.adapter.FAULT_CODES[c]
    fault = _fault_sup(kind, R, float(t[-1]))
    a0, a1 = R["fault_amplitude"]
    amplitude = (0.0 if a0 <= 0.0 <= a1 else min(abs(a0), abs(a1)), max(abs(a0), abs(a1)))
    searched = [n for n in ("fault_onset_s", "fault_duration_s", "fault_time_constant_s", "fault_limit",
                            "alpha", "beta", "gamma") if R[n][1] > R[n][0]]
    if a1 > a0 and kind == "ramp" and math.isfinite(R["fault_limit"][0]) and R["fault_limit"][0] < 1e300:
        searched.append("fault_amplitude (of a capped ramp)")
    if searched:
        return _Terms(**base, fault=fault, amplitude=amplitude, signal=-1,
                      reason=f"not proven: {', '.join(searched)} searched (only a searched fault amplitude "
                             f"is handled on the detection side)")
    onset = R["fault_onset_s"][0]
    unit = fault_signal(kind, t, 1.0, onset, R["fault_duration_s"][0], R["fault_time_constant_s"][0],
                        R["fault_limit"][0] / max(amplitude[1], 1e-300))[0]
    win = family.window({family.onset: onset})
    k0, k1 = window_frames(np.array([win]), dt, nf, float(t[-1]))
    col = model.linear.plant().indices("f")[family.column]
    entry = (col, unit, int(k0[0]), int(k1[0]), R["alpha"][0], R["beta"][0], R["gamma"][0])
    return _Terms(**base, fault=fault, amplitude=amplitude, signal=_signal_index(signals, entry), reason="")


def _signal_index(signals: list, entry: tuple) -> int:
    """Index of ``entry`` in ``signals``, appended if new: families with the same unit signal share one."""
    col, unit, *rest = entry
    for i, (c, u, *r) in enumerate(signals):
        if c == col and r == rest and np.array_equal(u, unit):
            return i
    signals.append(entry)
    return len(signals) - 1


def _affine_reason(prover: _Prover, fam: _Terms) -> str:
    """"" when the connected matrices are multi-affine in the family's searched parameters, else why not."""
    if not fam.names:
        return ""
    if len(fam.names) > _MAX_DIMS:
        return f"not proven: {len(fam.names)} searched plant parameters (at most {_MAX_DIMS})"
    lo, hi, fixed = np.array(fam.lo), np.array(fam.hi), dict(fam.fixed_plant)

    def mats(p):
        sys, _, _ = prover.system({**fixed, **dict(zip(fam.names, p))})
        return np.hstack([np.vstack([sys.A, sys.C]), np.vstack([sys.B, sys.D])])

    try:
        corners = {v: mats(np.where(np.array(v), hi, lo)) for v in itertools.product((0, 1), repeat=lo.size)}
        rng = np.random.default_rng(0)
        for x in [np.full(lo.size, 0.5)] + list(rng.random((_AFFINE_POINTS, lo.size))):
            got = mats(lo + x * (hi - lo))
            want = np.asarray(sum(Mv * np.prod(np.where(np.array(v), x, 1.0 - x)) for v, Mv in corners.items()))
            if got.shape != want.shape or np.abs(got - want).max() > _AFFINE_RTOL * (1.0 + np.abs(want).max()):
                return (f"not proven: the plant's matrices are not multi-affine in {', '.join(fam.names)} "
                        f"over the box (the perturbation bound needs it)")
    except Exception as exc:   # a model's own refusal of some values
        return f"not proven: the plant cannot be built over the box: {type(exc).__name__}: {exc}"
    return ""


# ----------------------------------------------------------------------------------------- objectives


def _false_value(fam: _Terms, box: _Box, j: int, ucol: int, fcol: int, ncols: list, z: float, bound: bool):
    """K (A L_u + F L_f + z sigma) at the centre (bound=False) or over the sub-box; and its 3 parts."""
    extra = (box.D[j] + box.slack[j]) if bound else np.zeros_like(box.L[j])
    cmd = fam.command * (box.L[j, ucol] + extra[ucol]) if ucol >= 0 and fam.command else 0.0
    flt = fam.fault * (box.L[j, fcol] + extra[fcol]) if fcol >= 0 and fam.fault else 0.0
    sig = 0.0
    if z and np.any(fam.noise):
        sig = z * float(np.sqrt(np.sum((fam.noise * (box.l2[j, ncols] + extra[ncols])) ** 2)))
    parts = (fam.gain * cmd, fam.gain * flt, fam.gain * sig)
    return sum(parts), parts


def _detect_value(fam: _Terms, box: _Box, j: int, ucol: int, fcol: int, ncols: list, z: float, bound: bool):
    """|a| (wmin - K F1 D_f) - K (A L_u + z sigma), minimized over the amplitude endpoints (affine in |a|)."""
    wmin = float(box.wmin[fam.signal][j])
    unit_f = fam.fault / fam.amplitude[1] if fam.amplitude[1] > 0 else 0.0
    own = wmin - (fam.gain * unit_f * (box.D[j, fcol] + box.slack[j, fcol]) if bound else 0.0)
    rest, _ = _false_value(replace(fam, fault=0.0), box, j, ucol, -1, ncols, z, bound)
    return min(a * own for a in fam.amplitude) - rest


def _group_bound(prover: _Prover, fams: list, j: int, cols: dict, z: float, side: Side, rtol: float,
                 max_boxes: int):
    """Certified sup (Side.FALSE) or inf (Side.DETECT) of one residual over families sharing a plant box.

    Returns (value, family id, parts, converged, n_boxes, why): ``why`` is "" or, when the value is
    not finite, what makes it so (:func:`_infinite_cause`).
    """
    f0 = fams[0]
    fixed = dict(f0.fixed_plant)
    ucol, ncols = cols["u"], cols["n"]

    def per_family(box, bound):
        out = []
        for fam in fams:
            fcol = cols["f"][fam.column] if fam.column >= 0 else -1
            if side is Side.FALSE:
                v, parts = _false_value(fam, box, j, ucol, fcol, ncols, z, bound)
            else:
                v, parts = -_detect_value(fam, box, j, ucol, fcol, ncols, z, bound), ()
            out.append((v, fam.id, parts))
        return max(out, key=lambda x: x[0])

    def evaluate(lo, hi):
        box = prover.box(fixed, f0.names, tuple(map(float, lo)), tuple(map(float, hi)))
        return per_family(box, False)[0], per_family(box, True)[0], box.centre

    lo, hi = np.array(f0.lo, dtype=float), np.array(f0.hi, dtype=float)
    upper, _, _, n, ok, (a, b) = _bisect(evaluate, lo, hi, rtol, max_boxes)
    leaf = prover.box(fixed, f0.names, tuple(map(float, a)), tuple(map(float, b)))
    _, fid, parts = per_family(leaf, True)
    value = upper if side is Side.FALSE else -upper
    why = "" if math.isfinite(value) else _infinite_cause(prover, fams, j, cols, z, side, (a, b))
    return value, fid, parts, ok, n, why


def _infinite_cause(prover: _Prover, fams: list, j: int, cols: dict, z: float, side: Side, leaf: tuple) -> str:
    """Why a group's bound is not finite: the plant's response, the box's width, or an amplitude.

    ``leaf``: (lo, hi) of the sub-box whose bound is the group's. For each
    input term of each family (command, fault, noise), in that order: its
    impulse-response sum L not finite at the sub-box's centre (the plant),
    or its product K size L overflowing (the size); then the same with the
    perturbation bound added, which is not finite when e_A G >= 1 (module
    docstring: the box is too wide).
    """
    f0 = fams[0]
    lo, hi = tuple(map(float, leaf[0])), tuple(map(float, leaf[1]))
    box = prover.box(dict(f0.fixed_plant), f0.names, lo, hi)
    terms = []
    for fam in fams:
        if cols["u"] >= 0 and fam.command:
            terms.append((fam, [cols["u"]], fam.command, f"the command amplitude |u| <= {fam.command:.4g}"))
        if fam.column >= 0 and fam.fault:
            size = max(fam.fault, fam.amplitude[1]) if side is Side.DETECT else fam.fault
            terms.append((fam, [cols["f"][fam.column]], size, f"the fault's size (|f| <= {size:.4g})"))
        if z and np.any(fam.noise):
            terms.append((fam, list(cols["n"]), z * float(np.max(fam.noise)), "the sensor noise (noise scale x std)"))
    for bound in (False, True):        # the centre first: there, the bisection stopped (_bisect)
        for fam, cs, size, what in terms:
            L, extra = box.L[j, cs], box.D[j, cs] + box.slack[j, cs]
            if not np.all(np.isfinite(L)):
                at = ", ".join(f"{n} = {v:.6g}" for n, v in zip(f0.names, box.centre)) or "its fixed values"
                return (f"the plant's impulse response is not finite at {at} over the horizon (an unstable "
                        f"plant?; family {fam.id})")
            if bound and not np.all(np.isfinite(extra)):
                return _wide_box(prover, f0, j, lo, hi)
            if not math.isfinite(2.0 * fam.gain * size * float(np.max(L + (extra if bound else 0.0)))):
                return f"{what} of family {fam.id} overflows the bound: lower it"
    return _wide_box(prover, f0, j, lo, hi)


def _wide_box(prover: _Prover, fam: _Terms, j: int, lo: tuple, hi: tuple) -> str:
    """The plant box too wide for the perturbation bound: the parameters that alone make it infinite."""
    centre = 0.5 * (np.array(lo) + np.array(hi))
    alone = []
    for k, name in enumerate(fam.names):
        fixed = {**dict(fam.fixed_plant), **{n: float(c) for i, (n, c) in enumerate(zip(fam.names, centre)) if i != k}}
        b = prover.box(fixed, (name,), (lo[k],), (hi[k],))
        if not np.all(np.isfinite(b.D[j] + b.slack[j])):
            alone.append(name)
    box = ", ".join(f"{n} in [{a:.6g}, {b:.6g}]" for n, a, b in zip(fam.names, fam.lo, fam.hi))
    sub = ", ".join(f"{n} in [{a:.6g}, {b:.6g}]" for n, a, b in zip(fam.names, lo, hi))
    names = alone or list(fam.names)
    where = f"still infinite on the sub-box {sub}, " if (lo, hi) != (fam.lo, fam.hi) else ""
    return (f"the plant box {box} is too wide for the perturbation bound ({where}family {fam.id}): narrow "
            f"{' or '.join(names)} (or shorten duration_s)")


def prove_bracket(model, campaign, families, S, p: float = 1e-3, rtol: float = 1e-3,
                  max_boxes: int = 256, progress: Callable[[int, int, str], None] | None = None,
                  convolution: str = "fft") -> tuple[ProvenBound, ...]:
    """Proven J^f upper and J^d lower bounds of every residual of a linear model.

    The bounds and why they hold are in the module docstring: the J^f
    upper bound covers every family that must not fire r_j, its whole
    parameter box, every command with |u| <= A (A: the family's largest
    |amplitude|), the ignored fault's amplitude bound over the horizon, and
    the noise with probability >= 1 - p per scenario; the J^d lower bound
    covers the families that must fire r_j over their boxes and detection
    windows, with the same probability.

    Parameters
    ----------
    model : wcopt.adapter.LinearAdapter
        As :func:`wcopt.model.load_model` returns it for a linear model.
    campaign : wcopt.spec.Campaign
        The campaign (its ``duration_s``).
    families : list of wcopt.scenarios.Family
        From :func:`wcopt.scenarios.expand`.
    S : ndarray of int, shape (n_residuals, n_faults)
        The designed S-bar used (from :func:`~wcopt.scenarios.expand`).
    p : float
        Probability [-] that a noise term may fail, per scenario (0 < p < 1).
    rtol : float
        Relative tolerance [-] of the certified max/min against the best
        sub-box centre.
    max_boxes : int
        Sub-box budget per residual, side and plant box.
    progress : callable, optional
        ``progress(done, total, text)``: after each of the ``total = 2 x
        n_residuals`` steps (a residual's J^f side, then its J^d side), and
        every few seconds within a long one (``done`` steps finished, the
        sub-boxes evaluated so far in ``text``).
    convolution : {"fft", "direct"}
        How the detection side's fault responses are computed: by FFT,
        O(N log N) per sub-box, with its rounding bound taken off
        (:func:`fft_error_bound`), or by :func:`numpy.convolve`, O(N^2)
        (the reference the FFT is checked and benchmarked against).

    Returns
    -------
    tuple of ProvenBound
        One per residual, in the model's order; figures in the residual's unit.

    Examples
    --------
    >>> import wcopt
    >>> from wcopt.scenarios import expand
    >>> m = wcopt.load_model("tests/data/own_model/valve.py")
    >>> c = wcopt.load_campaign("tests/data/own_model/valve.yaml")
    >>> fams, _, S = expand(c, m)
    >>> b = prove_bracket(m, c, fams, S)
    >>> b[0].residual, b[0].j_false_upper is not None
    ('rA', True)
    """
    if not isinstance(model, Model) or model.prove is None:     # a model without this proof method
        raise TypeError("prove_bracket needs a wcopt.adapter.LinearAdapter (a linear model)")
    with np.errstate(all="ignore"), _one_blas_thread():     # inf * 0 from a huge box: nan, "not proven"
        return _prove_bracket(model, campaign, families, S, p, rtol, max_boxes, progress, convolution)


#: (get, set) function names of the thread count in the OpenBLAS builds numpy and scipy load.
_BLAS_THREADS = (("openblas_get_num_threads", "openblas_set_num_threads"),
                 ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
                 ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"))


@contextlib.contextmanager
def _one_blas_thread():
    """One OpenBLAS thread while the proof runs (best effort: nothing where none can be found).

    The proof's matrices are small (tens of states): a threaded BLAS only
    waits for its threads, and on a loaded machine each wait is a
    scheduler slice (measured: expm 6x slower on 2 busy cores). One thread
    also makes the proof's bits independent of the core count.
    """
    restore = []
    try:
        with open("/proc/self/maps", encoding="utf-8") as maps:
            libs = sorted({line.split()[-1] for line in maps if "openblas" in line.lower() and "/" in line})
        for path in libs:
            lib = ctypes.CDLL(path)
            for get, put in _BLAS_THREADS:
                if hasattr(lib, get) and hasattr(lib, put):
                    n = int(getattr(lib, get)())
                    getattr(lib, put)(1)
                    restore.append((getattr(lib, put), n))
    except (OSError, AttributeError, ValueError):
        pass
    try:
        yield
    finally:
        for put, n in restore:
            put(n)


def _prove_bracket(model, campaign, families, S, p, rtol, max_boxes, progress, convolution) -> tuple:
    duration_s = float(campaign.duration_s)
    t = time_grid(duration_s, float(model.frame_s))
    plant = model.linear.plant()
    noise_std = np.array([float(model.linear.noise_std.get(n, 0.0)) for n in plant.inputs["n"]])
    signals: list = []
    terms = [_terms(model, f, t, signals, noise_std) for f in families]
    S = np.asarray(S, dtype=int)
    steps = _Steps(progress, 2 * len(model.residuals))
    steps.tick(0)      # the clock of the ETA starts here
    prover = _Prover(model, duration_s, signals, _signal_rows(terms, S, len(signals)), convolution, steps.tick)
    cols = {"u": plant.indices("u")[0] if plant.inputs["u"] else -1, "f": plant.indices("f"),
            "n": plant.indices("n")}
    noisy = any(np.any(f.noise) for f in terms)
    z = noise_quantile(p, t.size) if noisy else 0.0
    affine = {}
    for f in terms:
        key = (f.fixed_plant, f.names, f.lo, f.hi)
        if key not in affine:
            affine[key] = _affine_reason(prover, f)
    return tuple(_residual(prover, model, terms, S, j, cols, z, p if noisy else 0.0, affine, rtol, max_boxes,
                           duration_s, steps) for j in range(len(model.residuals)))


def _signal_rows(terms: list, S: np.ndarray, n_signals: int) -> list:
    """Per signal, the residuals whose J^d side uses its window minimum (S-bar 1, a provable family)."""
    rows: list = [set() for _ in range(n_signals)]
    for f in terms:
        if f.signal >= 0:
            rows[f.signal].update(int(j) for j in np.flatnonzero(S[:, f.column] == 1))
    return [tuple(sorted(r)) for r in rows]


class _Steps:
    """The proof's progress: ``progress(done, total, text)`` after each residual side, ticks within one."""

    def __init__(self, progress, total: int):
        self.progress, self.total, self.done = progress, total, 0
        self.now, self.boxes = "starting", 0

    def begin(self, text: str, boxes: int) -> None:
        """A step starts (``boxes``: sub-boxes evaluated before it)."""
        self.now, self.boxes = text, boxes

    def tick(self, boxes: int) -> None:
        """Within a step: ``boxes`` sub-boxes evaluated so far in all."""
        if self.progress is not None:
            self.progress(self.done, self.total, f"proof: {self.now}: {boxes - self.boxes} sub-boxes so far")

    def end(self, text: str) -> None:
        """A step is done."""
        self.done += 1
        if self.progress is not None:
            self.progress(self.done, self.total, f"proof: {text}")


def _groups(fams: list) -> dict:
    out: dict = {}
    for f in fams:
        out.setdefault((f.fixed_plant, f.names, f.lo, f.hi), []).append(f)
    return out


def _side(prover, fams, j, cols, z, side: Side, affine, rtol, max_boxes):
    """(value or None, reason, family, parts, n_boxes) of one residual's side over all its families."""
    if not fams:
        return None, "not proven: no family on this side", "", (), 0
    bad = [f for f in fams if f.reason] if side is Side.DETECT else []
    if bad:
        return None, f"{bad[0].reason} (family {bad[0].id})", "", (), 0
    results, n_total = [], 0
    for key, group in _groups(fams).items():
        if affine[key]:
            return None, f"{affine[key]} (family {group[0].id})", "", (), n_total
        value, fid, parts, ok, n, infinite = _group_bound(prover, group, j, cols, z, side, rtol, max_boxes)
        n_total += n
        if infinite:
            return None, f"not proven: the bound is not finite: {infinite}", fid, (), n_total
        results.append((value, fid, parts, ok))
    pick = max(results, key=lambda r: r[0]) if side is Side.FALSE else min(results, key=lambda r: r[0])
    value, fid, parts, _ = pick
    loose = [r for r in results if not r[3]]
    why = f"not converged within {max_boxes} sub-boxes: a looser, still sound, bound" if loose else ""
    if side is Side.FALSE:
        return value * (1.0 + ROUNDING_SLACK), why, fid, parts, n_total
    if not value > 0.0:
        return (None, f"not proven: the command and noise bounds exceed the fault's smallest theta "
                      f"(lower bound {value:.4g} <= 0, family {fid})", fid, (), n_total)
    return value * (1.0 - ROUNDING_SLACK), why, fid, (), n_total


def _residual(prover, model, terms, S, j, cols, z, p, affine, rtol, max_boxes, duration_s,
              steps: _Steps) -> ProvenBound:
    start = time.perf_counter()
    n0 = len(prover.cache)
    name, unit = model.residuals[j], model.residual_units[j]
    false = [f for f in terms if f.column < 0 or S[j, f.column] == 0]
    detect = [f for f in terms if f.column >= 0 and S[j, f.column] == 1]
    steps.begin(f"{name} J^f", len(prover.cache))
    up, up_why, up_fam, parts, _ = _side(prover, false, j, cols, z, Side.FALSE, affine, rtol, max_boxes)
    steps.end(f"{name} J^f <= {_fmt(up)} ({len(prover.cache) - n0} sub-boxes)")
    n1 = len(prover.cache)
    steps.begin(f"{name} J^d", n1)
    lo, lo_why, lo_fam, _, _ = _side(prover, detect, j, cols, z, Side.DETECT, affine, rtol, max_boxes)
    steps.end(f"{name} J^d >= {_fmt(lo)} ({len(prover.cache) - n1} sub-boxes)")
    noise = (f"and the sensor noise with probability >= 1 - {p:g} per scenario" if p
             else "with no noise (deterministic)")
    statement = (f"{name}: J^f <= upper over the {len(false)} families that must not fire it, their whole "
                 f"parameter boxes, every command with |u| <= their largest amplitude and the ignored faults' "
                 f"amplitude bounds over {duration_s:g} s, {noise}; J^d >= lower over the {len(detect)} "
                 f"families that must fire it and their detection windows.")
    up = None if up is None else float(up)
    lo = None if lo is None else float(lo)
    return ProvenBound(name, unit, up, up_why, up_fam, tuple(float(x) for x in parts), lo, lo_why, lo_fam, p,
                       statement, _METHOD, len(prover.cache) - n0, time.perf_counter() - start)


def _fmt(x) -> str:
    return "not proven" if x is None else f"{x:.4g}"


def certify_l1(model, box: Mapping[str, tuple], residual: int, input_name: str, duration_s: float,
               rtol: float = 1e-3, max_boxes: int = 256) -> GainCertificate:
    """Certified max over a parameter box of sum_{i=0}^{N} |h_i| from one input to one residual.

    Parameters
    ----------
    model : wcopt.adapter.LinearAdapter
        The linear model.
    box : mapping of str to (float, float)
        Plant parameters and their [lower, upper] (model units); the others nominal.
    residual : int
        Residual index.
    input_name : str
        A plant input (command, fault or noise), e.g. ``"u"``.
    duration_s : float
        Horizon [s] (frames 0..N of :func:`wcopt.simulate.time_grid`).
    rtol : float
        Relative tolerance of the certified max against the best centre [-].
    max_boxes : int
        Sub-box budget.

    Returns
    -------
    GainCertificate
        In the residual's unit per the input's unit.

    Examples
    --------
    >>> import wcopt
    >>> m = wcopt.load_model("tests/data/own_model/valve.py")
    >>> g = certify_l1(m, {"g": (3.0, 5.0)}, 1, "u", 10.0)
    >>> g.upper >= g.best > 0
    True
    """
    prover = _Prover(model, duration_s)
    plant = model.linear.plant()
    q = plant.input_names.index(input_name)
    names = tuple(box)
    lo = np.array([float(box[n][0]) for n in names])
    hi = np.array([float(box[n][1]) for n in names])
    fam = _Terms("box", -1, (), names, tuple(lo), tuple(hi), 1.0, 0.0, 0.0, np.zeros(0), (0.0, 0.0), -1, "")
    reason = _affine_reason(prover, fam)
    if reason:
        raise ValueError(reason)

    def evaluate(a, b):
        bx = prover.box({}, names, tuple(map(float, a)), tuple(map(float, b)))
        return (float(bx.L[residual, q]), float(bx.L[residual, q] + bx.D[residual, q] + bx.slack[residual, q]),
                bx.centre)

    upper, best, c, n, ok, _ = _bisect(evaluate, lo, hi, rtol, max_boxes)
    return GainCertificate(upper * (1.0 + ROUNDING_SLACK), best, tuple(c), n, ok)


def impulse_response(model, parameters: Mapping[str, float], n_frames: int) -> np.ndarray:
    """Markov parameters h_0 = D, h_i = C Ad^(i-1) Bd of plant and bank at some plant parameters.

    Parameters
    ----------
    model : wcopt.adapter.LinearAdapter
        The linear model.
    parameters : mapping of str to float
        Plant parameters (model units); the others nominal, the bank nominal.
    n_frames : int
        Frames 0..N.

    Returns
    -------
    ndarray, shape (n_residuals, n_plant_inputs, n_frames)
        In the residual's unit per input unit, inputs in the plant's order.
    """
    prover = _Prover(model, (n_frames - 1) * float(model.frame_s))
    sys, Ad, Bd = prover.system(dict(parameters))
    nr = len(model.residuals)
    return _impulse(Ad, Bd, sys.C[:nr], sys.D[:nr], n_frames)[0]


def multi_affine_reason(model, box: Mapping[str, tuple]) -> str:
    """Whether the proof's hypothesis holds over a box: "" if multi-affine, else why not.

    The check :func:`prove_bracket` and :func:`certify_l1` make: the
    connected plant and bank matrices against the interpolation of the
    box's corners (``wcopt describe`` reports it).

    Parameters
    ----------
    model : wcopt.linear.adapter.LinearAdapter
        The linear model.
    box : mapping of str to (float, float)
        Plant parameters and their [lower, upper] (model units); the others
        nominal.

    Returns
    -------
    str
        "" when the matrices are multi-affine over the box, else a sentence
        starting "not proven:".
    """
    names = tuple(box)
    fam = _Terms("box", -1, (), names, tuple(float(box[n][0]) for n in names),
                 tuple(float(box[n][1]) for n in names), 1.0, 0.0, 0.0, np.zeros(0), (0.0, 0.0), -1, "")
    return _affine_reason(_Prover(model, 2 * float(model.frame_s)), fam)

"""A DC motor watched by three parity residuals whose entries have several poles (issue 20, item 2).

Plant (SI units), states speed w [rad/s] and current i [A], voltage command u [V]::

    J w' = -b w + kt i
    L i' = -kt w - R i + u + f_a          (actuator fault f_a [V]; back-emf constant = kt in SI)
    y_w = w + f_w + n_w,   y_i = i + f_i + n_i

With D(s) = (J s + b)(L s + R) + kt^2, the speed responds to u as kt / D(s); its
poles are about -0.35 and -2000 1/s here. The bank, h = a / (s + a), inputs [y_w, y_i, u]::

    r1 = h ((J s + b) y_w - kt y_i)          mechanical equation   S-bar row [1, 1, 0]
    r2 = h ((L s + R) y_i + kt y_w - u)      electrical equation   S-bar row [1, 1, 1]
    r3 = h (y_w - kt / D(s) u)               speed against model   S-bar row [1, 0, 1]

r3's command entry has three poles (-a and D's), so the bank needs
``realization="minimal"``; its exact DC gain is [1, 0, -kt / (b R + kt^2)] =
[1, 0, -100/7]. Before issue 20 the minimal realization dropped a pole of
such a bank and a fault-free command step moved r3.
"""

import sympy as sp

from wcopt.linear.filters import FilterBank
from wcopt.linear.lti import rational, s
from wcopt.linear.model import LinearModel
from wcopt.linear.plant import Plant

NOMINAL = {"J": 0.01, "b": 0.001, "kt": 0.05, "R": 1.0, "L": 0.0005, "a": 10.0}
UNITS = {"J": "kg m^2", "b": "N m s/rad", "kt": "N m/A", "R": "ohm", "L": "H", "a": "1/s"}


def plant(J=0.01, b=0.001, kt=0.05, R=1.0, L=0.0005, a=10.0) -> Plant:
    # columns: u | f_w f_i f_a | n_w n_i
    return Plant.from_state_space(
        [[-b / J, kt / J], [-kt / L, -R / L]],
        [[0, 0, 0, 0, 0, 0], [1 / L, 0, 0, 1 / L, 0, 0]],
        [[1, 0], [0, 1]],
        [[0, 1, 0, 0, 1, 0], [0, 0, 1, 0, 0, 1]],
        inputs={"u": ["u"], "f": ["f_w", "f_i", "f_a"], "n": ["n_w", "n_i"]}, outputs=["y_w", "y_i"],
        units={"u": "V", "f_w": "rad/s", "f_i": "A", "f_a": "V", "n_w": "rad/s", "n_i": "A",
               "y_w": "rad/s", "y_i": "A"}, name="dc motor")


def filter_transfer(J=0.01, b=0.001, kt=0.05, R=1.0, L=0.0005, a=10.0) -> sp.Matrix:
    """Q(s), shape (3, 3), columns [y_w, y_i, u]."""
    J, b, kt, R, L, a = (rational(v) for v in (J, b, kt, R, L, a))
    h = a / (s + a)
    D = (J * s + b) * (L * s + R) + kt ** 2
    return sp.Matrix([[h * (J * s + b), -h * kt, 0],
                      [h * kt, h * (L * s + R), -h],
                      [h, 0, -h * kt / D]])


def bank(realization="minimal", **p) -> FilterBank:
    return FilterBank.from_transfer(filter_transfer(**p), residuals=["r1", "r2", "r3"], inputs=["y_w", "y_i", "u"],
                                    realization=realization)


def build() -> LinearModel:
    return LinearModel(name="dc_motor", parameters=dict(NOMINAL), parameter_units=dict(UNITS),
                       make_plant=plant, make_filter=lambda **p: bank(**p),
                       designed=((1, 1, 0), (1, 1, 1), (1, 0, 1)), alpha=0.2, beta=0.2, gamma=0.2,
                       thresholds=(0.1, 0.1, 0.1), noise_std={"n_w": 0.01, "n_i": 0.001},
                       residual_units=("N m", "V", "rad/s"), sample_time_s=0.001)

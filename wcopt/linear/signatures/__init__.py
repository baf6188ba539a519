"""Fault signatures: structure matrices, the achievable set (AFSM), isolation.

Conventions (``shared/paper-notes.md``, "Structure and isolation"):

* Faults are the plant's group ``f`` in its order (paper: fs1, fs2, fs3, fa).
* The structure entry of the transfer function ``R_ji`` from fault i to
  residual j is (eq. 11, with ``S`` for the printed ``M``)::

      1   if R_ji(0) != 0                      (steady-state response)
     -1   if R_ji(0) == 0 but R_ji is not == 0 (transient only: "don't care")
      0   if R_ji == 0 identically             (decoupled)

  An entry with a pole at ``s = 0`` counts as 1 (its step response does not
  settle to zero).

Achievable rows (:func:`achievable_signatures`). A residual generator is a
row filter ``Q = [Q_y, Q_u]`` on ``[y; u]`` with ``Q_u = -Q_y G_u`` (so the
command is decoupled exactly) and ``Q_y G_d = 0``. Its fault row is
``Q_y G_f``. Let ``Z`` be the faults a residual is decoupled from and
``N_Z(s)`` a polynomial basis (``nu`` rows) of the left nullspace of
``[G_d, G_f[:, Z]]``, made irreducible at ``s = 0`` (``N_Z(0)`` has full row
rank). Every admissible ``Q_y`` with that nullspace is ``v(s)^T N_Z(s)`` with
``v`` rational and, because ``N_Z(0)`` has full row rank and ``Q_y`` is
stable, analytic at 0. Hence

* the zero set of a row is always *closed*: ``closure(Z) = {i : N_Z G_f,i == 0}``
  equals ``Z`` (a residual decoupled from ``Z`` is decoupled from ``closure(Z)``);
* with ``w = v(0)`` and ``g_i = N_Z(0) G_f,i(0)``, the -1 entries are
  ``F = {i notin Z : w^T g_i = 0}``; for ``w != 0`` this is a flat of the vector
  configuration ``{g_i}`` of rank ``< nu``, and for ``w = 0`` it is all of
  ``P = faults \\ Z`` (``v = s v'``);
* conversely every such ``(Z, F)`` is attained by ``v(s) = w + w1 s/(s+pole)``
  with ``w`` generic in ``span(g_F)^perp`` and ``w1`` generic (the second
  term keeps entries of ``F`` from vanishing identically), or
  ``v(s) = w s/(s+pole)`` for ``F = P``.

Every listed row is certified by such an explicit generator: its exact
internal form is computed and checked (``u -> r`` and ``d -> r`` identically
zero, structure equal to the row, filter proper and stable). All of this is
exact rational arithmetic in sympy: **no numerical tolerance** is involved,
except in :func:`structure_matrix_numeric`, which states its own.

The analysis by phase, one module each:

====================  ==========================================================
``structure``         :func:`structure_matrix` (exact), :func:`structure_matrix_numeric`
``achievable``        :func:`achievable_signatures`: the AFSM, every row certified
``isolation``         :func:`isolation_properties` of a signature matrix
``designed``          :func:`select_designed`: the smallest isolating set of rows
``compare``           :func:`compare_with_reference`: strongest, weakening, not achievable
``analysis``          :func:`analyze` a model: :class:`SignatureReport` and its text
``algebra``           the exact rational helpers they share
====================  ==========================================================
"""

from __future__ import annotations

from wcopt.linear.signatures.achievable import AFSM, SubsetInfo, achievable_signatures
from wcopt.linear.signatures.analysis import SignatureReport, analyze
from wcopt.linear.signatures.compare import ReferenceComparison, ReferenceEntry, compare_with_reference
from wcopt.linear.signatures.designed import DesignedSelection, select_designed
from wcopt.linear.signatures.isolation import IsolationProperties, isolation_properties
from wcopt.linear.signatures.structure import structure_matrix, structure_matrix_numeric

__all__ = [
    "structure_matrix",
    "structure_matrix_numeric",
    "SubsetInfo",
    "AFSM",
    "achievable_signatures",
    "IsolationProperties",
    "isolation_properties",
    "DesignedSelection",
    "select_designed",
    "ReferenceEntry",
    "ReferenceComparison",
    "compare_with_reference",
    "SignatureReport",
    "analyze",
]

"""Adaptive thresholds: J_th,j(t) = J_0,j + c_j theta_rho(t), synthesized by worst case (issue 22).

* :mod:`wcopt.adaptive.model`: a nonlinear model with adapted residuals
  ``theta_j - c theta_rho`` as more output columns (:func:`adapted`);
* :mod:`wcopt.adaptive.choice`: the gain ``c`` of each residual and signal,
  from the constant campaign's evaluated points;
* :mod:`wcopt.adaptive.synthesis`: the worst-case bounds at the chosen gains
  (a campaign on the adapted model) and the :class:`AdaptiveThreshold` s.
"""

__all__: list[str] = []

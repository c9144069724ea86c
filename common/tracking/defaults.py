"""The tracker's default gains, steps and tolerances (paper numbers: v = 0.1 m/s, radius
0.055 m, rho = 0.1075 m, omega_max = 0.8 rad/s).

* ``k_f = 10 /m``: ``r_control <= rho - radius = 0.0525 m`` allows ``Du <= 0.0308 m/s`` (31 % of
  v); near the path the cross-track convergence rate is ``(2/pi) k_f v = 0.64 /s``.  ``k_f = 5``
  would allow only 0.0163 m/s; a larger gain makes the field stiffer, which costs turn rate
  (the direction of ``u`` changes at up to ``(2/pi) k_f |D'|``) on top of the ``v kappa`` the path
  already needs.
* ``d = 0.02 m``: the body centre stays within 2 cm of ``q``, corner cutting at the tightest
  admissible curve (R = 0.125 m) is 1.6 mm; the linearisation is unsaturated while the lateral
  component of ``u`` in the body frame is below ``omega_max d = 0.016 m/s`` (heading error up to
  about 9 deg at 0.1 m/s).  Larger transients (start heading far off) saturate ``w``: the robot
  then turns at ``omega_max`` while moving at ``v_cmd`` and re-enters the linear regime.
* ``dt = 0.01 s`` (heading time constant ``d / v = 0.2 s``).
"""
DEFAULT_KF = 10.0               # 1/m
DEFAULT_LOOKAHEAD = 0.02        # m
DEFAULT_DT = 0.01               # s
DEFAULT_BRAKE_DISTANCE = 0.02   # m (deceleration v^2 / (2 l) = 0.25 m/s^2 at 0.1 m/s)
DEFAULT_GOAL_TOL = 0.005        # m
DEFAULT_KS = 1.0                # 1/s, schedule keeping gain

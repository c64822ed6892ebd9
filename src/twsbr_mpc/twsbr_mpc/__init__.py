"""twsbr MPC: the constrained linear MPC baseline (ProxQP), ROS-free like :mod:`twsbr_core`.

:class:`~twsbr_mpc.controller.MpcController` is what ``control.law: mpc`` runs; the core finds
it through the ``twsbr_core.control_laws`` entry point (:mod:`twsbr_core.laws`), so
``twsbr_core`` does not depend on this package.
"""

__version__ = "0.1.0"

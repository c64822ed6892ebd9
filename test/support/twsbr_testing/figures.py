"""What the offline figure writer is expected to produce."""

from __future__ import annotations

#: The PNG files of twsbr_offline.figures.write_figures for a run with ground truth.
FIGURES = {
    "fig_x.png", "fig_psi.png", "fig_delta.png", "fig_x_dot.png", "fig_psi_dot.png",
    "fig_delta_dot.png", "fig_alpha.png", "fig_torques.png", "fig_wheel_torques.png",
    "fig_sliding.png",
}  # fmt: skip

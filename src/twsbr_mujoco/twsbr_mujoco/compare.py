"""README figures: a MuJoCo-graph run next to the model-plant run of the same scenario.

::

    twsbr-launch --plant mujoco --scenario src/twsbr_mujoco/config/mujoco_move_slope.yaml \\
        --out runs/mj
    python -m twsbr_mujoco.compare runs/mj --out docs/figures
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from twsbr_core.scenario import load_scenario
from twsbr_offline.figures import comparison_figure
from twsbr_offline.io import read_timeseries_csv
from twsbr_offline.metrics import result_series
from twsbr_offline.simulation import simulate

from .graph import ACCEPTANCE_SCENARIO, config_file

PANELS = (
    ("x", "x_r", "mujoco_vs_model_x.png"),
    ("psi", "psi_ref", "mujoco_vs_model_psi.png"),
    ("alpha_hat", "alpha", "mujoco_vs_model_alpha.png"),
)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="twsbr_mujoco.compare", description=__doc__)
    parser.add_argument("run", type=Path, help="twsbr-launch --plant mujoco output directory")
    parser.add_argument("--scenario", default=str(config_file(ACCEPTANCE_SCENARIO)))
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    args = parser.parse_args(argv)
    mujoco = read_timeseries_csv(args.run / "timeseries.csv")
    model = result_series(simulate(load_scenario(args.scenario)))
    runs = {"MuJoCo plant (graph)": mujoco, "model plant (offline)": model}
    args.out.mkdir(parents=True, exist_ok=True)
    for column, reference, name in PANELS:
        comparison_figure(runs, column, reference, args.out / name, title="MuJoCo vs model plant")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Estimate the disturbance frequencies for ``observer.disturbance_model`` from a recorded run.

The disturbance-aware observer (:mod:`twsbr_core.disturbance_observer`) needs the angular
frequencies of d(t); this finds them in a run with observer (7) (offline, a graph recording,
a real robot's ``timeseries.csv``). What (7) cannot model shows in the residual of eq. (1)
along its own estimates::

    r(t) = d/dt x2-hat - (F(x-hat, alpha-bar) + G(x-hat, alpha-bar) u)        [m/s^2, rad/s^2]

with alpha-bar the moving mean of alpha-hat over :data:`SMOOTHING_S` (alpha-hat itself
absorbs part of a pitch disturbance, its moving mean follows the slope). A sinusoid of d on a
channel is a peak of that channel's spectrum (Hann window, zero-padded); a peak counts when it
stands :data:`PEAK_RATIO` times above the spectrum's median.

``python -m twsbr_offline.frequencies RUN`` (a run folder or its ``timeseries.csv``) prints
the estimate and the flags that select it.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twsbr_core.disturbance_observer import CHANNELS, DisturbanceModel
from twsbr_core.models import MODELS, PlantModel, make_model
from twsbr_core.params import ConfigError
from twsbr_core.tunables import flag

from .io import read_timeseries_csv
from .metrics import TRANSIENT_S

#: Moving-mean window of alpha-hat [s] (leaks sin(w T)/(w T) of an oscillation at w rad/s).
SMOOTHING_S = 10.0
#: A peak counts when its amplitude is at least this many times the median of the spectrum.
PEAK_RATIO = 20.0
#: The band searched [rad/s]: above the slope's and the moves' slow content, below Nyquist.
BAND = (1.0, 200.0)
#: Zero padding of the FFT (finer frequency grid than 2 pi / window).
PADDING = 16
#: Columns the estimate needs.
NEEDED = (
    "t", "x_hat", "psi_hat", "delta_hat", "x_dot_hat", "psi_dot_hat", "delta_dot_hat",
    "alpha_hat", "c_psi", "c_delta",
)  # fmt: skip


@dataclass(frozen=True)
class Peak:
    """One sinusoid found: ``channel`` (0 x, 1 psi, 2 delta), angular frequency [rad/s],
    amplitude [m/s^2 or rad/s^2] and how far above the median of the spectrum it stands."""

    channel: int
    frequency: float
    amplitude: float
    ratio: float


def model_residual(
    series: Mapping[str, np.ndarray], model: PlantModel, start: float = TRANSIENT_S
) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], r (samples, 3)) of the module docstring, from ``start`` [s] on."""
    t = np.asarray(series["t"], dtype=float)
    keep = t >= start
    t = t[keep]
    if len(t) < 16:
        raise ValueError(f"too few samples after t = {start:g} s ({len(t)})")
    x = {c: np.asarray(series[c], dtype=float)[keep] for c in NEEDED}
    period = float(np.median(np.diff(t)))
    width = max(1, int(round(SMOOTHING_S / period)))
    alpha_bar = np.convolve(np.pad(x["alpha_hat"], width // 2, mode="edge"),
                            np.ones(width) / width, mode="valid")[: len(t)]  # fmt: skip
    acc = np.gradient(np.stack([x["x_dot_hat"], x["psi_dot_hat"], x["delta_dot_hat"]], 1), t,
                      axis=0)  # fmt: skip
    residual = np.empty_like(acc)
    for i in range(len(t)):
        f1, f2, g11, g21, g32 = model.terms(x["psi_hat"][i], x["psi_dot_hat"][i], alpha_bar[i])
        u = x["c_psi"][i]
        residual[i] = acc[i] - (f1 + g11 * u, f2 + g21 * u, g32 * x["c_delta"][i])
    return t, residual


def spectrum(t: np.ndarray, signal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(omega [rad/s], amplitude) of ``signal`` sampled at ``t`` (uniform), Hann window."""
    period = float(np.median(np.diff(t)))
    centred = signal - signal.mean()
    window = np.hanning(len(centred))
    n = PADDING * len(centred)
    amplitude = np.abs(np.fft.rfft(centred * window, n)) * 2.0 / window.sum()
    return 2.0 * math.pi * np.fft.rfftfreq(n, period), amplitude


def find_peaks(
    series: Mapping[str, np.ndarray],
    model: PlantModel,
    start: float = TRANSIENT_S,
    per_channel: int = 1,
) -> list[Peak]:
    """Up to ``per_channel`` peaks (local maxima in :data:`BAND`) on each channel, strongest
    first, each at least :data:`PEAK_RATIO` times the median of its spectrum."""
    t, residual = model_residual(series, model, start)
    resolution = 2.0 * math.pi / (t[-1] - t[0])  # half the main lobe of the Hann window
    peaks = []
    for channel in range(3):
        omega, amplitude = spectrum(t, residual[:, channel])
        band = (omega >= BAND[0]) & (omega <= BAND[1])
        floor = float(np.median(amplitude[band]))
        # Only local maxima: the band's edge on the flank of slow content is no sinusoid.
        local = np.zeros_like(band)
        local[1:-1] = (amplitude[1:-1] >= amplitude[:-2]) & (amplitude[1:-1] >= amplitude[2:])
        left = np.where(band & local, amplitude, 0.0)
        for _ in range(per_channel):
            i = int(np.argmax(left))
            if floor <= 0 or left[i] < PEAK_RATIO * floor:
                break
            peaks.append(Peak(channel, float(omega[i]), float(left[i]), float(left[i] / floor)))
            left[np.abs(omega - omega[i]) < 3.0 * resolution] = 0.0
    return peaks


def estimate_model(peaks: Sequence[Peak], digits: int = 2) -> DisturbanceModel:
    """The :class:`DisturbanceModel` of ``peaks``, frequencies rounded to ``digits``."""
    found: dict[str, list[float]] = {name: [] for name in CHANNELS}
    for peak in peaks:
        found[CHANNELS[peak.channel]].append(round(peak.frequency, digits))
    return DisturbanceModel(**{k: tuple(v) for k, v in found.items()})


def overrides(model: DisturbanceModel) -> dict[str, list[float]]:
    """``observer.disturbance_model.*`` scenario overrides of ``model`` (channels it uses)."""
    return {
        f"observer.disturbance_model.{name}": list(getattr(model, name))
        for name in CHANNELS
        if getattr(model, name)
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m twsbr_offline.frequencies",
        description="Estimate disturbance frequencies from a run with observer (7).",
    )
    parser.add_argument("run", type=Path, help="run folder or its timeseries.csv")
    parser.add_argument("--model", choices=sorted(MODELS), default="physical",
                        help="internal model (control.model of the run)")
    parser.add_argument("--start", type=float, default=TRANSIENT_S,
                        help="ignore the samples before this time [s]")
    parser.add_argument("--per-channel", type=int, default=1, choices=range(1, 7),
                        metavar="N", help="at most N sinusoids per channel (1-6)")
    args = parser.parse_args(argv)
    path = args.run / "timeseries.csv" if args.run.is_dir() else args.run
    try:
        series = read_timeseries_csv(path)
        missing = [c for c in NEEDED if c not in series]
        if missing:
            raise ValueError(f"{path}: missing columns {missing}")
        peaks = find_peaks(series, make_model(args.model), args.start, args.per_channel)
        model = estimate_model(peaks)
    except (OSError, ValueError, ConfigError) as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    for peak in peaks:
        print(f"{CHANNELS[peak.channel]}: {peak.frequency:.3f} rad/s, amplitude "
              f"{peak.amplitude:.3g}, {peak.ratio:.0f} x the median")  # fmt: skip
    flags = [f"{flag(k)} {' '.join(f'{w:g}' for w in v)}" for k, v in overrides(model).items()]
    print(" ".join(flags) if flags else "no disturbance found")
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["Peak", "estimate_model", "find_peaks", "main", "model_residual", "overrides",
           "spectrum"]  # fmt: skip

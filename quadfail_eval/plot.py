"""PNG plots of an evaluation, in the spirit of the paper's Figs. 7-8: altitude over the whole run,
states and rotor speeds over the first 180 s."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display on a flight computer or CI
import matplotlib.pyplot as plt

from quadfail_core.state import INDEX
from quadfail_eval.runner import EvalResult

STATES_WINDOW_S = 180.0


def plot_result(result: EvalResult, path: Path, events: Sequence[tuple[float, str]] = ()) -> Path:
    """One run's figure; `events` (time, label), e.g. faults and controller switches, are marked."""
    tr, sc = result.trace, result.scenario
    t = tr.time_s
    window = t <= STATES_WINDOW_S
    fig, axes = plt.subplots(3, 2, figsize=(13, 10), constrained_layout=True)
    fig.suptitle(f"{sc.name}: {result.vehicle.name}, controller {result.controller}, "
                 + ", ".join(f"rotor {f.rotor} at {f.effectiveness:.0%} from {f.time_s:g} s" for f in sc.faults))

    ax = axes[0, 0]
    for j, run in enumerate(tr.run_index):
        ax.plot(t, -tr.state[:, j, INDEX["Zn"]], label=f"run {run}")
    target = sc.target.altitude_m
    ax.axhspan(target - sc.band_m, target + sc.band_m, color="green", alpha=0.1, label=f"target +-{sc.band_m:g} m")
    ax.axhline(target, color="green", lw=0.8)
    ax.set(title="altitude, whole run", xlabel="time [s]", ylabel="altitude [m]")
    ax.legend(loc="best", fontsize=8)

    panels = [(axes[0, 1], ("Xn", "Yn"), "position [m]"), (axes[1, 0], ("U", "V", "W"), "body velocity [m/s]"),
              (axes[1, 1], ("P", "Q", "R"), "body rates [rad/s]"),
              (axes[2, 0], ("phi", "theta", "psi"), "Euler angles [rad]")]
    for ax, names, label in panels:
        for name in names:
            ax.plot(t[window], tr.state[window, 0, INDEX[name]], label=name)
        ax.set(title=f"{label}, run {tr.run_index[0]}, first {STATES_WINDOW_S:g} s", xlabel="time [s]", ylabel=label)
        ax.legend(loc="best", fontsize=8)
    ax = axes[2, 1]
    for i in range(4):
        ax.plot(t[window], tr.rotor_speed[window, 0, i], label=f"rotor {i + 1}")
    ax.set(title=f"rotor speeds, run {tr.run_index[0]}", xlabel="time [s]", ylabel="rotor speed [rad/s]")
    ax.legend(loc="best", fontsize=8)
    for ax in axes.flat:
        for time_s, label in events:
            if time_s <= ax.get_xlim()[1]:
                ax.axvline(time_s, color="red", lw=0.8, ls="--")
                ax.annotate(label, (time_s, 1.0), xycoords=("data", "axes fraction"), fontsize=6, color="red",
                            rotation=90, va="top", ha="right")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path

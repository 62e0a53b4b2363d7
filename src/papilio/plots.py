"""PNG plots of flights (matplotlib, no display needed)."""

from __future__ import annotations

import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from papilio.simulation import FlightRecord  # noqa: E402


def _save(figure, path: pathlib.Path) -> None:
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def track(record: FlightRecord, path: pathlib.Path, flight: int = 0,
          altitude_limit_m: float | None = None, label: str = "body centre of mass",
          overlay: tuple[FlightRecord, str] | None = None) -> None:
    """The centre-of-mass track in the vertical plane of travel (x forward, z up);
    overlay=(record, label) draws another flight's track beside it."""
    last = record.last(flight)
    com = record.com_m[flight, : last + 1]
    figure, axes = plt.subplots(figsize=(7, 4.5))
    if overlay is not None:
        other, other_label = overlay
        other_com = other.com_m[0, : other.last(0) + 1]
        axes.plot(other_com[:, 0], other_com[:, 2], lw=1.0, color="tab:orange", alpha=0.8,
                  label=f"{other_label} ({other.sim_time_s[0]:.2f} s)")
    points = axes.scatter(com[:, 0], com[:, 2], c=record.time_s[: last + 1], s=2, cmap="viridis")
    axes.plot(com[:, 0], com[:, 2], lw=0.5, color="0.5", label=label)
    if altitude_limit_m:
        for z in (-altitude_limit_m, altitude_limit_m):
            axes.axhline(z, color="tab:red", lw=0.8, ls="--")
    axes.plot([0], [0], "k+", ms=10, label="start")
    axes.set_xlabel("x, forward [m]")
    axes.set_ylabel("z, altitude relative to start [m]")
    axes.set_title(f"Body track, {record.sim_time_s[flight]:.2f} s "
                   f"({record.terminated[flight]})")
    axes.legend(loc="best", fontsize=8)
    figure.colorbar(points, ax=axes, label="time [s]")
    _save(figure, path)


def flapping_period(record: FlightRecord, period_s: float, path: pathlib.Path,
                    flight: int = 0, lift: tuple[np.ndarray, np.ndarray] | None = None,
                    weight_n: float | None = None) -> None:
    """The flapping angle over one wingbeat, commanded and simulated; with lift,
    also the held-body vertical force against the weight."""
    samples = max(2, int(round(period_s / (record.time_s[1] - record.time_s[0]))) + 1)
    samples = min(samples, record.last(flight) + 1)
    time = record.time_s[:samples]
    figure, axes = plt.subplots(figsize=(7, 4.5))
    axes.plot(time * 1e3, np.degrees(record.flap_target_rad[:samples]), lw=2, label="curve")
    axes.plot(time * 1e3, np.degrees(record.flap_rad[flight, :samples, 0]), "--",
              label="simulated (left wing)")
    axes.set_xlabel("time in the wingbeat [ms]")
    axes.set_ylabel("flapping angle [deg] (+ = wing raised)")
    axes.set_title("Flapping angle over one wingbeat")
    if lift is not None:
        twin = axes.twinx()
        lift_time, force = lift
        twin.plot(lift_time * 1e3, force * 1e3, color="tab:green", lw=1,
                  label=f"vertical force, body held (mean {force.mean() * 1e3:.2f} mN)")
        if weight_n is not None:
            twin.axhline(weight_n * 1e3, color="tab:red", lw=0.8, ls="--",
                         label=f"weight {weight_n * 1e3:.2f} mN")
        twin.set_ylabel("vertical aerodynamic force [mN]")
        twin.legend(loc="lower right", fontsize=8)
    axes.legend(loc="upper right", fontsize=8)
    _save(figure, path)


def pitch(record: FlightRecord, path: pathlib.Path, flight: int = 0) -> None:
    """Body pitch over time (nose up positive)."""
    last = record.last(flight)
    figure, axes = plt.subplots(figsize=(7, 3.5))
    axes.plot(record.time_s[: last + 1], np.degrees(record.pitch_rad[flight, : last + 1]), lw=0.8)
    axes.set_xlabel("time [s]")
    axes.set_ylabel("body pitch [deg] (+ = nose up)")
    axes.set_title("Body pitch")
    axes.grid(alpha=0.3)
    _save(figure, path)


def fitness_history(history: list[dict], path: pathlib.Path) -> None:
    """Best and mean fitness H of each generation (failures left out of the mean)."""
    fitness = np.array([record["fitness"] for record in history], dtype=float)
    finite = np.where(np.isfinite(fitness), fitness, np.nan)
    generation = np.arange(1, len(history) + 1)
    figure, axes = plt.subplots(figsize=(7, 4))
    axes.plot(generation, np.nanmax(finite, axis=1), "o-", ms=3, label="best of the generation")
    axes.plot(generation, [record["best_fitness"] for record in history], lw=2,
              label="best so far")
    axes.plot(generation, np.nanmean(finite, axis=1), lw=1, label="mean")
    axes.set_xlabel("generation")
    axes.set_ylabel("fitness H (eq. 5, paper scale)")
    axes.set_title("Optimisation of the feathering network")
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    _save(figure, path)


def feathering(record: FlightRecord, path: pathlib.Path, flight: int = 0,
               window_s: float = 0.5) -> None:
    """The feathering angle over the flight, and over its first window_s in detail."""
    last = record.last(flight)
    time = record.time_s[: last + 1]
    figure, (whole, detail) = plt.subplots(2, 1, figsize=(7, 5.5))
    for axes, end in ((whole, last + 1), (detail, min(last + 1, int(window_s / (
            record.time_s[1] - record.time_s[0])) + 1))):
        axes.plot(time[:end], np.degrees(record.feather_rad[flight, :end, 0]), lw=0.8,
                  label="feathering (left wing)")
        axes.plot(time[:end], np.degrees(record.flap_rad[flight, :end, 0]) / 10, lw=0.6,
                  color="0.6", label="flapping / 10")
        axes.set_xlabel("time [s]")
        axes.set_ylabel("angle [deg]")
        axes.grid(alpha=0.3)
    whole.set_title("Feathering angle set by the network (+ = leading edge up)")
    whole.legend(fontsize=8, loc="upper right")
    _save(figure, path)

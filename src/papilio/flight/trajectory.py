"""trajectory.npz: one flight's samples as numpy arrays, written while it flies.

The arrays (docs/guides/flying.md, "trajectory.npz") are appended a block of samples at a time
to raw files beside the destination, and assembled into the .npz (a zip of .npy
members, deflated, as ``numpy.savez_compressed`` writes it) when the flight is
over, so a flight of any length is stored in memory that does not depend on its
length. The writer also keeps a thinned copy of the samples for the plots.
"""

from __future__ import annotations

import dataclasses
import pathlib
import shutil
import tempfile
import zipfile

import numpy as np

from papilio.flight.params import FlightParams
from papilio.flight.record import FlightRecord

SERIES = ("time_s", "qpos", "com_m", "velocity_m_s", "pitch_rad", "flap_rad", "feather_rad",
          "flap_target_rad", "feather_target_rad", "aero_force_n", "flap_amplitude",
          "flap_offset_rad")
"""The per-sample arrays, in the order of the file; first axis: samples."""
_SHARED = ("time_s", "flap_target_rad")
"""Series that a FlightRecord holds once for all flights (no flight axis)."""
PLOT_SAMPLES = 20_000
"""Most samples of the thinned copy for plots, beyond its full-resolution start."""
PLOT_HEAD_S = 1.0
"""The first seconds of the flight that the plot copy keeps at full resolution, s."""
_COPY_BYTES = 1 << 22
"""Bytes per read when copying a raw file into the archive."""


class TrajectoryError(ValueError):
    """A trajectory cannot be stored; the message gives the numbers."""


def series(record: FlightRecord, flight: int = 0) -> dict[str, np.ndarray]:
    """The per-sample arrays of one flight of a record (SI units, rad)."""
    return {name: getattr(record, name) if name in _SHARED else getattr(record, name)[flight]
            for name in SERIES}


def finals(record: FlightRecord, flight: int = 0) -> dict[str, np.ndarray]:
    """The arrays of one flight's end: final_com_m, steps, dt_s."""
    return {"final_com_m": record.final_com_m[flight],
            "steps": np.array(record.steps[flight]), "dt_s": np.array(record.dt_s)}


def arrays(record: FlightRecord, flight: int = 0) -> dict[str, np.ndarray]:
    """Every array of trajectory.npz for one flight of a record that holds its samples."""
    return {**series(record, flight), **finals(record, flight)}


def check_disk(folder: pathlib.Path, params: FlightParams, nq: int, nv: int
               ) -> None:
    """Raise TrajectoryError if folder's disk cannot take a flight's trajectory.

    Writing needs the raw samples and, at worst, as much again for the archive.
    """
    folder = pathlib.Path(folder).absolute()
    while not folder.exists():
        folder = folder.parent
    needed = 2 * params.sample_bytes(nq, nv)
    free = shutil.disk_usage(folder).free
    if needed > free:
        raise TrajectoryError(
            f"flight.duration_s = {params.duration_s:g} s sampled every flight.record_dt_s ="
            f" {params.record_dt_s:g} s is {params.nsample:,} samples: storing them takes up to"
            f" {needed / 1e9:,.3g} GB and {folder} has {free / 1e9:,.3g} GB free; shorten"
            " flight.duration_s or raise flight.record_dt_s")


class Writer:
    """A papilio.flight.record.SampleSink that writes the trajectory.npz of a one-flight run.

    Args:
      path: the .npz to write (in a staging folder: it appears on close()).
      nsample: the samples the flight hands over in all.
    """

    def __init__(self, path: pathlib.Path, nsample: int):
        self.path = pathlib.Path(path)
        self._parts = pathlib.Path(tempfile.mkdtemp(prefix=".samples-", dir=self.path.parent))
        self._files: dict[str, object] = {}
        self._shapes: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
        self._written = 0
        self._stride = max(1, -(-nsample // PLOT_SAMPLES))
        self._plot: list[FlightRecord] = []
        self._head = None

    def write(self, block: FlightRecord, first_sample: int) -> None:
        if self._head is None:
            dt = block.time_s[1] - block.time_s[0] if len(block.time_s) > 1 else 1.0
            self._head = int(PLOT_HEAD_S / dt)
        for name, values in series(block).items():
            values = np.ascontiguousarray(values, dtype=np.float64)
            if name not in self._files:
                self._files[name] = open(self._parts / name, "wb")
                self._shapes[name] = (values.shape[1:], values.dtype)
            self._files[name].write(values.tobytes())
        self._written += len(block.time_s)
        index = first_sample + np.arange(len(block.time_s))
        keep = np.flatnonzero((index < self._head) | (index % self._stride == 0))
        if len(keep):
            self._plot.append(_take(block, keep))

    def close(self, record: FlightRecord) -> FlightRecord:
        """Write the archive with record's final arrays (the record Flights.run
        returned); returns the plot copy: the thinned samples with record's ends."""
        try:
            for file in self._files.values():
                file.close()
            with zipfile.ZipFile(self.path, "w", compression=zipfile.ZIP_DEFLATED,
                                 allowZip64=True) as archive:
                for name, (shape, dtype) in self._shapes.items():
                    with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                        np.lib.format.write_array_header_1_0(member, {
                            "descr": np.lib.format.dtype_to_descr(dtype),
                            "fortran_order": False, "shape": (self._written, *shape)})
                        with open(self._parts / name, "rb") as part:
                            shutil.copyfileobj(part, member, _COPY_BYTES)
                for name, value in finals(record).items():
                    with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                        np.lib.format.write_array(member, np.asarray(value))
        finally:
            self.discard()
        plot = {name: np.concatenate([getattr(part, name) for part in self._plot], axis=0
                                     if name in _SHARED else 1) for name in SERIES}
        return dataclasses.replace(record, **plot)

    def discard(self) -> None:
        """Remove the raw files (close() does it too)."""
        for file in self._files.values():
            file.close()
        shutil.rmtree(self._parts, ignore_errors=True)


def _take(block: FlightRecord, keep: np.ndarray) -> FlightRecord:
    """The samples keep of a block, every other field as it is."""
    return dataclasses.replace(block, **{
        name: getattr(block, name)[keep] if name in _SHARED else getattr(block, name)[:, keep]
        for name in SERIES})

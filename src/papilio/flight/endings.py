"""Where a chunk of flights ends: its states checked all at once (altitude band,
finite and bounded speed, a course's last point, MuJoCo's warnings and errors),
its samples and sums stored, and each flight that stops ended at its first end."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from papilio.flight import course as course_
from papilio.flight import kinematics
from papilio.flight.params import ALTITUDE, COMPLETE, NUMERICAL, FlightParams, StepScore
from papilio.flight.samples import SampleBuffer


class FlightEnds:
    """Stores each chunk's samples and ends the flights that stop in it."""

    def __init__(self, params: FlightParams, record_steps: int,
                 centre_of_mass: kinematics.CentreOfMass, model: mujoco.MjModel):
        self.params = params
        self.record_steps = record_steps
        """Physics steps per sample."""
        self.centre_of_mass = centre_of_mass
        self.model = model

    def __call__(self, raw: SampleBuffer, active: np.ndarray, step: int, k: int, out: dict,
                     com0: np.ndarray, feather: np.ndarray, stroke: np.ndarray,
                     warned: np.ndarray, failed: dict[int, str], score: StepScore | None,
                     progress_: course_.Progress | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Store this chunk's samples and end the flights that stop in it.

        Flights that go on are stored together; only those that end in this
        chunk are looked at one by one. feather: (n, 2) every flight's feathering
        commands; stroke: (m, k, 2, 2) the flights' flapping amplitude factor and
        offset of each wing after each substep; with out's
        actuator_force, the servos' work is summed too; with a course's progress,
        the flights walk it, and one that passes its last point ends there.

        Returns:
          a bool mask over active of the flights that ended, and the
          centre-of-mass height above the start after each substep, (m, k).
        """
        ended = np.zeros(len(active), dtype=bool)
        raised = np.zeros(len(active), dtype=bool)
        for i, flight in enumerate(active if failed else ()):
            if int(flight) in failed:  # MuJoCo raised: the state did not advance
                raised[i] = ended[i] = True
                raw.end(flight, step, NUMERICAL, f"MuJoCo error: {failed[int(flight)]}")
        chunk = self._check_chunk(raw, active, step, k, out, com0, score, progress_)
        stops = (chunk.bad.any(axis=1) | chunk.high.any(axis=1) | warned
                 | (chunk.complete_at <= k)) & ~raised
        counted = np.full(len(active), k)  # steps of the chunk each flight lives
        # substep j of the chunk ends at global step step + j + 1
        sample_at = np.flatnonzero((step + np.arange(1, k + 1)) % self.record_steps == 0)
        samples = (step + sample_at + 1) // self.record_steps
        going = np.flatnonzero(~stops & ~raised)
        qpos, qvel, force = out["qpos"], out["qvel"], out["qfrc_passive"][..., 0:3]
        if len(going):
            flights = active[going]
            if chunk.terms is not None:
                raw.score[flights] += chunk.terms[going].sum(axis=1)
            if chunk.work is not None:
                raw.work[flights] += chunk.work[going].sum(axis=1)
            if len(sample_at):
                rows = np.ix_(going, sample_at)
                raw.store(flights[:, None], samples[None, :], qpos[rows], qvel[rows],
                          force[rows], feather[flights][:, None, :], stroke[rows])
            raw.final_qpos[flights] = qpos[going, -1]
        for i in np.flatnonzero(stops):
            counted[i] = self._end_flight(raw, i, active[i], step, k, out, chunk, warned[i],
                                          sample_at, feather, stroke)
            ended[i] = True
        if progress_ is not None:
            progress_.walk(active[~raised], chunk.track[~raised], step, self.params.dt_s,
                           limit=counted[~raised])
        if raw.budget is not None:
            raw.budget.add(active, step, k, out, np.where(raised, 0, counted))
        return ended, chunk.altitude

    def _check_chunk(self, raw: SampleBuffer, active: np.ndarray, step: int, k: int,
                     out: dict, com0: np.ndarray, score: StepScore | None,
                     progress_: course_.Progress | None) -> "_Chunk":
        """The checks and sums of a chunk's states, every flight and substep at once."""
        p = self.params
        qpos, qvel = out["qpos"], out["qvel"]
        with np.errstate(invalid="ignore", over="ignore"):
            com_x, com_z = self.centre_of_mass.xz(qpos)
            altitude = com_z - com0[2]
            high = np.abs(altitude) > p.altitude_limit_m
            # finite and slow enough: checked for the whole chunk first, in detail if not
            speed_cap = p.divergence_speed_m_s / math.sqrt(3)
            if np.isfinite(qpos.sum()) and np.abs(qvel[..., 0:3]).max() < speed_cap:
                finite = np.ones(qpos.shape[:2], dtype=bool)
                bad = np.zeros(qpos.shape[:2], dtype=bool)
            else:
                finite = np.isfinite(qpos).all(axis=-1) & np.isfinite(qvel).all(axis=-1)
                speed2 = np.einsum("mki,mki->mk", qvel[..., 0:3], qvel[..., 0:3])
                bad = ~finite | (speed2 > p.divergence_speed_m_s**2)
            lateral = score is not None and getattr(score, "needs_lateral", False)
            # the whole track, where the course or the score's course tolerance needs it
            track = self.centre_of_mass.position(qpos) - com0 if progress_ is not None or lateral else None
            terms = None
            if score is not None and getattr(score, "needs_track", False):  # a moving target's
                times = (step + np.arange(1, k + 1)) * p.dt_s
                terms = score.track_terms(track, progress_.track(
                    active, np.broadcast_to(times, (len(active), k))))
            elif lateral:
                terms = score(com_x - com0[0], altitude, track[..., 1])
            elif score is not None:
                terms = score(com_x - com0[0], altitude)
            if progress_ is not None:
                complete_at = progress_.walk(active, track, step, p.dt_s, commit=False)
            else:
                complete_at = np.full(len(active), k + 1)
            work = (kinematics.servo_power(self.model, out["actuator_force"], qvel)
                    * p.dt_s if raw.work is not None else None)
        return _Chunk(altitude, high, finite, bad, track, terms, complete_at, work)

    def _end_flight(self, raw: SampleBuffer, i: int, flight: int, step: int, k: int,
                    out: dict, chunk: "_Chunk", warned: bool, sample_at: np.ndarray,
                    feather: np.ndarray, stroke: np.ndarray) -> int:
        """End the flight in row i of the chunk, at the first of its ends; store what
        it lived of the chunk. Returns the chunk's steps that it lived."""
        p = self.params
        qpos, qvel, force = out["qpos"], out["qvel"], out["qfrc_passive"][..., 0:3]
        stop, reason, why = k, None, ""
        if warned:  # it stopped stepping at the warning: its records repeat from there
            moved = np.flatnonzero(np.any(qpos[i] != qpos[i, -1], axis=-1))
            stop = int(moved[-1]) + 1 if len(moved) else 0
            reason, why = NUMERICAL, "MuJoCo warning"
        first_bad = np.flatnonzero(chunk.bad[i])
        first_high = np.flatnonzero(chunk.high[i])
        if len(first_bad) and first_bad[0] <= stop:
            stop, reason = int(first_bad[0]), NUMERICAL
            why = ("non-finite state" if not chunk.finite[i, stop]
                   else f"body speed above {p.divergence_speed_m_s} m/s")
        if len(first_high) and first_high[0] < stop:
            stop, reason, why = int(first_high[0]) + 1, ALTITUDE, ""
        if chunk.complete_at[i] <= stop:  # passed before any other end: the last point's
            stop, reason, why = int(chunk.complete_at[i]), COMPLETE, ""  # step counts
        # samples are states that lived: not the one that left the band
        keep = sample_at[sample_at < (stop - 1 if reason == ALTITUDE else stop)]
        if stop > 0 and chunk.finite[i, stop - 1]:
            raw.final_qpos[flight] = qpos[i, stop - 1]
        if len(keep):
            raw.store(flight, (step + keep + 1) // self.record_steps, qpos[i, keep],
                      qvel[i, keep], force[i, keep], feather[flight], stroke[i, keep])
        if chunk.terms is not None:
            raw.score[flight] += chunk.terms[i, :stop].sum()
        if chunk.work is not None:
            raw.work[flight] += chunk.work[i, :stop].sum(axis=0)
        raw.end(flight, step + stop, reason, why)
        return stop


@dataclasses.dataclass(frozen=True)
class _Chunk:
    """What the checks of one chunk found, (m, k) over its flights and substeps."""

    altitude: np.ndarray
    """Centre-of-mass height above the start, m."""
    high: np.ndarray
    """Outside the altitude band."""
    finite: np.ndarray
    bad: np.ndarray
    """Non-finite, or faster than the divergence speed."""
    track: np.ndarray | None
    """(m, k, 3) the centre of mass relative to the start, where needed."""
    terms: np.ndarray | None
    """The score's per-step terms."""
    complete_at: np.ndarray
    """(m,) the substep at which each flight passes its course's last point (k + 1: not)."""
    work: np.ndarray | None
    """(m, k, 2) the servos' positive and net work of each step, J."""

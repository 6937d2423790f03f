"""Estimating recorded experiments: one file, many files in processes, or on a Dask cluster.

:func:`estimate_file` runs a :class:`observer.ContactObserver` over every frame of a recording
(:class:`models.recording.Recording`, streamed in blocks) and writes a copy of the recording
with the estimates in its ``estimate/`` group (``docs/recording.md``), block by block, so that
memory does not grow with the number of frames. :func:`estimate_files` does that for many
recordings, in local processes (``concurrent.futures``) or on a Dask cluster
(``dask.distributed``, the ``batch`` extra), with one progress bar over all frames.

Example:
    >>> from observer.batch import EstimateOptions, estimate_file
    >>> summary = estimate_file("run.h5", "run_estimate.h5", EstimateOptions())  # doctest: +SKIP
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from models.recording import Frame, Recording, RecordingError

from .contact_observer import ContactObserver
from .estimate import ContactEstimate
from .exceptions import InputError, MissingDependencyError
from .measurement import ShapeMeasurement

__all__ = [
    "EstimateOptions",
    "FileSummary",
    "estimate_file",
    "estimate_files",
    "estimate_frame",
    "observer_for",
]

#: Frames written to the output at once (memory is proportional to it).
_BLOCK = 512


@dataclass(frozen=True)
class EstimateOptions:
    """Settings of the observer run on a recording (see :class:`observer.ContactObserver`).

    Attributes:
        max_contacts: Largest number of simultaneous contacts; the ``estimate/`` slots K.
        friction_coefficient: Friction between wall and catheter [-].
        n_links: Links of the observer's chain.
        refinement: ``"qp"`` or ``"nlp"``.
        linearization_tolerance: Streaming shortcut [standard deviations].
        qp_solver: qpsolvers backend, or ``None`` for the fastest installed.
    """

    max_contacts: int = 3
    friction_coefficient: float = 0.3
    n_links: int = 50
    refinement: str = "qp"
    linearization_tolerance: float = 0.1
    qp_solver: str | None = None


@dataclass
class FileSummary:
    """What one estimated recording gave.

    Attributes:
        source: The recording.
        output: The file written (the recording with ``estimate/``).
        frames: Frames estimated.
        statuses: Frames per status.
        median_solve_time: Median wall time of an estimate [s].
        force_error: RMS over frames of the error of the total contact force [N], against
            ``truth/`` (``nan`` without truth).
        place_error: Median distance from a true contact to the nearest estimated one [m],
            over the frames where both have contacts (``nan`` without).
    """

    source: str
    output: str
    frames: int
    statuses: dict[str, int] = field(default_factory=dict)
    median_solve_time: float = float("nan")
    force_error: float = float("nan")
    place_error: float = float("nan")


def observer_for(catheter: Any, options: EstimateOptions) -> ContactObserver:
    """A contact observer of ``catheter`` with the given options."""
    return ContactObserver(
        catheter,
        n_links=options.n_links,
        max_contacts=options.max_contacts,
        friction_coefficient=options.friction_coefficient,
        refinement=options.refinement,
        linearization_tolerance=options.linearization_tolerance,
        qp_solver=options.qp_solver,
    )


def estimate_frame(observer: ContactObserver, frame: Frame) -> ContactEstimate:
    """The observer's estimate of one recorded frame (exactly what :func:`estimate_file` runs).

    Raises:
        InputError: If the frame cannot be estimated (the message names the frame).
    """
    try:
        shape = ShapeMeasurement(**frame.shape_measurement())  # type: ignore[arg-type]
        return observer.estimate(frame.tensions, shape, tension_std=frame.tension_std)
    except InputError as error:
        raise InputError(f"frame {frame.index} (t = {frame.time:g} s): {error}") from None


class _EstimateSink:
    """The ``estimate/`` group of the output, filled block by block."""

    def __init__(self, file: Any, frames: int, k: int, n_q: int, m: int, options: EstimateOptions):
        import h5py

        if "estimate" in file:
            del file["estimate"]
        group = file.create_group("estimate")
        for key, value in asdict(options).items():
            group.attrs[key] = "" if value is None else value
        shapes = {
            "count": ((frames,), "i4", None),
            "arc_lengths": ((frames, k), "f8", "m"),
            "arc_length_stds": ((frames, k), "f8", "m"),
            "positions": ((frames, k, 3), "f8", "m"),
            "forces": ((frames, k, 3), "f8", "N"),
            "force_covariances": ((frames, k, 3, 3), "f8", "N^2"),
            "tensions": ((frames, m), "f8", "N"),
            "q": ((frames, n_q), "f8", "rad"),
            "residual": ((frames,), "f8", None),
            "dof": ((frames,), "i4", None),
            "solve_times": ((frames,), "f8", "s"),
            "time": ((frames,), "f8", "s"),
        }
        self.datasets = {}
        for name, (shape, dtype, units) in shapes.items():
            item = group.create_dataset(name, shape=shape, dtype=dtype)
            if units:
                item.attrs["units"] = units
            self.datasets[name] = item
        self.status = group.create_dataset(
            "status", shape=(frames,), dtype=h5py.string_dtype("utf-8")
        )
        self.k, self.n_q, self.m = k, n_q, m
        self._reset()

    def _reset(self) -> None:
        self.rows: list[tuple[float, ContactEstimate]] = []
        self.first = 0

    def add(self, index: int, time: float, estimate: ContactEstimate) -> None:
        if not self.rows:
            self.first = index
        self.rows.append((time, estimate))
        if len(self.rows) >= _BLOCK:
            self.flush()

    def flush(self) -> None:
        n, k = len(self.rows), self.k
        if n == 0:
            return
        out = {
            "count": np.zeros(n, dtype=int),
            "arc_lengths": np.full((n, k), np.nan),
            "arc_length_stds": np.full((n, k), np.nan),
            "positions": np.full((n, k, 3), np.nan),
            "forces": np.full((n, k, 3), np.nan),
            "force_covariances": np.full((n, k, 3, 3), np.nan),
            "tensions": np.full((n, self.m), np.nan),
            "q": np.full((n, self.n_q), np.nan),
            "residual": np.zeros(n),
            "dof": np.zeros(n, dtype=int),
            "solve_times": np.zeros(n),
            "time": np.zeros(n),
        }
        status = []
        for j, (time, estimate) in enumerate(self.rows):
            contacts = estimate.contacts[:k]
            out["count"][j] = len(contacts)
            for i, c in enumerate(contacts):
                out["arc_lengths"][j, i] = c.arc_length
                out["arc_length_stds"][j, i] = c.arc_length_std
                out["positions"][j, i] = c.position
                out["forces"][j, i] = c.force
                out["force_covariances"][j, i] = c.force_covariance
            out["tensions"][j] = estimate.tensions
            out["q"][j] = estimate.q
            out["residual"][j] = estimate.residual
            out["dof"][j] = estimate.dof
            out["solve_times"][j] = estimate.solve_time
            out["time"][j] = time
            status.append(str(estimate.status.value))
        window = slice(self.first, self.first + n)
        for name, values in out.items():
            self.datasets[name][window] = values
        self.status[window] = status
        self._reset()


def estimate_file(
    source: str | Path,
    target: str | Path,
    options: EstimateOptions | None = None,
    progress: Callable[[int], None] | None = None,
) -> FileSummary:
    """Estimate every frame of a recording; write the recording with ``estimate/`` to ``target``.

    Args:
        source: The recording.
        target: The output file (a copy of the recording plus ``estimate/``); replaced.
        options: Observer settings.
        progress: Called with the number of frames done since its last call.

    Returns:
        The summary, with errors against ``truth/`` when the recording has it.

    Raises:
        RecordingError: If the recording is invalid.
        InputError: If a frame cannot be estimated.
    """
    import h5py

    options = EstimateOptions() if options is None else options
    source, target = Path(source), Path(target)
    with Recording(source) as recording:  # validated before anything is written
        if source.resolve() != target.resolve():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
        observer = observer_for(recording.catheter, options)
        with h5py.File(target, "r+") as file:
            sink = _EstimateSink(
                file,
                recording.n_frames,
                options.max_contacts,
                observer.chain.neutral().size,
                recording.n_tendons,
                options,
            )
            done = 0
            for frame in recording.iter_frames():
                sink.add(frame.index, frame.time, estimate_frame(observer, frame))
                done += 1
                if progress is not None and done % 8 == 0:
                    progress(8)
            sink.flush()
        if progress is not None and done % 8:
            progress(done % 8)
    return summarize(target, source)


def summarize(path: str | Path, source: str | Path | None = None) -> FileSummary:
    """The summary of an estimated recording (statuses, speed, errors against truth).

    Read in blocks of frames, so that a long recording's summary, like its estimate, takes
    bounded memory.
    """
    statuses: dict[str, int] = {}
    solve_times: list[np.ndarray] = []
    squared, n_force, distances = 0.0, 0, []
    with Recording(path) as recording:
        frames = recording.n_frames
        for start in range(0, frames, _BLOCK):
            stop = min(start + _BLOCK, frames)
            estimate = recording.contact_track("estimate", start, stop)
            for status in estimate.status if estimate.status is not None else []:
                statuses[str(status)] = statuses.get(str(status), 0) + 1
            if estimate.solve_times is not None:
                solve_times.append(estimate.solve_times)
            if not recording.has_truth:
                continue
            truth = recording.contact_track("truth", start, stop)
            error = estimate.total_force - truth.total_force
            squared += float(np.sum(error**2))
            n_force += len(error)
            for k in range(len(truth.count)):
                true_s = truth.arc_lengths[k, : truth.count[k]]
                est_s = estimate.arc_lengths[k, : estimate.count[k]]
                if true_s.size and est_s.size:
                    nearest = np.min(np.abs(est_s[None] - true_s[:, None]), axis=1)
                    distances.extend(nearest.tolist())
    times = np.concatenate(solve_times) if solve_times else np.array([np.nan])
    summary = FileSummary(
        source=str(source if source is not None else path),
        output=str(path),
        frames=frames,
        statuses=statuses,
        median_solve_time=float(np.median(times)),
    )
    if n_force:
        summary.force_error = float(np.sqrt(squared / n_force))
        if distances:
            summary.place_error = float(np.median(distances))
    return summary


def _task(source: str, target: str, options: EstimateOptions, queue: Any = None) -> FileSummary:
    """One file in a worker process; progress goes through ``queue``."""
    report = None if queue is None else queue.put
    return estimate_file(source, target, options, report)


def estimate_files(
    sources: Sequence[str | Path],
    output_dir: str | Path,
    options: EstimateOptions | None = None,
    *,
    workers: int | None = None,
    scheduler: str | Any | None = None,
    progress: Callable[[int], None] | None = None,
    timeout: float | None = None,
) -> list[FileSummary]:
    """Estimate many recordings, each into ``output_dir/<name>``, in parallel.

    Args:
        sources: The recordings (their names must differ).
        output_dir: Where the outputs go (created).
        options: Observer settings.
        workers: Local processes (``None``: one per CPU, at most one per file; 1: in this
            process). Ignored with ``scheduler``.
        scheduler: Address of a Dask scheduler (``"tcp://host:8786"``) or a
            ``distributed.Client`` / cluster to run on instead of local processes.
        progress: Called with the number of frames done since its last call (local
            processes: every few frames; Dask: per file).
        timeout: Longest wait for all files on Dask [s]; ``None``: no limit.

    Returns:
        The summaries, in the order of ``sources``.

    Raises:
        InputError: If two sources have the same file name.
        MissingDependencyError: If ``scheduler`` is given and dask.distributed is missing.
    """
    import os

    options = EstimateOptions() if options is None else options
    output_dir = Path(output_dir)
    names = [Path(s).name for s in sources]
    if len(set(names)) != len(names):
        raise InputError(f"sources: file names must differ (outputs share a folder), got {names}")
    output_dir.mkdir(parents=True, exist_ok=True)
    jobs = [(str(s), str(output_dir / n)) for s, n in zip(sources, names, strict=True)]
    if scheduler is not None:
        return _on_dask(jobs, options, scheduler, progress, timeout)
    count = workers if workers is not None else min(len(jobs), os.cpu_count() or 1)
    if count <= 1:
        return [estimate_file(s, t, options, progress) for s, t in jobs]
    return _in_processes(jobs, options, count, progress)


def _in_processes(
    jobs: list[tuple[str, str]],
    options: EstimateOptions,
    count: int,
    progress: Callable[[int], None] | None,
) -> list[FileSummary]:
    import multiprocessing
    import queue as queues
    from concurrent.futures import ProcessPoolExecutor, wait

    context = multiprocessing.get_context("spawn")  # no fork of a process with threads
    with context.Manager() as manager, ProcessPoolExecutor(count, mp_context=context) as pool:
        channel = manager.Queue()
        futures = [pool.submit(_task, s, t, options, channel) for s, t in jobs]
        pending = set(futures)
        while pending:
            _, pending = wait(pending, timeout=0.2)
            while True:
                try:
                    done = channel.get_nowait()
                except queues.Empty:
                    break
                if progress is not None:
                    progress(done)
        while progress is not None:  # the last reports
            try:
                progress(channel.get_nowait())
            except queues.Empty:
                break
        return [future.result() for future in futures]


def _on_dask(
    jobs: list[tuple[str, str]],
    options: EstimateOptions,
    scheduler: Any,
    progress: Callable[[int], None] | None,
    timeout: float | None,
) -> list[FileSummary]:
    try:
        from distributed import Client, as_completed
    except ImportError as error:
        raise MissingDependencyError(
            'a Dask scheduler needs dask.distributed: pip install "catheter-observer[batch]"'
        ) from error
    own = not isinstance(scheduler, Client)
    client = Client(scheduler, timeout=timeout) if own else scheduler
    try:
        futures = [client.submit(_task, s, t, options, pure=False) for s, t in jobs]
        frames = {}
        for s, _ in jobs:
            try:
                with Recording(s) as recording:
                    frames[s] = recording.n_frames
            except RecordingError:
                frames[s] = 0  # its task raises the error
        for future in as_completed(futures, timeout=timeout):
            summary = future.result()
            if progress is not None:
                progress(frames[summary.source])
        return [future.result() for future in futures]
    finally:
        if own:
            client.close()

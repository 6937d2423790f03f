"""Figures of estimated recordings: forces with 2-sigma bands, contact places, statuses.

Needs matplotlib (the ``data`` extra), imported on first use with the non-interactive Agg
backend, so that plotting works without a display.

Example:
    >>> from observer.plots import plot_estimates
    >>> plot_estimates("run_estimate.h5", "forces.png")  # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from models.recording import Recording

from .estimate import EstimateStatus
from .exceptions import InputError, MissingDependencyError

__all__ = ["plot_estimates"]


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError as error:
        raise MissingDependencyError(
            'plots need matplotlib: pip install "catheter-observer[data]"'
        ) from error
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_estimates(path: str | Path, output: str | Path, dpi: int = 120) -> Path:
    """Draw the estimates of a recording (and its truth, if any) into an image file.

    Three panels over time: the components of the total contact force with 2-sigma bands (the
    contacts' covariances summed, their correlation neglected), the contact places along the
    catheter with 2-sigma bars, and each frame's status.

    Args:
        path: A recording with an ``estimate/`` group (``catheter estimate``'s output).
        output: Image file to write (the format from its suffix: .png, .pdf, .svg).
        dpi: Resolution [dots per inch].

    Returns:
        The path written.

    Raises:
        RecordingError: If the file is not a valid recording.
        InputError: If it has no estimates.
    """
    with Recording(path) as recording:
        if not recording.has_estimate:
            raise InputError(f"{path}: no estimate/ group; run `catheter estimate` on it first")
        time = recording.times
        estimate = recording.contact_track("estimate")
        truth = recording.contact_track("truth") if recording.has_truth else None
    plt = _pyplot()
    figure, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True, height_ratios=[3, 2, 1])
    force = estimate.total_force
    covariance = np.nansum(estimate.force_covariances, axis=1)  # type: ignore[arg-type]
    colors = ["tab:red", "tab:green", "tab:blue"]
    for i, (axis_name, color) in enumerate(zip("xyz", colors, strict=True)):
        sigma = np.sqrt(np.maximum(covariance[:, i, i], 0.0))
        axes[0].plot(time, force[:, i], color=color, label=f"$f_{axis_name}$ estimated")
        axes[0].fill_between(
            time, force[:, i] - 2 * sigma, force[:, i] + 2 * sigma, color=color, alpha=0.2
        )
        if truth is not None:
            axes[0].plot(
                time, truth.total_force[:, i], "--", color=color, label=f"$f_{axis_name}$ true"
            )
    axes[0].set_ylabel("total contact force [N]")
    axes[0].legend(ncol=2, fontsize="small")
    axes[0].set_title("estimates (bands and bars: 2 sigma)")
    k = estimate.arc_lengths.shape[1]
    for slot in range(k):
        s = estimate.arc_lengths[:, slot]
        std = estimate.arc_length_stds[:, slot] if estimate.arc_length_stds is not None else None
        axes[1].errorbar(
            time,
            1e3 * s,
            yerr=None if std is None else 2e3 * std,
            fmt="o",
            markersize=3,
            color="tab:purple",
            label="estimated" if slot == 0 else None,
        )
    if truth is not None:
        for slot in range(truth.arc_lengths.shape[1]):
            axes[1].plot(
                time,
                1e3 * truth.arc_lengths[:, slot],
                "kx",
                markersize=4,
                label="true" if slot == 0 else None,
            )
    axes[1].set_ylabel("contact place s [mm]")
    axes[1].legend(fontsize="small")
    names = [status.value for status in EstimateStatus]
    codes = [names.index(str(s)) if str(s) in names else -1 for s in estimate.status]  # type: ignore[union-attr]
    axes[2].scatter(time, codes, s=8, c="k")
    axes[2].set_yticks(range(len(names)), names, fontsize="small")
    axes[2].set_xlabel("time [s]")
    for axis in axes:
        axis.grid(alpha=0.3)
    figure.tight_layout()
    output = Path(output)
    figure.savefig(output, dpi=dpi)
    plt.close(figure)
    return output

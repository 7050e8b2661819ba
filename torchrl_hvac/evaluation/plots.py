"""Figures: true zone temperatures against the comfort band, and how figures are saved."""

from __future__ import annotations

from pathlib import Path

from tensordict import TensorDictBase

from torchrl_hvac import keys
from torchrl_hvac._io import atomic_write


def plot_zone_temperatures(
    trajectories: dict[str, TensorDictBase],
    path: str | Path,
    *,
    comfort_band_c: tuple[float, float] = (19.0, 24.0),
    title: str = "",
) -> Path:
    """Plots true zone temperatures (and the outdoor temperature) against the comfort band.

    Args:
        trajectories: per label, an unbatched rollout ``[T]`` of a building env; one panel each.
        path: the PNG to write (atomically: a half-written file never appears).

    Keyword Args:
        comfort_band_c: the shaded band. Defaults to ``(19.0, 24.0)``.
        title: figure title. Defaults to ``""``.

    Returns:
        The path written.
    """
    plt = pyplot()
    fig, axes = plt.subplots(
        len(trajectories), 1, figsize=(11, 3.0 * len(trajectories) + 0.8), sharex=True,
        squeeze=False,
    )
    for ax, (label, td) in zip(axes[:, 0], trajectories.items(), strict=True):
        nxt = td.get("next")
        days = nxt.get(keys.KPI_MINUTES)[:, 0].numpy() / 1440.0
        ax.axhspan(*comfort_band_c, color="tab:green", alpha=0.12, label="comfort band")
        ax.plot(
            days,
            nxt.get(keys.OUTDOOR_TEMPERATURE)[:, 0].numpy(),
            color="0.6",
            lw=0.8,
            label="outdoor",
        )
        temps = nxt.get(keys.TRUE_TEMPERATURE).numpy()
        for zone in range(temps.shape[-1]):
            ax.plot(days, temps[:, zone], lw=0.9, label=f"zone {zone + 1} (true)")
        ax.set_ylabel("°C")
        ax.set_title(label, loc="left", fontsize=10)
    axes[-1, 0].set_xlabel("days since start")
    # One legend for all panels, below them, where it covers no data.
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.6 / (3.0 * len(trajectories) + 0.8), 1, 1))
    return save_figure(fig, path, layout=False)


def pyplot():
    """matplotlib's pyplot on the non-interactive Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: Dots per inch of the saved figures, for sharp figures on high-density screens (the docs show
#: them at about half their pixel width).
DPI = 200


def save_figure(fig, path: str | Path, *, layout: bool = True) -> Path:
    """Lays ``fig`` out (unless ``layout`` is false: the caller did), writes it as PNG
    atomically and closes it."""
    plt = pyplot()
    if layout:
        fig.tight_layout()
    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=DPI, format="png"))
    finally:
        plt.close(fig)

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
        len(trajectories),
        1,
        figsize=(11, 3.0 * len(trajectories) + 0.8),
        sharex=True,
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
    if title:
        fig.suptitle(title)
    return save_figure(fig, path, legend_from=axes[0, 0])


def pyplot():
    """matplotlib's pyplot on the non-interactive Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: Dots per inch of the saved figures, for sharp figures on high-density screens (the docs show
#: them at about half their pixel width).
DPI = 200


#: Height of the strip under the panels that holds a figure's shared legend, in inches.
LEGEND_STRIP_IN = 0.6


def save_figure(fig, path: str | Path, *, legend_from=None) -> Path:
    """Lays ``fig`` out, writes it as PNG atomically and closes it.

    Keyword Args:
        legend_from: an axes whose legend entries (the same in every panel) become one legend
            in a strip below all panels, where it covers no data. Defaults to ``None`` (the
            panels keep their own legends, if any).
    """
    plt = pyplot()
    if legend_from is None:
        fig.tight_layout()
    else:
        handles, labels = legend_from.get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
        fig.tight_layout(rect=(0, LEGEND_STRIP_IN / fig.get_figheight(), 1, 1))
    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=DPI, format="png"))
    finally:
        plt.close(fig)

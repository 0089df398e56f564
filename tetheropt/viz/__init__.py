"""Pictures of trajectories: 3-D snapshots like the paper's Figs. 3-4, energy and load plots."""

from .snapshots import plot_energy, plot_reels, plot_snapshots

__all__ = ["plot_energy", "plot_reels", "plot_snapshots"]

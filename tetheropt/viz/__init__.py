"""Pictures of trajectories: 3-D snapshots like the paper's Figs. 3-4, energy and load plots, an
interactive 3-D page (:func:`write_html`) and a video (:func:`write_video`)."""

from .snapshots import plot_energy, plot_reels, plot_snapshots
from .video import write_video
from .viewer import write_html

__all__ = ["plot_energy", "plot_reels", "plot_snapshots", "write_html", "write_video"]

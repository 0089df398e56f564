"""What the robots do once the net meets the target: the active capture controller (close, cinch
and dock), the docked network servicing starts from, and the servicing controllers (crawl, slip
recovery) that work on it."""

from .controller import CaptureController, controller_for, surface_speed
from .crawl import CrawlController
from .recovery import SlipRecovery
from .docked import docked, surface_path, surface_point
from .placement import PlacementController, payload_docked
from .servicing import (PlacementResult, ServicingResult, placement_metrics, run_placement, run_servicing,
                        servicing_metrics)

__all__ = ["CaptureController", "CrawlController", "PlacementController", "PlacementResult", "ServicingResult",
           "SlipRecovery", "controller_for", "docked", "payload_docked", "placement_metrics", "run_placement",
           "run_servicing", "servicing_metrics", "surface_path", "surface_point", "surface_speed"]

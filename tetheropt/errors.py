"""One root for every error tetheropt raises on purpose.

Domain errors also subclass the built-in they refine (as python-control does), so callers
that catch ``ValueError`` or ``RuntimeError`` keep working.
"""


class TetheroptError(Exception):
    """Root of all tetheropt errors; the CLI prints these in one line and exits 2."""


class ProblemError(TetheroptError, ValueError):
    """Invalid input: names the key path, the value and what is allowed."""

    def __init__(self, path: str, reason: str):
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: {reason}" if path else reason)


class GeometryError(ProblemError):
    """A polyhedron that is not convex, degenerate or otherwise unusable."""


class SimulationDiverged(TetheroptError, RuntimeError):
    """The simulation blew up; ``trajectory`` holds what was simulated before it did."""

    def __init__(self, message: str, trajectory=None):
        super().__init__(message)
        self.trajectory = trajectory


class PlanFailed(TetheroptError, RuntimeError):
    """The optimiser did not converge; carries the solver's own status."""

    def __init__(self, message: str, status: str = "", plan=None):
        super().__init__(message)
        self.status = status
        self.plan = plan

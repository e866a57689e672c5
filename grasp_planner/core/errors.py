"""Exception hierarchy of the numerical core."""


class GraspPlannerError(Exception):
    """Root of every error raised by grasp_planner."""


class InvalidInputError(GraspPlannerError, ValueError):
    """An argument is malformed; the message names the offending field."""


class SolverError(GraspPlannerError, RuntimeError):
    """A numerical backend (qhull, an LP or conic solver) failed unexpectedly."""


class SearchCancelled(GraspPlannerError):
    """A grasp search stopped early because its ``should_stop`` callback asked it to."""

"""B-spline trajectories on normalised time s in [0, 1]: basis, boundary conditions, hulls."""

from motionspec.trajectory.bernstein import power_to_bernstein, restrict_power
from motionspec.trajectory.bspline import BernsteinPieces, BSplineBasis

__all__ = ["BSplineBasis", "BernsteinPieces", "power_to_bernstein", "restrict_power"]

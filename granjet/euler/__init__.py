"""The exact perfect-fluid solution and its comparison with the DEM.

- :mod:`.exact`: the planar free-streamline (Kirchhoff) jet impact by conformal mapping,
  :class:`JetImpact`;
- :mod:`.compare`: the DEM fields against it on the bin grid (regions, error norms,
  centre lines, free surfaces).
"""

from granjet.euler.exact import RATIO_MAX, RATIO_MIN, FreeSurface, JetImpact, width_ratio

__all__ = ["FreeSurface", "JetImpact", "RATIO_MAX", "RATIO_MIN", "width_ratio"]

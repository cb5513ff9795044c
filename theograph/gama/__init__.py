"""GNU Gama (gama-local) interoperability: read ``.gkf`` networks, adjust them with theograph, read Gama's
result XML and compare.

``read_gkf(path)`` -> :class:`~theograph.gama.gkf.GamaNetwork`; ``adjust(path)`` ->
:class:`~theograph.gama.build.GamaAdjustment` (coordinates, covariances, residuals in Gama's axes and
units); ``read_gama_result(path)``; ``compare(adjustment, result)``;
:func:`theograph.gama.statistics.observation_tests` (w, tau, MDB per Gama observation row).  See
docs/network.md.
"""

from theograph.gama.build import GamaAdjustment, adjust, build_problem  # noqa: F401
from theograph.gama.compare import Comparison, compare  # noqa: F401
from theograph.gama.gkf import GamaNetwork, read_gkf  # noqa: F401
from theograph.gama.results import GamaResult, read_gama_result  # noqa: F401

__all__ = ["GamaAdjustment", "adjust", "build_problem", "Comparison", "compare", "GamaNetwork", "read_gkf",
           "GamaResult", "read_gama_result"]

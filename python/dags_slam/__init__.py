"""dags-slam: dynamic-aware 3D Gaussian Splatting SLAM for RGB-D cameras.

The engine is Rust (``dags_slam._core``); this package adds dataset IO, instance segmentation,
evaluation, the synthetic benchmark and the ``dags-slam`` command line. Pure-Python modules do not
import the compiled core, so dataset and evaluation tools work on their own (``System`` imports
it when it starts).
"""

__version__ = "0.1.0"

from dags_slam.system import SlamConfig, SlamRun, System  # noqa: E402

__all__ = ["__version__", "SlamConfig", "SlamRun", "System"]

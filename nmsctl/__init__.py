"""nmsctl: neural-data-driven neuromusculoskeletal modelling."""
from nmsctl._version import __version__

__all__ = ["__version__"]

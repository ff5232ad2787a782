"""Deprecated: the VFI controller's module is :mod:`hri_gym.safety.vfi` (issue 17).

Kept so that code written against hri-gym 0.1.0 (``from hri_gym.safety.filter import
VFIFilter``) still runs; import from :mod:`hri_gym.safety` or :mod:`hri_gym.safety.vfi`.
"""

import warnings

from hri_gym.safety.vfi import ON_INFEASIBLE, FilterConfig, VFIController, VFIFilter

warnings.warn(
    "hri_gym.safety.filter is deprecated; import from hri_gym.safety.vfi (VFIFilter is now VFIController)",
    DeprecationWarning,
    stacklevel=2,
)

__all__ = ["ON_INFEASIBLE", "FilterConfig", "VFIController", "VFIFilter"]

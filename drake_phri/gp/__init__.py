"""Gaussian processes in pure NumPy/SciPy (no pydrake).

GaussianProcess: SE-ARD regression with learned noise, marginal-likelihood fitting,
gradients, uncertain-input moments and O(N^2) incremental data.
"""

from .gaussian_process import (
    GaussianProcess,
    HyperparameterBoundWarning,
    NotFittedError,
    order_of_magnitude,
)
from .kernels import se_ard_kernel, se_ard_kernel_gradient, se_ard_kernel_input_gradient
from .linalg import JITTER_LADDER, CholeskyError
from .uncertain import expected_mean_and_gradient, predict_uncertain_multi

__all__ = [
    "JITTER_LADDER",
    "CholeskyError",
    "GaussianProcess",
    "HyperparameterBoundWarning",
    "NotFittedError",
    "expected_mean_and_gradient",
    "order_of_magnitude",
    "predict_uncertain_multi",
    "se_ard_kernel",
    "se_ard_kernel_gradient",
    "se_ard_kernel_input_gradient",
]

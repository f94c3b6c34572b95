"""Gaussian processes in pure NumPy/SciPy (no pydrake).

GaussianProcess: SE-ARD regression with learned noise, marginal-likelihood fitting
(likelihood.py), gradients, uncertain-input moments (uncertain.py), O(N^2) incremental data
(incremental.py), in its own coordinates (coordinates.py); Posterior: a fitted GP's frozen
posterior (posterior.py). SparseGaussianProcess: the same model with M inducing inputs
(Titsias' variational bound, sparse.py, sparse_bound.py, inducing.py), for large N.
"""

from .coordinates import Coordinates, scaled_coordinates, standardised_coordinates
from .gaussian_process import GaussianProcess, NotFittedError
from .kernels import se_ard_kernel, se_ard_kernel_gradient, se_ard_kernel_input_gradient
from .likelihood import HyperparameterBoundWarning, order_of_magnitude
from .linalg import JITTER_LADDER, CholeskyError
from .posterior import Posterior
from .sparse import SparseGaussianProcess
from .uncertain import expected_mean_and_gradient, predict_uncertain_multi

__all__ = [
    "JITTER_LADDER",
    "CholeskyError",
    "Coordinates",
    "GaussianProcess",
    "HyperparameterBoundWarning",
    "NotFittedError",
    "Posterior",
    "SparseGaussianProcess",
    "expected_mean_and_gradient",
    "order_of_magnitude",
    "predict_uncertain_multi",
    "scaled_coordinates",
    "se_ard_kernel",
    "se_ard_kernel_gradient",
    "se_ard_kernel_input_gradient",
    "standardised_coordinates",
]

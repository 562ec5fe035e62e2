"""Controllers: the geometric attitude class C_R (chapter 6) and its error functions."""

from cvdrake.controllers.attitude import (
    AlmostGlobalController,
    ExactCRController,
    LocalController,
    gain_matrix,
)
from cvdrake.controllers.error_functions import (
    EXAMPLES,
    ErrorFunction,
    ErrorFunctionReport,
    check_error_function,
    error_function,
)

__all__ = [
    "AlmostGlobalController",
    "ExactCRController",
    "LocalController",
    "gain_matrix",
    "EXAMPLES",
    "ErrorFunction",
    "ErrorFunctionReport",
    "check_error_function",
    "error_function",
]

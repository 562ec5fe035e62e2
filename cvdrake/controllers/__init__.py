"""Controllers: the geometric attitude class C_R (chapter 6), its error functions and the
registry of attitude laws (`law_names()`, `attitude_law(name, J=, **parameters)`,
`register_law(AttitudeLaw(...))`) with their contract `AttitudeController`."""

from cvdrake.controllers.attitude import (
    AlmostGlobalController,
    ExactCRController,
    LocalController,
    closed_loop_jets,
    gain_matrix,
)
from cvdrake.controllers.error_functions import (
    EXAMPLES,
    ErrorFunction,
    ErrorFunctionReport,
    check_error_function,
    error_function,
)
from cvdrake.controllers.laws import (
    GAIN_K1,
    GAIN_K2,
    AttitudeController,
    AttitudeLaw,
    attitude_law,
    law_names,
    law_spec,
    register_law,
    unregister_law,
)

__all__ = [
    "AlmostGlobalController",
    "ExactCRController",
    "LocalController",
    "gain_matrix",
    "closed_loop_jets",
    "GAIN_K1",
    "GAIN_K2",
    "AttitudeController",
    "AttitudeLaw",
    "attitude_law",
    "law_names",
    "law_spec",
    "register_law",
    "unregister_law",
    "EXAMPLES",
    "ErrorFunction",
    "ErrorFunctionReport",
    "check_error_function",
    "error_function",
]

"""Selection policies of the attention server, by name (see :mod:`.base` for the interface).

Importing this package registers the built-in policies; a new policy is a module with a
:class:`Policy` subclass decorated with :func:`register`, imported here.
"""

from . import (  # noqa: F401  (registration)
                   coverage,  # noqa: F401  (registration, after the paper's three)
                   paper,
                   paper_code,  # noqa: F401  (registration: the published code's two)
                   round_robin,
                   scan,
)
from .base import (
                   POLICIES,
                   Context,
                   Decision,
                   HeadState,
                   PointView,
                   Policy,
                   make_policy,
                   policy_names,
                   register,
)

__all__ = ["POLICIES", "Context", "Decision", "HeadState", "Policy", "PointView", "make_policy",
           "policy_names", "register"]

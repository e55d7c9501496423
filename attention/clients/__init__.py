"""Attention clients, one per stimulus type, registered by type name (see :mod:`.base`).

Importing this package registers the built-in clients: ``table``, ``person``, ``object``.
"""

from .base import (
    CLIENTS,
    ROBOT_TYPE,
    WANT_SEE,
    AttentionClient,
    make_clients,
    register_client,
    robots_wanting,
)
from .object import ObjectClient
from .person import PersonClient
from .table import TABLE_POINTS, TableClient

__all__ = ["CLIENTS", "ROBOT_TYPE", "WANT_SEE", "AttentionClient", "make_clients", "register_client",
           "robots_wanting", "ObjectClient", "PersonClient", "TableClient", "TABLE_POINTS"]

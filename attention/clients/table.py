"""The table client: ten points per table, where objects and seated people are.

The pattern of the paper's experiments, in the table's frame, metres, in this order (ids
``table.<instance>.0`` ... ``.9``): six on the surface at z = 0.75 and four where seated
people's heads are, z = 1.0.
"""

from __future__ import annotations

from .base import AttentionClient, register_client

__all__ = ["TableClient", "TABLE_POINTS"]

TABLE_POINTS = (
    (0.5, 0.15, 0.75), (0.5, -0.15, 0.75),
    (0.0, 0.15, 0.75), (0.0, -0.15, 0.75),
    (-0.5, 0.15, 0.75), (-0.5, -0.15, 0.75),
    (0.4, 0.6, 1.0), (0.4, -0.6, 1.0),
    (-0.4, 0.6, 1.0), (-0.4, -0.6, 1.0),
)


@register_client
class TableClient(AttentionClient):
    type_name = "table"
    points = TABLE_POINTS

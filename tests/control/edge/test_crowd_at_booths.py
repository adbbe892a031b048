"""An edge's simulated crowd stands before the booths the stage gave it (as participants in VR
stand before their copies), not on a grid of its own metres away."""

from __future__ import annotations

import numpy as np

from fanfive.control.controller.placement import DEFAULT_IN_FRONT_DISTANCE_M
from fanfive.control.edge.broker import Broker, Deployment
from fanfive.control.edge.edge import Edge, EdgeSettings


def test_edge_crowd_members_stand_before_their_own_booths(
    deployment: Deployment, broker: Broker
) -> None:
    settings = EdgeSettings(
        deployment.url, str(deployment.credentials_file("edge-1")), crowd=60, booths=500
    )
    edge = Edge(settings)
    try:
        assert edge.serving is not None
        sample = edge.serving.snapshot(0.0)
        slots = edge.book.layout.slots()
        booths = slots[[edge.book.booth_of[p] for p in sample.ids]]
        assert len(set(map(tuple, booths))) == 60  # a booth each
        crowd = edge.serving.feed.crowd  # type: ignore[union-attr]
        gap = crowd.stand[:, [0, 2]] - booths[:, [0, 2]]
        np.testing.assert_allclose(np.hypot(*gap.T), DEFAULT_IN_FRONT_DISTANCE_M, atol=1e-9)
        heads = np.hypot(*(sample.head[:, [0, 2]] - booths[:, [0, 2]]).T)
        assert np.all(heads < DEFAULT_IN_FRONT_DISTANCE_M + 0.2)
    finally:
        edge.close()

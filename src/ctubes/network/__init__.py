"""Tube networks with rigid connectors (section 5, Fig. 21).

Open C-tubes run from arm to arm of rigid, identical connectors; the connectors' positions
(and optionally rotations) are variables. Two stages as in the paper: M-tubes fitted to the
connectors, then directrices and plane normals refined. Every quad stays exactly planar.

>>> from ctubes.design.network import fig21_spec
>>> from ctubes.network import initial_state, joint_mismatch
>>> spec = fig21_spec()
>>> joints = joint_mismatch(spec, initial_state(spec))
>>> len(joints), max(j["mismatch_mm"] for j in joints if j["end"] == "start")
(32, 0.0)

Design files: :mod:`ctubes.design.network` documents the ``[network]`` TOML format and reads one;
:mod:`ctubes.runs.network` runs it into a folder.
"""

from ctubes.network.connectors import Connector, connector_mesh, rotation_matrix, rotation_vector
from ctubes.network.problem import (
    NetworkProblem,
    NetworkState,
    initial_state,
    joint_mismatch,
    network_tubes,
    world_polygons,
)
from ctubes.network.solver import optimize_network
from ctubes.network.spec import NetworkSpec, network_stage, square_antiprism

__all__ = [
    "Connector",
    "NetworkProblem",
    "NetworkSpec",
    "NetworkState",
    "connector_mesh",
    "initial_state",
    "joint_mismatch",
    "network_stage",
    "network_tubes",
    "optimize_network",
    "rotation_matrix",
    "rotation_vector",
    "square_antiprism",
    "world_polygons",
]

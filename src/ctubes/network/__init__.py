"""Tube networks with rigid connectors (section 5, Fig. 21).

Open C-tubes run from arm to arm of rigid, identical connectors; the connectors' positions
(and optionally rotations) are variables. Two stages as in the paper: M-tubes fitted to the
connectors, then directrices and plane normals refined. Every quad stays exactly planar.

>>> from ctubes.network import fig21_spec, initial_state, joint_mismatch
>>> spec = fig21_spec()
>>> joints = joint_mismatch(spec, initial_state(spec))
>>> len(joints), max(j["mismatch_mm"] for j in joints if j["end"] == "start")
(32, 0.0)

Design files: see :mod:`ctubes.network.design` for the ``[network]`` TOML format;
:func:`load_network_design` reads one, :func:`run_network` runs it into a folder.
"""

from .connectors import Connector, connector_mesh, rotation_matrix, rotation_vector
from .design import (
    NetworkSpec,
    NetworkStage,
    fig21_spec,
    is_network_design,
    load_network_design,
    square_antiprism,
)
from .problem import NetworkProblem, NetworkState, initial_state, joint_mismatch, network_tubes, world_polygons
from .run import run_network, run_network_design
from .solver import NetworkResult, optimize_network

__all__ = [
    "Connector",
    "NetworkProblem",
    "NetworkResult",
    "NetworkSpec",
    "NetworkStage",
    "NetworkState",
    "connector_mesh",
    "fig21_spec",
    "initial_state",
    "is_network_design",
    "joint_mismatch",
    "load_network_design",
    "network_tubes",
    "optimize_network",
    "rotation_matrix",
    "rotation_vector",
    "run_network",
    "run_network_design",
    "square_antiprism",
    "world_polygons",
]

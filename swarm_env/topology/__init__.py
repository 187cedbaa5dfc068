"""Pure tree algebra: labelled spanning trees, the paper's four local operations, Prüfer
planning, operation-count bounds, named shapes and algebraic connectivity. No positions and no
time live here; :mod:`swarm_env.world` and :mod:`swarm_env.env` build on it."""

from swarm_env.topology.bounds import excess_degree, internal_nodes, peel_bound
from swarm_env.topology.errors import InvalidNodeError, InvalidOperationError, InvalidTreeError
from swarm_env.topology.operations import (
    Leafization,
    LeafTransfer,
    Operation,
    SuperLeafization,
    SuperLeafTransfer,
)
from swarm_env.topology.prufer import plan, prufer_sequence, tree_from_prufer
from swarm_env.topology.shapes import SHAPES, binary, broom, caterpillar, make_shape, spider
from swarm_env.topology.spectral import (
    algebraic_connectivity,
    algebraic_connectivity_of,
    path_lambda2,
)
from swarm_env.topology.tree import Tree

__all__ = [
    "InvalidNodeError",
    "InvalidOperationError",
    "InvalidTreeError",
    "LeafTransfer",
    "Leafization",
    "Operation",
    "SuperLeafTransfer",
    "SuperLeafization",
    "Tree",
    "algebraic_connectivity",
    "algebraic_connectivity_of",
    "excess_degree",
    "internal_nodes",
    "path_lambda2",
    "peel_bound",
    "plan",
    "prufer_sequence",
    "tree_from_prufer",
    "SHAPES",
    "binary",
    "broom",
    "caterpillar",
    "make_shape",
    "spider",
]

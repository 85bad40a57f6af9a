"""Where things sit: the named layouts of the design vector, load vector and state matrix
(``vectors``), and the exposed robot cut at its transition points along arc length
(``segments``). The second layer: it turns a description into symbolic pieces every model uses.
"""

from .segments import ArcLayout, Segment, arc_layout, sorted_network
from .vectors import DesignVector, LoadParts, LoadVector, StateMatrix, SymbolicTubes

__all__ = ["ArcLayout", "DesignVector", "LoadParts", "LoadVector", "Segment", "StateMatrix", "SymbolicTubes",
           "arc_layout", "sorted_network"]

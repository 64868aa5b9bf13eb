"""codegen: derived models (:class:`bondgraph.Model`) to CasADi functions and compiled C.

May import :mod:`bondgraph`; the simulator and the controllers consume what it generates.
"""

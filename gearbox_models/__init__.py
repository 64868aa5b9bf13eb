"""gearbox_models: planetary gear sets, shift elements and the thesis' 7-speed gearbox as bond graphs.

May import :mod:`bondgraph`; knows nothing of code generation or control.
"""

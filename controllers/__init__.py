"""controllers: shift strategy, ramp and PID baselines, MPC.

Consumes generated CasADi functions (:mod:`codegen`); never sympy at run time.
"""

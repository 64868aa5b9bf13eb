"""Peer bond-graph tools measured on the same chains as bondshift.

The adapter scripts (``adapter_*.py``) run in a separate virtual environment that holds the
peers, one case per subprocess; :mod:`benchmarks.peers.runner` creates that environment,
runs the cases with a time limit and collects the results.  Nothing here is imported by
bondshift itself.
"""

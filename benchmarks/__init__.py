"""Benchmarks of bondshift: time versus model size, and the peer tools side by side.

Run them all with ``python -m benchmarks`` (``make bench``); see ``benchmarks/README.md``.
A benchmark reports and never fails: targets are printed as PASS/FAIL, not asserted.
"""

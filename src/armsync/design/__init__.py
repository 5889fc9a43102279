"""Design: model bounds, the Theorem 4.1 check and gain/pinning/schedule synthesis.

Off the hot path: NumPy/SciPy for bounds and eigenvalues, cvxpy for the SDPs. This layer
takes model objects (arms, digraphs, schedules), never scenario files; whole-scenario
reports are built in :mod:`armsync.report.design_report`.
"""

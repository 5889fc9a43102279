"""Design: model bounds, the Theorem 4.1 check and gain/pinning/schedule synthesis.

Off the hot path: NumPy/SciPy for bounds and eigenvalues, cvxpy for the SDPs. This layer
takes model objects (arms, digraphs, schedules), never scenario files; whole-scenario
reports are built in :mod:`armsync.report.design_report`.

Modules: ``joint_bounds`` (Mbar, Mlow, Jbar, sigma over the joint space, any robot model),
``trajectory_bounds`` (inverse kinematics of x_d, sigma and delta on the ideal motion),
``run_bounds`` (sigma and delta along a simulated run), ``bound_checks``, ``theorem`` (the Theorem 4.1 check),
``eigen`` (L^S and lambda_min(c L^S + K)), ``searches`` (certified 1-D searches),
``gains`` (``synthesize_gains``; its problem in ``gain_problem``, solvers in ``gain_sdp``
and ``gain_bisection``), ``pinning`` (``minimal_pinning``), ``checks`` (shared argument
checks).
"""

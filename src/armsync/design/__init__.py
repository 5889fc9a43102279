"""Design: model bounds, the Theorem 4.1 check and gain/pinning/schedule synthesis.

Off the hot path: NumPy/SciPy for bounds and eigenvalues, cvxpy for the SDPs. This layer
takes model objects (arms, digraphs, schedules), never scenario files. The whole design
workflow (``armsync design``) is ``workflow`` (``design_workflow``: bounds, delta, the checks,
the printed figures, the longest rest; the synthesis and its simulation in
``synthesis_run``), on ``workflow_types.DesignInputs`` and callbacks for the runs, returning
typed results (``workflow_types.DesignReport``); ``report/design_report.py``, above the
scenario layer, adapts a scenario to it and formats and writes the report.

Modules: ``joint_bounds`` (Mbar, Mlow, Jbar, sigma over the joint space, any robot model),
``trajectory_bounds`` (inverse kinematics of x_d, sigma and delta on the ideal motion),
``run_bounds`` (sigma and delta along a simulated run), ``bound_checks``, ``theorem`` (the Theorem 4.1 check),
``eigen`` (L^S and lambda_min(c L^S + K)), ``searches`` (certified 1-D searches),
``gains`` (``synthesize_gains``; its problem in ``gain_problem``, solvers in ``gain_sdp``
and ``gain_bisection``), ``pinning`` (``minimal_pinning``), ``checks`` (shared argument
checks).
"""

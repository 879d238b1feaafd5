"""Verification of the beam model against classical solutions (``fenics-fibers verify``).

* :mod:`~fenics_fibers.verification.beams`: the straight test beam and its helpers;
* :mod:`~fenics_fibers.verification.cases`: the cases and their references;
* :mod:`~fenics_fibers.verification.table`: the table of series, tolerances and the runner.
"""

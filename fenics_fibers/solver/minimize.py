r"""Energy-decreasing fallback: pseudo-transient continuation with energy acceptance.

When Newton fails at the smallest step, the equilibrium branch being followed has
usually ended (a fiber snaps through: a fold of the path under displacement control),
and no step size can follow it. The state must *fall* to the next stable equilibrium.
Since the residual derives from the total potential :math:`\Pi`, this is a minimisation:

.. math::

    (K(x_k) + \mu_k D)\, \Delta x = -F(x_k), \qquad x_{k+1} = x_k + \Delta x
    \text{ if } \Pi(x_{k+1}) < \Pi(x_k),

with :math:`D = |\operatorname{diag} K(x_0)|` (a lumped, positive metric; zero on
prescribed rows). This is pseudo-transient continuation :math:`D \dot x = -F` with
pseudo time step :math:`1/\mu`, and also the Levenberg-Marquardt / trust-region method
for :math:`\Pi`: large :math:`\mu` gives short steepest-descent steps along negative
curvature, small :math:`\mu` recovers Newton. :math:`\mu` is adapted from the ratio of the
actual to the predicted energy decrease (Nielsen's rule), so every accepted step lowers
:math:`\Pi` and the march can neither blow up (as a naive ``TS pseudo`` with
:math:`D = |\operatorname{diag} K|` did) nor climb back over the fold.

The result is checked: the residual passes Newton's own test, and the inertia of
:math:`K` (negative pivots of an LDL^T factorisation) shows a local minimum; at a saddle
the state is perturbed deterministically and the descent continues.
"""

from __future__ import annotations

from fenics_fibers.problem import StaticProblem
from fenics_fibers.solver.descent_core import INERTIA_TOLERANCE, DescentResult, negative_eigenvalue_count
from fenics_fibers.solver.descent_inertia import inertia_descent
from fenics_fibers.solver.descent_lm import lm_descent
from fenics_fibers.solver.descent_qn import qn_descent
from fenics_fibers.solver.options import DESCENT_METHODS, HANDOVERS, DescentOptions, NewtonOptions

__all__ = ["DescentOptions", "DescentResult", "energy_descent", "negative_eigenvalue_count", "DESCENT_METHODS",
           "HANDOVERS", "INERTIA_TOLERANCE"]


def energy_descent(problem: StaticProblem, options: DescentOptions | None = None,
                   newton: NewtonOptions | None = None, tolerances=None) -> DescentResult:  # noqa: ANN001
    """March the current state down the total potential to a stable equilibrium.

    Args:
        problem: The problem; its unknown is the starting point (constraints are applied
            first) and holds the result.
        options: Descent options (``method`` selects the algorithm).
        newton: Newton options whose tolerances define convergence.
        tolerances: Optional callable returning the (force, moment) tolerances.

    Returns:
        A :class:`DescentResult`.
    """
    o = options or DescentOptions()
    if o.method == "inertia":
        return inertia_descent(problem, o, newton or NewtonOptions(), tolerances)
    if o.method == "lm":
        return lm_descent(problem, o, newton, tolerances)
    if o.method == "qn":
        return qn_descent(problem, o, newton or NewtonOptions(), tolerances)
    from fenics_fibers.errors import InputError

    raise InputError(f"unknown descent method (use {', '.join(DESCENT_METHODS)})", field="descent", value=o.method)

"""sympy functions of model-file expressions that need more than sympy's own.

``sign(u)``: sympy differentiates its ``sign`` only where it can prove the argument real.
Every model quantity is real (parameters, coordinates and velocities are real symbols),
but an argument such as ``1 - v_r/v_s`` is not provably real to sympy (``v_s`` might be
0), and ``Derivative(sign(1 - v_r/v_s), x1_dot)`` stayed unevaluated: the linearisation of
a law written with ``sign`` of such an argument was "not finite at the default
parameters" and the model was refused. :class:`sign` is sympy's ``sign`` with the
derivative of a real argument, ``2 DiracDelta(u) du/dx``, always (zero wherever ``sign``
is differentiable, as the evaluators take it). It keeps sympy's name, so every printer and
``lambdify`` treat it as ``sign``.
"""

from __future__ import annotations

import sympy as sp


class sign(sp.sign):  # noqa: N801  (the printers look functions up by this name)
    """``sign(u)`` of a real model quantity ``u``: ``d sign(u)/dx = 2 DiracDelta(u) du/dx``."""

    def _eval_derivative(self, x):
        u = self.args[0]
        return 2 * sp.Derivative(u, x, evaluate=True) * sp.DiracDelta(u)


#: model-file function name -> the sympy function built for it, where it is not sympy's own
OVERRIDES = {"sign": sign}

"""Finite-element (matrix) brake models: sparse QEPs from FE matrices, coupled with friction laws.

| module | job |
|---|---|
| ``matrices`` | read ``"file:variable"`` references (.mat, .mtx, .npz, .npy) and check them |
| ``affine`` | split an assembly expression into ``coefficient * matrix`` terms; refuse non-affine ones |
| ``spec`` | matrix mechanics files (``kind = "matrices"``) and the composed model file |
| ``scalars`` | the file's scalar expressions as vectorised functions of parameters and ``mu`` |
| ``law`` | the friction law's steady state and linearisation (sympy) |
| ``system`` | operating point, affine assembly and the bordered MAD augmentation |
| ``cea`` | complex eigenvalue analysis in a region: shift-invert Arnoldi, coverage, filters |
| ``coverage`` | exact disc-cover test of a rectangle |
| ``evaluator`` | ``model.evaluator("sparse")``: the evaluator API over full solves (and its picklable task) |
| ``reduce`` | POD reduction from eigenvector snapshots; the batched dense reduced evaluator |
| ``stability`` | stability maps over parameter grids, their figure, the study's max-Re step |
| ``example`` | a small FE-like brake (pad on an elastic disc strip) written as model files |

See ``docs/fe.md``.
"""

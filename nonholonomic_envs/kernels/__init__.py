"""Compiled row kernels: one step function per env structure, generated from the sympy model.

* `codegen`: sympy to numba-ready source, the on-disk module and machine-code cache;
* `model`: a system's kernel view (its model with the parameters as symbols);
* `step`: the composed step (clip, flow, wrap, goal-frame error, reward and flags, observation);
* `binding`: which envs run it and the contract a subclass must keep;
* `runtime`: the scalar helpers the generated code calls.

The rationale and the contract are in docs/kernels.md.
"""

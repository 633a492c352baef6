"""Compiler options of the suite's run-bound programs.

``make test`` compiles at LLVM's lowest optimisation level (``XLA_FLAGS`` in the Makefile): most
of its programs run once or twice on tiny settings, so compiling them faster wins. A test
program that runs much longer than it compiles (a 40-step edge scan, a whole parts run) loses
there: at level 0 the edge scan of tests/exploration/test_edge_scan.py compiled in 4.9 s and ran
in 33.5 s, at XLA's default level in 11.3 s and 16.0 s (2-core machine, alone). Such programs
ask for the default level with ``jax.jit(f, compiler_options=RUN_BOUND)``; under ``make
test-slow`` and for users it is the level they get anyway. Measured alone on the 2-core machine
with the compilation cache off: test_edge_scan.py 209 → 177 s (its parts run 88 → 64 s; the parts
step, two programs run twice, is compile-bound and stays at level 0), the 15-object Batch RANSAC
recognition test 69 → 44 s. The Batch RANSAC oracle comparison of test_reference.py did not
gain (101 → 96 s: its NumPy reference dominates) and stays at level 0.
"""

#: XLA's default backend optimisation level, whatever XLA_FLAGS says
RUN_BOUND = {"xla_backend_optimization_level": 2}

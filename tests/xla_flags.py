"""The XLA flags the test suite compiles with (``tests/conftest.py``), and the scripts that
measure the tests' own statistics (``scripts/thresholds.py``).

Tests check values, not speed. XLA's backend optimisation level 0 compiles 2-3x faster
(compiling is most of the suite's time) and runs the tiny test problems slower, which costs
less. At level 0 the CPU backend's older elementwise emitters compile about twice as fast
again as its default fusion emitters (the loops of two small sweeps, ANSGA-III-PPS on scenario
1 and NSGA-III on CONSTR: 23.6 s -> 11.9 s), but only in one LLVM module: split into parts
(XLA's default), their code made NSGA-III diverge. The searches then equal plain level 0's
and the evaluated values differ from its by a float32 step at most (docs/testing.md).
"""

import os

TEST_FLAGS = {
    "xla_backend_optimization_level": "0",
    "xla_cpu_use_fusion_emitters": "false",
    "xla_cpu_parallel_codegen_split_count": "1",
}


def apply() -> None:
    """Put each flag not set in ``$XLA_FLAGS`` already ahead of what is there: XLA reads the
    variable only up to its first word that is not a ``--flag``, so flags appended after such
    a word would be dropped without a word. Call it before the first computation starts the
    backend; subprocesses inherit the variable."""
    old = os.environ.get("XLA_FLAGS", "")
    missing = [f"--{flag}={value}" for flag, value in TEST_FLAGS.items() if flag not in old]
    if missing:
        os.environ["XLA_FLAGS"] = " ".join([*missing, *old.split()])

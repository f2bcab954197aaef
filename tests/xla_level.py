"""XLA's CPU optimization level in the tests: -O0 for the suite (most tests compile more than they run), the
default for the runs whose figures were measured at it (the learning smoke test, the quick preset)."""

import os

FLAG = "xla_backend_optimization_level"


def compile_fast() -> None:
    """Add --xla_backend_optimization_level=0 to XLA_FLAGS unless a level is set; call before JAX starts."""
    flags = os.environ.get("XLA_FLAGS", "")
    if FLAG not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} --{FLAG}=0".strip()


def default_level_env() -> dict:
    """This process's environment with any optimization level taken out of XLA_FLAGS, for a subprocess."""
    flags = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if FLAG not in f)
    return {**os.environ, "XLA_FLAGS": flags}

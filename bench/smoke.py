"""The benchmarks' --smoke runs (tests/test_bench_smoke.py): tiny sizes, so that a script runs end to end in seconds
(compiles aside) and prints its JSON lines, whose figures mean nothing; a smoke run writes nothing into bench/out/.
Each script imports it as `from smoke import ...` (Python puts a bench/ script's folder first on sys.path; a
bench/experiments/ script puts bench/ there itself)."""

import sys

SMOKE = "--smoke" in sys.argv[1:]
ARGS = [a for a in sys.argv[1:] if a != "--smoke"]  # the command line's other arguments
HELP = "tiny sizes: the script runs and prints its lines in seconds, whose figures mean nothing; writes no bench/out/"
# TrainConfig overrides of a smoke training: a small replay memory, a few chunks, one short evaluation
TRAIN = dict(buffer_size=2_000, learning_starts=64, total_steps=256, iters_per_chunk=8, eval_every=256,
             eval_episodes=4, eval_max_steps=20)

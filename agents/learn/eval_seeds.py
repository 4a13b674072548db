"""Which seeds an evaluation flies and how it cuts them: numbers the command lines print
in their help without importing torch."""

EVAL_SEED_BASE = 1_000_000
"""The first evaluation episode's seed; training episodes take seeds from 0."""
EVAL_CHUNK = 20
"""Episodes a worker process flies as one piece when an evaluation runs in several."""

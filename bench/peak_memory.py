"""Peak memory of a bench run, printed at its end by every bench script."""

from __future__ import annotations

import resource


def print_peak_memory() -> None:
    """Print the peak resident set size of this process and of its largest finished
    child (worker processes, compilers), in MB."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(f"peak RSS: {own:.0f} MB (largest child process: {children:.0f} MB)", flush=True)

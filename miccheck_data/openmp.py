"""How idle OpenMP threads wait: a process-wide choice for entry points, never made by an import.

Busy-waiting OpenMP threads collapse (4-5x slower, measured) when loader workers, recorder threads or
another process share the cores; passive waiting costs a thread wake-up per parallel region, which
halves ACT training from the in-memory frame cache when nothing competes (5.3 steps/s passive against
10.7 with libgomp's default spin, on 2 cores). The ``miccheck`` command chooses per subcommand
(``train act``: libgomp's default; everything else: passive). Notebooks and scripts call
``set_openmp_wait_policy`` themselves, first thing::

    from miccheck_data.openmp import set_openmp_wait_policy
    set_openmp_wait_policy("PASSIVE")   # or None where torch's threads own the cores (a training script)
"""
from __future__ import annotations

import os
import sys

VARIABLE = "OMP_WAIT_POLICY"
_chosen_here = False  # whether this module set the variable (so it is not the user's)


def set_openmp_wait_policy(policy: str | None = "PASSIVE") -> bool:
    """Set ``OMP_WAIT_POLICY`` to ``policy`` ("PASSIVE" or "ACTIVE"; None: unset, libgomp's own short
    spin) for this process and the processes it starts. OpenMP reads it once, when torch loads, so this
    acts only before ``import torch``; a policy the user set in the environment is never changed.
    Returns whether ``policy`` is in effect."""
    global _chosen_here
    current = os.environ.get(VARIABLE)
    user_set = current is not None and not _chosen_here
    if user_set or "torch" in sys.modules:
        return current == policy
    if policy is None:
        os.environ.pop(VARIABLE, None)
    else:
        os.environ[VARIABLE] = policy
    _chosen_here = True
    return True

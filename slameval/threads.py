"""How many threads the numeric libraries use within a block: torch's intra-op pool (the networks), Open3D's
and BLAS's (OpenBLAS in NumPy and SciPy). KISS-ICP's and the verification ICP's come from their configs.

One thread is the default of a run (RunConfig.threads) and of every cell of a grid: on a loaded machine the
networks ran 3-5x faster on one thread than on every core (a 40 x 512 window is too small to share), and a
run's outputs do not depend on the count (dslr.models.one_thread pins the layers whose kernels sum in an
order that does).
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def limited_threads(threads: int) -> Iterator[None]:
    """Within the block torch, Open3D and BLAS use `threads` threads in this process; then as many as
    before. torch is limited when it is loaded (the preprocessors with networks load it when they are made):
    a run without networks does not import it for this."""
    import open3d as o3d
    from threadpoolctl import threadpool_limits

    torch = sys.modules.get("torch")
    torch_threads = None if torch is None else torch.get_num_threads()
    open3d_threads = o3d.utility.get_max_threads()
    if torch is not None:
        torch.set_num_threads(threads)
    o3d.utility.set_max_threads(threads)
    try:
        with threadpool_limits(threads):
            yield
    finally:
        if torch is not None:
            torch.set_num_threads(torch_threads)
        o3d.utility.set_max_threads(open3d_threads)

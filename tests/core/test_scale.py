"""A 10^5-step smoother compiles and solves within 2 GB of address space (its own process)."""

import subprocess
import sys
import textwrap

import numpy as np

SCRIPT = textwrap.dedent(
    """
    import resource
    resource.setrlimit(resource.RLIMIT_AS, (2 * 1024**3, 2 * 1024**3))
    import numpy as np
    from factorgraph_ai.benchmarks.bench_scale import declare, problem
    n = 100_000
    ys = problem(n)[-1]
    fe = declare(n).compile()
    assert fe.backend == "sparse"
    mode = fe.mode({"y": ys})["x"]
    cov = fe.covariance({"y": ys})["x"]
    assert mode.shape == (n, 4) and cov.shape == (n, 4, 4)
    assert np.all(np.isfinite(mode)) and np.all(np.linalg.eigvalsh(cov) > 0)
    print("ok")
    """
)


def test_hundred_thousand_steps_in_two_gigabytes():
    done = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stdout.strip().endswith("ok"), done.stderr[-2000:]


def test_numpy_band_selected_inversion_equals_the_numba_loops():
    """The two selected inversions (numpy blocks for small graphs, numba above) agree."""
    from factorgraph_ai._selinv import selected_inverse
    from factorgraph_ai._selinv_band import banded_selected_inverse
    from factorgraph_ai._sparse import member_blocks

    fe = smoother_graph_for_selinv(300).compile("sparse")
    f = fe._factorisation
    rows, cols, _ = member_blocks(fe.layout, fe.layout.latents[0])
    rows, cols = f.inverse_perm[rows], f.inverse_perm[cols]
    numba = selected_inverse(f.lower, f.pivots)(rows, cols)
    band = banded_selected_inverse(f.lower, f.pivots)(rows, cols)
    assert np.allclose(band, numba, rtol=0, atol=1e-13)


def smoother_graph_for_selinv(n: int):
    from factorgraph_ai.benchmarks.bench_scale import declare

    return declare(n)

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


def test_block_selected_inversion_equals_the_dense_inverse():
    """Marginals of a mid-size smoother (the numpy block recurrences) equal the dense backend's."""
    from factorgraph_ai.benchmarks.bench_scale import declare, problem

    ys = {"y": problem(300)[-1]}
    sparse = declare(300).compile("sparse").covariance(ys)["x"]
    dense = declare(300).compile("dense").covariance(ys)["x"]
    assert np.allclose(sparse, dense, rtol=0, atol=1e-12)

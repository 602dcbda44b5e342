"""single_threaded_blas must reach every BLAS the fits use, scipy's bundled one included."""

from __future__ import annotations

import json
import subprocess
import sys

# A fresh interpreter, so that scipy.linalg is not loaded yet when the limit is taken: that is the
# situation of a worker process, where the bug (scipy's OpenBLAS loaded after the limit, so left
# at all cores) would show.
_PROBE = """
import json
from approxlab.fitting.executors import single_threaded_blas
limits = single_threaded_blas()
import scipy.optimize  # what the optimizers import after the limit is taken
from threadpoolctl import threadpool_info
blas = [i for i in threadpool_info() if i["user_api"] == "blas"]
print(json.dumps([[i["filepath"], i["num_threads"]] for i in blas]))
"""


def test_single_threaded_blas_limits_numpy_and_scipy_blas() -> None:
    out = subprocess.run(
        [sys.executable, "-c", _PROBE],
        check=True,
        capture_output=True,
        text=True,
        env={"OPENBLAS_NUM_THREADS": "2", "PATH": ""},
    )
    libraries = json.loads(out.stdout)
    # numpy and scipy wheels each bundle an OpenBLAS: both must be present and both limited
    assert len(libraries) >= 2, libraries
    assert all(threads == 1 for _, threads in libraries), libraries

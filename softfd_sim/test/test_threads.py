"""The simulator's thread budget: one BLAS thread for every BLAS library of the process."""

import json
import subprocess
import sys


def test_single_threaded_blas_limits_numpys_and_scipys_openblas_even_when_called_before_they_load():
    # a fresh interpreter: the call comes first, as in an executable's main(); numpy and scipy each bundle
    # an OpenBLAS, and a limit set before a library loads would not reach it
    code = ('from softfd_sim.threads import single_threaded_blas; single_threaded_blas(); '
            'import scipy.sparse.linalg; from threadpoolctl import threadpool_info; import json; '
            'print(json.dumps([(i["filepath"], i["num_threads"]) for i in threadpool_info() '
            'if i["user_api"] == "blas"]))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120, check=True)
    blas = json.loads(out.stdout)
    assert len(blas) >= 2 and all(n == 1 for _, n in blas), blas

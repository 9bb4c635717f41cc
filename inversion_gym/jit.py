"""The numba decorator of the scalar kernels (Eq. 1, Eq. 40, the law and the env's sampled-data loop)."""

import numba
from numba import njit

__all__ = ["kernel", "OPTIONS", "TESTED_NUMBA"]

#: Scalar kernels: compiled once and cached, numpy's error model (no division checks), and no reference
#: counting of array views (numba's private ``_nrt`` option). The kernels never allocate and every array they
#: touch outlives the call; with counting, the count updates on the views cost more than Eq. (1) itself.
#: numba keys a cached kernel to its own module's source only: after editing a kernel that kernels of other
#: modules call (``inversion.py``'s, called by ``law.py``, ``envs/stages.py`` and ``simulation.py``), delete
#: the ``__pycache__`` folders or set ``NUMBA_CACHE_DIR`` to a fresh folder, or those callers keep the old
#: compiled code.
OPTIONS = {"cache": True, "error_model": "numpy", "_nrt": False}
#: The numba releases this is tested with (pyproject.toml pins the same range); ``_nrt`` is private, so a
#: release outside it is refused here rather than trusted to keep it (``tests/test_house.py`` checks that the
#: kernels' code holds no reference counting).
TESTED_NUMBA = ((0, 59), (0, 69))

_version = tuple(int(v) for v in numba.__version__.split(".")[:2])
if not TESTED_NUMBA[0] <= _version < TESTED_NUMBA[1]:
    raise ImportError(
        f"inversion_gym's kernels rely on numba's private _nrt option, tested with numba >= 0.59, < 0.69; "
        f"numba {numba.__version__} is installed: pip install 'numba>=0.59,<0.69'"
    )
kernel = njit(**OPTIONS)

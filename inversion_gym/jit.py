"""The numba decorator of the scalar kernels (Eq. 1, Eq. 40, the law and the env's sampled-data loop)."""

from numba import njit

__all__ = ["kernel"]

#: Scalar kernels: compiled once and cached, numpy's error model (no division checks), and no reference
#: counting of array views. The kernels never allocate and every array they touch outlives the call; with
#: counting, the count updates on the views cost more than Eq. (1) itself. numba keys a cached kernel to its
#: own module's source only: after editing a kernel that kernels of other modules call (``inversion.py``'s,
#: called by ``envs/kernel.py`` and ``simulation.py``), delete the ``__pycache__`` folders or set
#: ``NUMBA_CACHE_DIR`` to a fresh folder, or those callers keep the old compiled code.
kernel = njit(cache=True, error_model="numpy", _nrt=False)

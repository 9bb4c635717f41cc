"""The numba decorator of the scalar kernels (Eq. 1, Eq. 40, the law and the env's sampled-data loop), and
the stamp their compiled cache is kept under."""

import hashlib
import os
import subprocess
import sys
import types
from pathlib import Path

import numba
import numpy as np
from numba import njit
from numba.core import caching
from numba.core.registry import CPUDispatcher

__all__ = [
    "kernel",
    "OPTIONS",
    "TESTED_NUMBA",
    "PACKAGE_STAMP",
    "package_stamp",
    "is_cold",
    "announce_compile",
    "interpreted",
    "Tiered",
    "BackgroundCompile",
    "BACKGROUND_ENV",
    "cache_path",
]

#: Scalar kernels: compiled once and cached, numpy's error model (no division checks), and no reference
#: counting of array views (numba's private ``_nrt`` option). The kernels never allocate and every array they
#: touch outlives the call; with counting, the count updates on the views cost more than Eq. (1) itself.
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


PACKAGE_DIR = Path(__file__).resolve().parent


def package_stamp(folder: Path = PACKAGE_DIR) -> str:
    """A digest of every module of the package (its path and content)."""
    digest = hashlib.sha256()
    for path in sorted(folder.rglob("*.py")):
        digest.update(str(path.relative_to(folder)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


#: The stamp of every cached kernel of the package. numba stamps a cached kernel with its own module's file
#: alone, while a kernel compiles in the kernels and the layout constants of other modules (``envs/stages.py``
#: reads ``envs/layout.py``'s offsets): an edit there would leave it running on stale offsets. Stamped with
#: the whole package, every kernel compiles anew after any edit, and is loaded from the cache otherwise.
PACKAGE_STAMP = package_stamp()


def _stamped(locator: type) -> type:
    """numba's cache locator ``locator`` for this package's kernels, with ``PACKAGE_STAMP`` as their stamp."""

    class Stamped(locator):
        def get_source_stamp(self):
            return PACKAGE_STAMP

        @classmethod
        def from_function(cls, py_func, py_file):
            if not Path(py_file).resolve().is_relative_to(PACKAGE_DIR):
                return None
            return super().from_function(py_func, py_file)

    Stamped.__name__ = Stamped.__qualname__ = f"PackageStamped{locator.__name__}"
    return Stamped


_LOCATORS = [caching.UserProvidedCacheLocator, caching.InTreeCacheLocator, caching.UserWideCacheLocator]
caching.CacheImpl._locator_classes[:0] = [_stamped(locator) for locator in _LOCATORS]


def is_cold(dispatcher) -> bool:
    """Whether a kernel's first call compiles: nothing compiled in this process and no version cached for
    this code (numba's cache index is empty for a new ``PACKAGE_STAMP``). False where numba's cache cannot be
    read (its layout is numba's own)."""
    if dispatcher.overloads:
        return False
    try:
        return not dispatcher._cache._cache_file._load_index()
    except Exception:  # another numba's internals: say nothing rather than guess
        return False


_announced = [False]  # whether this process has looked (and said so where the kernels were cold)


def announce_compile(dispatcher) -> bool:
    """Say once per process, on stderr where it is a terminal, that the env's kernels are compiling (a fresh
    install or a new code version; about 30 s of CPU, cached afterwards). Returns whether it said so."""
    if _announced[0]:
        return False
    _announced[0] = True  # looked at once per process: later envs read no cache index
    if not sys.stderr.isatty() or not is_cold(dispatcher):
        return False
    _announce(
        f"inversion_gym: compiling the env's numba kernels for this code version (once; about 30 s of CPU, "
        f"then cached in {cache_path(dispatcher)})"
    )
    return True


# ---- the first steps of a fresh install: interpreted while a background process compiles ---------------
#: Set to 0 to compile a fresh install's kernels in the calling process instead (the first call then waits).
BACKGROUND_ENV = "INVERSION_GYM_BACKGROUND_COMPILE"

_interpreted: dict = {}


def interpreted(dispatcher):
    """The plain-Python function of a kernel, calling the plain-Python functions of the kernels it calls:
    the same source run by the interpreter (numba's ``prange`` is ``range`` there). Memoized."""
    if not isinstance(dispatcher, CPUDispatcher):
        return dispatcher
    if dispatcher in _interpreted:
        return _interpreted[dispatcher]
    py = dispatcher.py_func
    scope: dict = {}
    function = types.FunctionType(py.__code__, scope, py.__name__, py.__defaults__, py.__closure__)
    _interpreted[dispatcher] = function
    for name, value in py.__globals__.items():
        scope[name] = interpreted(value) if isinstance(value, CPUDispatcher) else value
    return function


class BackgroundCompile:
    """One process per interpreter that compiles the kernels into numba's cache (``python -m module``),
    started where ``probe`` is cold. ``compiling()`` says whether it still runs: while it does, the
    ``Tiered`` kernels run interpreted; once it has ended they load the compiled kernels from the cache (or,
    if it failed, compile them in this process as before). Off with ``INVERSION_GYM_BACKGROUND_COMPILE=0``."""

    def __init__(self, module: str, probe):
        self.module, self.probe = module, probe
        self._looked = False
        self._process: subprocess.Popen | None = None

    def compiling(self) -> bool:
        if self._process is None:
            if self._looked:
                return False
            self._looked = True
            if os.environ.get(BACKGROUND_ENV, "1") == "0" or not is_cold(self.probe):
                return False
            try:
                self._process = subprocess.Popen(
                    [sys.executable, "-m", self.module],
                    stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            except OSError:  # no process to spare: compile here
                return False
            _announce(
                f"inversion_gym: compiling the env's numba kernels in a background process (once for this code "
                f"version; about 30 s of CPU, then cached in {cache_path(self.probe)}); until then the env runs "
                f"the same kernels interpreted"
            )
        if self._process.poll() is None:
            return True
        self._process = None
        return False


class Tiered:
    """A kernel called from Python: interpreted while ``background`` compiles (``interpreted``; every array
    argument is copied first and restored should the interpreter raise, e.g. a math domain error numba
    would turn into a NaN, and the compiled kernel is then called instead), compiled otherwise. ``promote``:
    the positions of read-only float32 arguments, read as float64 in the interpreter as numba does."""

    def __init__(self, dispatcher, background: BackgroundCompile, promote: tuple[int, ...] = ()):
        self.dispatcher, self.background, self.promote = dispatcher, background, promote
        self._compiled = False

    def __call__(self, *args):
        if not self._compiled:
            if self.background.compiling():
                return self._interpret(args)
            self._compiled = True  # compiled from now on
        return self.dispatcher(*args)

    def _interpret(self, args):
        saved = [a.copy() if isinstance(a, np.ndarray) else None for a in args]
        call = [np.asarray(a, np.float64) if i in self.promote else a for i, a in enumerate(args)]
        try:
            with np.errstate(all="ignore"):
                return interpreted(self.dispatcher)(*call)
        except Exception:  # numba's semantics differ here: the compiled kernel on the restored arguments
            for a, copy in zip(args, saved, strict=True):
                if copy is not None:
                    a[...] = copy
            self._compiled = True
            return self.dispatcher(*args)


def cache_path(dispatcher, default: str | None = "numba's cache") -> str | None:
    """The folder numba caches ``dispatcher`` in (``default`` where its cache cannot be read)."""
    return getattr(getattr(dispatcher, "_cache", None), "cache_path", default)


def _announce(message: str) -> None:
    if sys.stderr.isatty():
        print(message, file=sys.stderr, flush=True)

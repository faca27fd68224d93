"""The one place where numba compilation options are set.

Every kernel in the package is decorated with :func:`jit` (or :func:`jit_parallel`), so cache,
fastmath and error-model policy is decided here and nowhere else.

* ``cache=True``: compiled machine code is stored in ``__pycache__`` next to each module (or
  under ``NUMBA_CACHE_DIR``), so a second process starts without recompiling. numba checks
  only the timestamp of a function's own file, not of the kernels it calls from other files,
  so a cached kernel could outlive an edit (or an upgrade) of a callee;
  :func:`clear_stale_cache` therefore keeps a hash of all kernel sources in each cache
  directory and drops that directory's cache when it changes. Clear it by hand with
  ``softparticles cache-clear``.
* ``fastmath``: :data:`FASTMATH`, deliberately empty. Value-changing LLVM flags (``contract``,
  ``reassoc``, ``arcp``, ``afn``) let the optimiser round differently depending on the
  compilation context, so the parallel batch kernel could give results differing in the last
  bit between a process that compiled it and one that loaded it from the cache, which would
  break bit-identical resume and local-vs-cluster runs. ``nnan``/``ninf`` are never
  wanted (the kernels test for NaN/inf to report ``non_finite``); ``nsz`` would flip signs of
  zero in the output. Strict IEEE arithmetic costs little here (see benchmarks/README.md).
* ``error_model="numpy"``: division by zero yields inf/NaN instead of raising inside a compiled
  loop; the kernels report such states through their status code.
* No reference counting, unless ``allocates=True``. numba's runtime (NRT) counts references to
  arrays: a compiled function increments the count of every array argument it uses on entry and
  decrements it on exit, two atomic operations per array per call, which it rarely manages to
  elide across calls: a significant share of the hot loop of the batch kernel, where every
  right-hand side passes many arrays. The kernels here never allocate in their loops: they
  write into arrays their caller owns and keeps alive for the call, so they are compiled with
  ``_nrt=False``, which also turns any allocation in them into a compile error. The few that
  allocate (workspace constructors, the per-case drivers, the ``prange`` entry points) say so
  with ``allocates=True``. A function compiled without NRT must never return an array, not even
  one it was passed: its caller would release a reference it never got and free memory still
  in use. numba refuses only new arrays, so :func:`jit` checks every compiled signature and
  raises ``TypeError`` for an array (or a tuple holding one) returned.
* Closures are named after their constants. numba names a compiled function's machine-code
  symbol after its module, its qualified name, a counter of the compiling process and its
  argument types. Closures made by one factory share all of these but the counter, so two of
  them compiled by two processes (each the first of its process) get the same symbol; a third
  process that loads both from the cache holds two definitions of one name, and a function
  pointer to one of them resolves to the other. :func:`jit` therefore writes the closure's
  constants into its qualified name (``run_case[dim=3,n=12,stepper=1]``) before numba sees it,
  which makes the symbol, and the cache file, unique to what the code computes.
"""

from __future__ import annotations

import hashlib
import inspect
from pathlib import Path
from types import FunctionType

import numba
from numba.core import types
from numba.extending import overload

FASTMATH = frozenset()

_OPTIONS = {"cache": True, "fastmath": set(FASTMATH), "error_model": "numpy", "nogil": True}


def jit(func=None, *, allocates=False, signature=None, **overrides):
    """Compile ``func`` with the project-wide options (usable with or without arguments).

    ``allocates=True`` keeps numba's reference counting, for functions that create or return
    arrays; the default compiles an allocation-free kernel without it (see the module docstring).
    A ``signature`` compiles that one signature, at once (so only call this at first use).
    """
    options = {**_OPTIONS, **overrides}
    signatures = () if signature is None else (signature,)
    if not allocates:
        options["_nrt"] = False

    def decorate(f):
        compiled = numba.njit(*signatures, **options)(_named_after_constants(f))
        return compiled if allocates else _refusing_returned_arrays(compiled)

    return decorate if func is None else decorate(func)


def _named_after_constants(func):
    """Append the values ``func`` closes over to its ``__qualname__`` (see the module docstring).

    Only numbers and strings are allowed: they name the code they select, and numba's cache
    keys them by value. A kernel a closure calls must be a global of its module instead (a
    compiled kernel in a closure cell would make the cache key differ in every process).
    """
    if not func.__closure__:
        return func
    names = []
    for var, cell in zip(func.__code__.co_freevars, func.__closure__, strict=True):
        value = cell.cell_contents
        if not isinstance(value, (bool, int, float, str)):
            raise TypeError(
                f"{func.__qualname__}: a compiled closure may close over numbers and strings "
                f"only (they name its machine code), not {var} = {type(value).__name__}")
        names.append(f"{var}={value!r}")
    func.__qualname__ = f"{func.__qualname__}[{','.join(names)}]"
    return func


def holds_array(ty) -> bool:
    """Whether a numba type is an array or a tuple holding one."""
    if isinstance(ty, numba.types.Array):
        return True
    if isinstance(ty, numba.types.BaseTuple):
        members = ty.types if hasattr(ty, "types") else (ty.dtype,)
        return any(holds_array(t) for t in members)
    return False


def _refusing_returned_arrays(dispatcher):
    """Make ``dispatcher`` raise ``TypeError`` for a compiled signature that returns an array.

    numba registers every signature it compiles or loads from the cache with ``add_overload``.
    """
    if not isinstance(dispatcher, numba.core.registry.CPUDispatcher):
        return dispatcher  # NUMBA_DISABLE_JIT=1: a plain Python function
    register = dispatcher.add_overload

    def add_overload(cres):
        returned = cres.signature.return_type
        if holds_array(returned):
            raise TypeError(
                f"{dispatcher.py_func.__qualname__} is compiled without reference counting but "
                f"returns {returned}; decorate it with jit(allocates=True)")
        register(cres)

    dispatcher.add_overload = add_overload
    return dispatcher


def overload_options() -> dict:
    """``jit_options`` for a ``numba.extending.overload`` implementation compiled as a kernel.

    The kernels' options without reference counting; no cache of its own, as it is linked into
    (and cached with) the kernel that calls it.
    """
    options = {key: value for key, value in _OPTIONS.items() if key != "cache"}
    return {**options, "_nrt": False}


def specialise_on_literal(plain, implementation_for, literals=1, **overload_kwargs):
    """Compile only ``implementation_for(*values)`` where ``plain``'s first arguments are literals.

    numba types every branch of ``if code == ...`` even for a literal ``code`` (its branch
    pruning resolves only comparisons with None), so a kernel branching on a dimension or a
    stepper code would type, lower and optimise the code of every value. This registers an
    overload of the plain Python function ``plain``: called with integer literals as its first
    ``literals`` arguments (compile-time constants: closure constants of a kernel, or literal
    arguments passed on), numba compiles ``implementation_for(*values)`` instead, a Python
    function with ``plain``'s parameters. Called with run-time values from compiled code, it is a
    typing error. ``plain`` is the code path under ``NUMBA_DISABLE_JIT=1``. ``overload_kwargs`` go
    to ``numba.extending.overload`` (``inline``, ``jit_options``).
    """
    def typing(*arg_types):
        leading = arg_types[:literals]
        if all(isinstance(t, types.IntegerLiteral) for t in leading):
            return implementation_for(*(t.literal_value for t in leading))
        return None

    typing.__signature__ = inspect.signature(plain)  # numba checks it against the impls'
    overload(plain, prefer_literal=True, **overload_kwargs)(typing)


def forwarding(plain, target, *constants):
    """A function with ``plain``'s parameters that calls ``target(*constants, *tail)``.

    For overload implementations: ``target`` (a kernel) takes ``constants`` (compile-time values
    the literal codes decoded into, passed as literals) and then a tail of ``plain``'s
    parameters; the leading parameters it does not take (the codes that chose it) are dropped.
    """
    names = list(inspect.signature(plain).parameters)
    wanted = list(inspect.signature(getattr(target, "py_func", target)).parameters)
    tail = wanted[len(constants):]
    if names[len(names) - len(tail):] != tail:
        raise TypeError(f"{target} takes ({', '.join(wanted)}), expected {len(constants)} "
                        f"constants and a tail of ({', '.join(names)})")
    given = [f"_constant_{i}" for i in range(len(constants))]
    source = (f"def forward({', '.join(names)}):\n"
              f"    return target({', '.join(given + tail)})\n")
    namespace = {"target": target, **dict(zip(given, constants, strict=True))}
    exec(compile(source, f"<forwarding to {target}>", "exec"), namespace)
    return namespace["forward"]


def rebound(func, qualname, **names):
    """A copy of ``func`` (its code and closure) with the globals ``names`` bound to new values.

    For one code compiled against several kernels it calls (the step loop against each
    observer's). numba keys a function's cache by its qualified name, code and closure values,
    never by its globals, so every binding gets its own ``qualname``.
    """
    copy = FunctionType(func.__code__, {**func.__globals__, **names}, func.__name__,
                        func.__defaults__, func.__closure__)
    copy.__qualname__ = qualname
    copy.__doc__ = func.__doc__
    return copy


def jit_parallel(func=None, **overrides):
    """Like :func:`jit` with ``parallel=True``, for the ``prange`` batch kernels."""
    return jit(func, parallel=True, allocates=True, **overrides)


PACKAGE_DIR = Path(__file__).resolve().parent
_STAMP_NAME = "softparticles-kernel-sources.sha256"
#: Raised when code compiled from unchanged sources must not be reused (2: closures named after
#: their constants; a cache written before held closures whose symbols collide).
CACHE_EPOCH = 2


def kernel_source_hash() -> str:
    """SHA-256 of the kernel sources, ``codes.py``, this file, numba's version and the epoch."""
    digest = hashlib.sha256(f"{numba.__version__} epoch {CACHE_EPOCH}".encode())
    sources = [Path(__file__).resolve(), PACKAGE_DIR / "codes.py",
               *sorted((PACKAGE_DIR / "kernels").rglob("*.py"))]
    for path in sources:
        digest.update(path.relative_to(PACKAGE_DIR).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def cache_dirs() -> list[Path]:
    """The directories numba caches this package's kernels in, one per source folder.

    Found as numba finds them (``NUMBA_CACHE_DIR`` when set, else ``__pycache__`` next to the
    sources, else a user-wide folder), so the stale-cache check covers every location.
    """
    from numba.core import caching

    implementation = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # numba < 0.61
    found = []
    for folder in sorted({path.parent for path in (PACKAGE_DIR / "kernels").rglob("*.py")}):
        source = str(min(folder.glob("*.py")))
        for locator_class in implementation._locator_classes:
            locator = locator_class.from_function(_function_in(source), source)
            if locator is not None:
                found.append(Path(locator.get_cache_path()))
                break
    return found


def _function_in(source: str):
    """A function whose code claims to come from the file ``source`` (for numba's locators)."""
    namespace = {}
    exec(compile("def probe():\n    pass\n", source, "exec"), namespace)
    return namespace["probe"]


def cache_files() -> list[Path]:
    """The numba cache files of this package, wherever numba keeps them."""
    return [path for folder in cache_dirs() if folder.is_dir()
            for pattern in ("*.nbi", "*.nbc") for path in folder.glob(pattern)]


def clear_stale_cache() -> bool:
    """Delete the package's numba cache where it was written from other sources.

    Each cache directory holds a stamp of :func:`kernel_source_hash`; where it differs (or is
    missing), the directory's cache files are deleted and the stamp rewritten. Returns True
    when files were removed. Best effort: a directory that cannot be written is left alone.
    """
    current = kernel_source_hash()
    removed = False
    for folder in cache_dirs():
        stamp = folder / _STAMP_NAME
        try:
            if stamp.exists() and stamp.read_text() == current:
                continue
            for pattern in ("*.nbi", "*.nbc"):
                for path in folder.glob(pattern):
                    path.unlink(missing_ok=True)
                    removed = True
            folder.mkdir(parents=True, exist_ok=True)
            stamp.write_text(current)
        except OSError:
            continue
    return removed


clear_stale_cache()

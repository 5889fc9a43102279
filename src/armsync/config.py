"""armsync's JAX set-up, in one visible place.

Importing :mod:`armsync` does only what has to happen before any other code runs
(:func:`import_defaults`, called once by the package ``__init__``):

- **float64** (``jax_enable_x64``): every model, gain, tolerance and state is float64
  (docs/architecture.md); an array made before the switch would silently be float32.
- **``EQX_ON_ERROR=nan``, if the variable is unset.** Equinox reads it once, when it is
  first imported, and armsync's modules import equinox. Its default mode puts host callbacks
  (diffrax's runtime checks) into the compiled solve, and JAX keeps no executable with host
  callbacks in the persistent cache, so every process would compile the solve again (8 such
  callbacks in paper-fig4's solve). armsync validates those inputs before compiling and
  reports solver failures through statuses (``throw=False``). Set the variable yourself, or
  import equinox before armsync, to keep equinox's default.

The persistent compilation cache is set explicitly by :func:`configure`. The CLI and the
engine call :func:`ensure_configured` before their first compile, which applies the defaults
unless :func:`configure` was called first: the folder ``ARMSYNC_JAX_CACHE`` or
``~/.cache/armsync/jax`` (``ARMSYNC_JAX_CACHE=off`` disables it), and a cache folder set in
JAX's own ``jax_compilation_cache_dir`` before is kept.
"""

from __future__ import annotations

import os
import sys

__all__ = ["DEFAULT_CACHE", "configure", "ensure_configured", "import_defaults"]

DEFAULT_CACHE = os.path.join(os.path.expanduser("~"), ".cache", "armsync", "jax")
_OFF = ("", "0", "off", "none")
_state = {"configured": False, "cache_dir": None}


def import_defaults() -> None:
    """float64 and the ``EQX_ON_ERROR`` default (see the module docstring). Idempotent.

    JAX is not imported here (it takes 2-3 s, which ``armsync --help`` and ``armsync list``
    need not pay): when it is not loaded yet, ``JAX_ENABLE_X64`` in the environment makes
    it start in float64 whenever it is; when it is, its flag is set."""
    os.environ.setdefault("EQX_ON_ERROR", "nan")
    if "jax" in sys.modules:
        sys.modules["jax"].config.update("jax_enable_x64", True)
    else:
        os.environ["JAX_ENABLE_X64"] = "1"


def configure(*, cache_dir: str | os.PathLike | None = "default") -> dict:
    """Set the persistent compilation cache: ``cache_dir`` a folder, ``None`` for none, or
    ``"default"`` (``ARMSYNC_JAX_CACHE``, else ``~/.cache/armsync/jax``; a folder already in
    ``jax_compilation_cache_dir`` wins). Returns the configuration in effect."""
    import jax

    if cache_dir == "default":
        preset = jax.config.jax_compilation_cache_dir
        cache_dir = preset or os.environ.get("ARMSYNC_JAX_CACHE", DEFAULT_CACHE)
    if cache_dir is not None and str(cache_dir).strip().lower() in _OFF:
        cache_dir = None
    if cache_dir is not None:
        jax.config.update("jax_compilation_cache_dir", os.fspath(cache_dir))
        # Cache every compilation: the closed loop compiles in a few seconds, near JAX's
        # default threshold, and it is exactly what a second `armsync run` should reuse.
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    _state.update(configured=True, cache_dir=None if cache_dir is None else os.fspath(cache_dir))
    return dict(_state)


def ensure_configured() -> dict:
    """:func:`configure` with its defaults, once, unless it was called already."""
    return dict(_state) if _state["configured"] else configure()

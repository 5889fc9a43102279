"""JAX set-up shared by every module that computes: float64 and the persistent cache.

Imported for its side effects before any array is created.
"""

import os

import jax

jax.config.update("jax_enable_x64", True)

_CACHE_DIR = os.environ.get(
    "ARMSYNC_JAX_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "armsync", "jax")
)
if _CACHE_DIR and _CACHE_DIR.lower() not in ("0", "off", "none"):
    jax.config.update("jax_compilation_cache_dir", _CACHE_DIR)
    # Cache every compilation: the closed loop compiles in about a second, below JAX's
    # default threshold, and it is exactly what a second `armsync run` should reuse.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)

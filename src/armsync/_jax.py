"""JAX set-up shared by every module that computes: float64 and the persistent cache.

Imported for its side effects before any array is created.
"""

import os

# Equinox's runtime checks (inside diffrax: saveat.ts ordering, event root finding) are host
# callbacks by default, and JAX refuses to put an executable with host callbacks in the
# persistent cache, so every process would recompile the solve. armsync validates those
# inputs before compiling and reports solver failures through statuses (throw=False), so it
# asks equinox for its NaN mode instead. Effective only if equinox is not imported yet; set
# EQX_ON_ERROR yourself to override.
os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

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

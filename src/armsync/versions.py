"""Versions of armsync and of the libraries whose behaviour its results depend on."""

from importlib import metadata
import platform

_PACKAGES = ("armsync", "jax", "jaxlib", "diffrax", "equinox", "optimistix", "numpy", "scipy")


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out

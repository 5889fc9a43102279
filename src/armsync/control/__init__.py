"""Control laws. Law (9) of the paper and its continuous form (28)."""

from armsync.control.pinning import INVERSES, EdgeCoupling, PinningControl

__all__ = ["INVERSES", "EdgeCoupling", "PinningControl"]

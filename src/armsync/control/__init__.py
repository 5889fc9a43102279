"""Control laws. Law (9) of the paper and its continuous form (28)."""

from armsync.control.pinning import INVERSES, SLIDING_FORMS, EdgeCoupling, PinningControl

__all__ = ["INVERSES", "SLIDING_FORMS", "EdgeCoupling", "PinningControl"]

"""Control laws behind one interface (:class:`armsync.control.base.AbstractLaw`), registered
under their ``[control] law`` name (:data:`LAW_KINDS`). Built in: law (9) of the paper and its
continuous form (28), :class:`PinningControl`."""

from armsync.control.base import LAW_KINDS, AbstractLaw, register_law
from armsync.control.pinning import INVERSES, SLIDING_FORMS, EdgeCoupling, PinningControl

__all__ = ["INVERSES", "LAW_KINDS", "SLIDING_FORMS", "AbstractLaw", "EdgeCoupling",
           "PinningControl", "register_law"]

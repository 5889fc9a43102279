"""Control laws behind one interface (:class:`armsync.control.base.AbstractLaw`), registered
under their ``[control] law`` name (:data:`LAW_KINDS`). Built in: law (9) of the paper and its
continuous form (28), :class:`PinningControl`, and the same law over channels with
predictors, triggers, delays and losses, :class:`NetworkedControl`; a distributed observer of
the leader's exosystem with local tracking, :class:`ObserverControl`."""

from armsync.control.base import LAW_KINDS, AbstractLaw, LawInputs, register_law
from armsync.control.pinning import INVERSES, SLIDING_FORMS, EdgeCoupling, PinningControl
from armsync.control.networked import NetworkedControl
from armsync.control.observer import ObserverControl

__all__ = ["INVERSES", "LAW_KINDS", "SLIDING_FORMS", "AbstractLaw", "EdgeCoupling", "LawInputs",
           "NetworkedControl", "ObserverControl", "PinningControl", "register_law"]

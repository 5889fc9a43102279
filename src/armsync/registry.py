"""Registration of plug-ins under their TOML ``kind``: one rule for robots, laws and
schedules (each keeps its own table: ``ROBOT_KINDS``, ``LAW_KINDS``, ``SCHEDULE_KINDS``)."""

from __future__ import annotations

__all__ = ["register_kind"]


def register_kind(table: dict, cls: type, base: type) -> type:
    """Put ``cls`` into ``table`` under ``cls.kind`` after checking that it is a subclass of
    ``base`` with a non-empty string ``kind``; a second class of the same kind replaces the
    first (a test or a user's module may redefine one). Returns ``cls``, so the caller can
    be a class decorator."""
    kind = getattr(cls, "kind", None)
    if not isinstance(kind, str) or not kind:
        raise TypeError(f"{getattr(cls, '__name__', cls)!r}.kind = {kind!r}: expected a "
                        "non-empty string")
    if not (isinstance(cls, type) and issubclass(cls, base)):
        raise TypeError(f"{cls!r} is not a {base.__name__} subclass")
    table[kind] = cls
    return cls

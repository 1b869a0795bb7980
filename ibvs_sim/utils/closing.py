"""A base for objects that hold a resource until ``close()``: ``with`` closes them."""

from __future__ import annotations

from typing import Self


class ClosesOnExit:
    """``with obj: ...`` returns ``obj`` and calls ``obj.close()`` at the end."""

    def close(self) -> None:
        """Free what the object holds (subclasses define it; idempotent)."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["ClosesOnExit"]

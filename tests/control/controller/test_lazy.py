"""Lazy attributes: computed once on first access, then read from the instance (frozen
dataclasses too)."""

from __future__ import annotations

from dataclasses import dataclass

from fanfive.control.controller.lazy import lazy


@dataclass(frozen=True)
class _Frame:
    x: float
    calls: list[int]

    @lazy
    def doubled(self) -> float:
        """Twice x."""
        self.calls.append(1)
        return 2 * self.x


def test_a_lazy_attribute_is_computed_once_per_instance_and_documented() -> None:
    calls: list[int] = []
    a, b = _Frame(1.5, calls), _Frame(4.0, calls)
    assert (a.doubled, a.doubled, b.doubled, a.doubled) == (3.0, 3.0, 8.0, 3.0)
    assert len(calls) == 2
    assert _Frame.doubled.__doc__ == "Twice x."

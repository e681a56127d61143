"""Helpers shared by subcommands: parsing `k=v` kwargs and float lists."""

from __future__ import annotations

import ast
from typing import Any

__all__ = ["parse_kwargs", "parse_value"]


def parse_value(text: str) -> Any:
    """A Python literal if it parses as one (3, 0.5, True, (1, 2), 'front'), else the string."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def parse_kwargs(items: list[str] | None) -> dict[str, Any]:
    """Parse ["n_trailers=3", "drive=front"] into {"n_trailers": 3, "drive": "front"}."""
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"expected key=value, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = parse_value(v.strip())
    return out

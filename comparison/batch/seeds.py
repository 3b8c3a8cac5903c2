"""The seeds of an ensemble or sweep, as the command line gives them."""

from __future__ import annotations

from mchca import OptionError


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``1-20``, ``1,2,5`` or ``1-5,9`` (whole numbers from 0, no repeats)."""
    seeds: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        low, sep, high = part.partition("-")
        try:
            first = int(low)
            last = int(high) if sep else first
        except ValueError:
            msg = f"seeds {text!r}: expected a range such as 1-20 or a list such as 1,2,5"
            raise OptionError(msg) from None
        if first < 0 or last < first:
            msg = f"seeds {text!r}: {part!r} is not a rising range of whole numbers from 0"
            raise OptionError(msg)
        seeds.extend(range(first, last + 1))
    if len(set(seeds)) != len(seeds):
        msg = f"seeds {text!r}: a seed is given twice"
        raise OptionError(msg)
    return seeds

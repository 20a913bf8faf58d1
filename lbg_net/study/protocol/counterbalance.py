"""Condition orders for within-subject designs and their seeded assignment to subjects.

Balanced Latin square (Williams 1949): row r is the first row ``0, 1, n-1, 2, n-2, ...``
plus r (mod n); every condition follows every other exactly once, for even n. For odd n
one square cannot do that, so the rows and their mirrors are used (2n orders).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np



def balanced_latin_square(n: int, double_odd: bool = True) -> list[tuple[int, ...]]:
    """Rows of condition indices 0..n-1."""
    if n < 1:
        raise ValueError("no conditions to order")
    if n == 1:
        return [(0,)]
    first, low, high = [0], 1, n - 1
    while len(first) < n:
        first.append(low)
        low += 1
        if len(first) < n:
            first.append(high)
            high -= 1
    rows = [tuple((c + r) % n for c in first) for r in range(n)]
    if n % 2:
        if not double_odd:
            raise ValueError(f"a balanced Latin square of an odd number of conditions ({n}) is not balanced "
                             "for carry-over; use the double square (double_odd: true) or full_permutation")
        rows += [tuple(reversed(r)) for r in rows]
    return rows


def orders_for(method: str, conditions: Sequence[str], double_odd: bool = True) -> list[tuple[str, ...]]:
    """Every order ``method`` (balanced_latin_square, full_permutation, fixed) gives, by name."""
    names = tuple(conditions)
    if method == "fixed":
        return [names]
    if method == "full_permutation":
        if len(names) > 8:
            raise ValueError(f"full_permutation of {len(names)} conditions is {len(names)}! orders")
        return list(itertools.permutations(names))
    return [tuple(names[i] for i in row) for row in balanced_latin_square(len(names), double_odd)]


def assign_orders(n_orders: int, n_subjects: int, seed: int) -> list[int]:
    """Order index of each subject: block b (subjects b·n_orders ...) gets a seeded permutation
    of all orders, so every complete block is balanced and the first subjects of a study
    are as balanced as their number allows."""
    out: list[int] = []
    block = 0
    while len(out) < n_subjects:
        out += [int(i) for i in np.random.default_rng([seed, block]).permutation(n_orders)]
        block += 1
    return out[:n_subjects]

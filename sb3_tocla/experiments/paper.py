"""The paper's published figures (Tables III, IV and V), to set a reproduction's results next to them."""

from __future__ import annotations

from sb3_tocla import registry

__all__ = ["ALGORITHMS", "TABLE_III", "TABLE_IV", "TABLE_IV_GENERATIONS", "TABLE_V", "TABLE_V_EPISODES"]

#: the paper's algorithms, in its tables' order
ALGORITHMS = tuple(registry.ALGORITHMS)

#: Table III: mean and standard deviation of each gene's best value over ten optimisation runs
#: (a copy of the registry's :attr:`sb3_tocla.registry.AlgorithmSpec.table_iii`)
TABLE_III: dict[str, dict[str, tuple[float, float]]] = {
    name: dict(spec.table_iii) for name, spec in registry.ALGORITHMS.items()
}

#: the generations of Table IV's rows
TABLE_IV_GENERATIONS = (0, 24, 49, 99, 149, 199, 249, 299, 349, 399)

#: Table IV: mean and standard deviation over ten optimisation runs of the best fitness at each
#: generation of :data:`TABLE_IV_GENERATIONS` (the last row, generation 399, is the lowest fitness reached)
TABLE_IV: dict[str, list[tuple[float, float]]] = {
    "AC": [(20542, 3832), (11609, 6856), (7384, 4873), (3961, 682), (3755, 648), (3570, 371), (3491, 416), (3405, 329),
           (3372, 330), (3341, 315)],
    "CACLA": [(16728, 6929), (3837, 401), (3260, 532), (2824, 189), (2674, 185), (2649, 181), (2616, 202), (2616, 202),
              (2602, 201), (2564, 229)],
    "FAC": [(21030, 4412), (5278, 3052), (3556, 1122), (2731, 179), (2579, 163), (2549, 163), (2507, 203), (2424, 140),
            (2419, 139), (2419, 139)],
    "TOCLA": [(12083, 7514), (3503, 673), (2758, 321), (2368, 151), (2333, 190), (2315, 192), (2218, 185), (2217, 185),
              (2217, 185), (2187, 191)],
}  # fmt: skip

#: the episodes (counted from 0) of Table V's rows
TABLE_V_EPISODES = (0, 9, 19, 29, 39, 49, 59, 69, 79, 89, 99)

#: Table V: mean and standard deviation of the return over 20 learning runs at each episode of :data:`TABLE_V_EPISODES`
TABLE_V: dict[str, list[tuple[float, float]]] = {
    "AC": [(-53, 1), (-43, 32), (-21, 58), (2, 66), (5, 70), (6, 69), (6, 70), (5, 70), (4, 71), (4, 71), (3, 72)],
    "CACLA": [(-46, 23), (-12, 55), (17, 63), (75, 31), (86, 7), (90, 2), (91, 1), (91, 1), (91, 1), (91, 1), (91, 1)],
    "FAC": [(-30, 44), (37, 54), (88, 7), (90, 2), (89, 5), (91, 3), (90, 3), (91, 2), (91, 2), (91, 2), (91, 2)],
    "TOCLA": [(-41, 32), (17, 61), (83, 6), (89, 2), (90, 3), (91, 1), (91, 1), (90, 1), (91, 1), (91, 1), (91, 1)],
}

"""benchmarks/slot_assignment.py: a road user keeps its slot; new ones fill free slots, soonest first."""

from __future__ import annotations

from types import SimpleNamespace


def _frame(*actors):
    ego = SimpleNamespace(x=0.0, y=0.0, heading=0.0, speed=0.0)
    return SimpleNamespace(
        ego=ego, actors=[SimpleNamespace(id=i, x=x, y=y, speed=0.0, heading=0.0) for i, x, y in actors]
    )


def test_stable_slots_by_hand(load_benchmark):
    slots = load_benchmark("slot_assignment").StableSlots(3)
    # b is nearer (sooner at zero closing speed) than a: b takes slot 0, a slot 1
    assert slots.assign(_frame(("a", 20.0, 0.0), ("b", 10.0, 0.0))) == [1, 0, None]
    # a overtakes b in distance, and c arrives: a and b keep their slots, c takes the free one
    assert slots.assign(_frame(("b", 15.0, 0.0), ("a", 5.0, 0.0), ("c", 30.0, 0.0))) == [0, 1, 2]
    # b leaves the sensor range: its slot is freed and the next new road user takes it
    assert slots.assign(_frame(("a", 5.0, 0.0), ("c", 30.0, 0.0), ("b", 500.0, 0.0))) == [None, 0, 1]
    assert slots.assign(_frame(("a", 5.0, 0.0), ("c", 30.0, 0.0), ("d", 12.0, 0.0))) == [2, 0, 1]


def test_cost_within_k_steps_by_hand(load_benchmark):
    import numpy as np

    cost_within = load_benchmark("slot_assignment").cost_within
    cost = np.array([0.0, 0.0, 0.0, 1.0])
    assert cost_within(cost, 1).tolist() == [0.0, 0.0, 0.0, 1.0]  # the paper's label
    assert cost_within(cost, 2).tolist() == [0.0, 0.0, 1.0, 1.0]
    assert cost_within(cost, 3).tolist() == [0.0, 1.0, 1.0, 1.0]

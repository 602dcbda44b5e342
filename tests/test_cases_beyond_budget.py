"""The best model per budget (cases/beyond_budget.py) on certified records: gains per band and
roughness, per-case and ring targets, the cheapest configuration per target and the closest one
where none meets it."""

import pytest

from approxlab.cases.beyond_budget import GAIN_TARGETS, TARGETS, assess, budget_table, cheapest
from approxlab.cases.beyond_rings import RING_METRIC

ROUGH = (0.3, 0.8)


def _means(gains):
    """Split-sum 0.2, split-sum-dominant 0.4 everywhere (the better one: 0.2); each method's FLIP
    0.2 / gain."""
    out = {}
    for r in ROUGH:
        for band in GAIN_TARGETS:
            out[(r, "split-sum", band)] = 0.2
            out[(r, "split-sum-dominant", band)] = 0.4
            for method, g in gains.items():
                out[(r, method, band)] = 0.2 / g(r, band)
    return out


def _case(method, above, above_noise):
    return {"method": method, "above": above, "above_noise": above_noise, "env": "city"}


def _ring(method, r, found):
    return {"metric": RING_METRIC, "method": method, "roughness": r, "found": found}


COSTS = {
    "cheap": {"taps": 2, "lut_values": 100},
    "good": {"taps": 4, "lut_values": 500},
    "good-small": {"taps": 4, "lut_values": 300},
    "wide": {"taps": 6, "lut_values": 10},
}


def _scenario():
    gains = {
        # meets mid and normal everywhere, grazing only at r = 0.3
        "cheap": lambda r, b: {"grazing": 2.5 if r == 0.3 else 1.8, "mid": 1.6, "normal": 1.2}[b],
        # meets every gain target; rings at r = 0.8
        "good": lambda r, b: 3.0,
        # meets every gain target, normal exactly at the target, no ring, one case above noise
        "good-small": lambda r, b: 1.15 if b == "normal" else 2.0,
        "wide": lambda r, b: 10.0,  # more than 4 taps: never assessed
    }
    cases = [_case("cheap", True, False), _case("cheap", False, False),
             _case("good", False, False), _case("good-small", True, True),
             _case("wide", False, False)]  # fmt: skip
    rings = [_ring("good", 0.8, True), _ring("good", 0.3, False),
             _ring("good-small", 0.3, True), _ring("split-sum", 0.3, True),  # control flagged
             _ring("split-sum", 0.8, False), _ring("cheap", 0.8, False)]  # fmt: skip
    return _means(gains), cases, rings


def test_assessment_and_the_cheapest_per_target():
    means, cases, rings = _scenario()
    a = assess(means, cases, rings, COSTS)
    assert set(a) == {"cheap", "good", "good-small"}  # "wide" has 6 taps
    assert a["cheap"]["gains"]["grazing"] == {"0.3": pytest.approx(2.5), "0.8": pytest.approx(1.8)}
    assert a["cheap"]["worst_gain"]["grazing"] == {"gain": pytest.approx(1.8), "roughness": 0.8}
    assert a["cheap"]["met"] == {"per-case": True, "grazing": False, "mid": True, "normal": True,
                                 "no-ring": True, "all": False}  # fmt: skip
    assert (a["cheap"]["above"], a["cheap"]["above_noise"], a["cheap"]["cases"]) == (1, 0, 2)
    # a ring where the split-sum control is flagged too is unresolved, not counted
    assert a["good-small"]["rings_at"] == [] and a["good-small"]["rings_unresolved_at"] == [0.3]
    # ... and where the detector answers at no roughness, no-ring is not shown, so not met
    assert not a["good-small"]["met"]["no-ring"]
    assert a["cheap"]["met"]["no-ring"]  # answered at r = 0.8, no ring
    assert a["good"]["rings_at"] == [0.8] and not a["good"]["met"]["no-ring"]
    assert a["good-small"]["met"]["normal"]  # exactly at the target meets it
    assert not a["good-small"]["met"]["per-case"]
    best = cheapest(a)
    assert set(best) == set(TARGETS)
    assert best["per-case"]["method"] == "cheap"  # 2 taps
    assert best["mid"]["method"] == "cheap"
    assert best["grazing"]["method"] == "good-small"  # 4 taps both: fewer LUT values wins
    assert best["grazing"]["meeting"] == ["good-small", "good"]
    assert best["no-ring"]["method"] == "cheap"
    # nobody meets everything: the closest is named, with what it misses
    assert best["all"]["method"] is None and best["all"]["closest"] is not None
    lines = budget_table(a, best)
    assert any(line.startswith("| all | none (closest:") for line in lines)
    assert any("| grazing | **good-small** | 4 | 300 | 2 |" in line for line in lines)
    row = next(line for line in lines if line.startswith("| cheap |"))
    assert "1.80 (r=0.8) (miss)" in row and "1 / 0 of 2" in row


def test_a_gain_target_no_one_meets_names_the_closest_and_its_shortfall():
    means, cases, rings = _scenario()
    means = {k: (v * 2.0 if k[1] in ("good", "good-small") else v) for k, v in means.items()}
    a = assess(means, cases, rings, COSTS)
    best = cheapest(a)
    assert best["grazing"]["method"] is None
    assert best["grazing"]["closest"] == "cheap"  # 1.8 beats 1.5 and 1.0
    row = next(line for line in budget_table(a, best) if line.startswith("| grazing |"))
    assert "1.80x at r = 0.8 against 2x" in row

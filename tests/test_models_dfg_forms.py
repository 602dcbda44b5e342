"""The published DFG forms reproduce their formulas at hand-computed points.

Each expected value is the published formula worked out by hand for that point (the steps are in
the comments); the Python expression beside it only repeats that arithmetic to full precision.
The model is evaluated through the formula parser, an independent path. Tolerance 1e-12: both
sides are float64 evaluations of the same arithmetic.
"""

import numpy as np
import pytest

from approxlab.errors import ApproxlabError
from approxlab.models.dfg_forms import FORM_NAMES, dfg_form, specular

CASES = [
    # course notes, r = 0.5, mu = 0.5: alpha = 0.25, bias = 2^-(3.5 + 1) = 0.0441942;
    # min(0.5, 0.739 + 0.1615) - 0.434 = 0.066 > bias, scale = 1 - 0.0441942 - 0.25 * 0.066
    # = 0.9393058
    ("course-notes", 0.5, 0.5, 1 - 2**-4.5 - 0.25 * 0.066, 2**-4.5),
    # r = 1, mu = 0: alpha = 1, bias = 2^-4 = 0.0625; min(1, 0.739) - 0.434 = 0.305 > bias,
    # scale = 1 - 0.0625 - 0.305 = 0.6325
    ("course-notes", 1.0, 0.0, 0.6325, 0.0625),
    # r = 0.2, mu = 1: alpha = 0.04, bias = 2^-7.16 = 0.0069924; min(0.2, 1.062) - 0.434 < bias,
    # so max(...) = bias and scale = 1 - bias - 0.04 bias = 0.9927279
    ("course-notes", 0.2, 1.0, 1 - 1.04 * 2**-7.16, 2**-7.16),
    # Karis, r = 0.5, mu = 0.5: t = (0.5, 0.02875, 0.754, -0.029); min(0.25, 2^-4.64 = 0.0401)
    # = 0.0401, a = 0.0401 * 0.5 + 0.02875 = 0.0488; scale = -1.04 a + 0.754 = 0.7032,
    # bias = 1.04 a - 0.029 = 0.0218
    (
        "karis-2013",
        0.5,
        0.5,
        -1.04 * (2**-4.64 * 0.5 + 0.02875) + 0.754,
        1.04 * (2**-4.64 * 0.5 + 0.02875) - 0.029,
    ),
    # r = 0.9, mu = 0.1: t = (0.1, 0.01775, 0.5252, -0.0202); min(0.01, 2^-0.928 = 0.526) = 0.01,
    # a = 0.001 + 0.01775 = 0.01875; scale = 0.5252 - 0.0195 = 0.5057, bias = 0.0195 - 0.0202
    ("karis-2013", 0.9, 0.1, 0.5252 - 1.04 * 0.01875, 1.04 * 0.01875 - 0.0202),
    # Narkowicz, r = 0.5, mu = 0.5: s = 0.25, t = (0.718925, 0.1359, -0.0266525, 0.80075);
    # min(0.1359, 2^-3.836 = 0.070024) = 0.070024; bias = 0.718925 * 0.070024 - 0.0266525
    # = 0.02369, scale = 0.80075 - bias = 0.77706
    (
        "narkowicz-2014",
        0.5,
        0.5,
        0.80075 - (0.718925 * 2**-3.836 - 0.0266525),
        0.718925 * 2**-3.836 - 0.0266525,
    ),
    # r = 0, mu = 1: s = 1, t = (1.1498, 1.2969, -0.04463, 1.7765); min(1.2969, 2^-7.672) =
    # 0.0049033, bias = sat(0.005638 - 0.04463 < 0) = 0, scale = sat(1.7765) - 0 = 1
    ("narkowicz-2014", 0.0, 1.0, 1.0, 0.0),
    # Lazarov, r = 0.5 (x = 0.5), mu = 0.5: min(-0.0844 + 0.47375 = 0.38935,
    # 0.9903 - 2.4265 + 2.101 - 0.633625 = 0.031175) = 0.031175 = bias; delta = 0.6045 + 0.8495
    # - 0.2614 - 0.90075 + 0.351 + 0.048475 + 0.332625 = 1.02395 -> sat = 1, scale = 0.968825
    ("lazarov-2013", 0.5, 0.5, 1 - 0.031175, 0.031175),
    # r = 1 (x = 0), mu = 0: bias = sat(min(0, 0.9903)) = 0, delta = sat(0.6045), scale = 0.6045
    ("lazarov-2013", 1.0, 0.0, 0.6045, 0.0),
]


@pytest.mark.parametrize(("name", "r", "mu", "scale", "bias"), CASES)
def test_published_form_at_hand_computed_point(name, r, mu, scale, bias):
    model = dfg_form(name)
    values = model.evaluate(model.start, {"r": r, "mu": mu})
    assert values["scale"] == pytest.approx(scale, abs=1e-12)
    assert values["bias"] == pytest.approx(bias, abs=1e-12)
    # f0 * scale + bias is the pre-integrated specular
    assert specular(model, model.start, {"r": r, "mu": mu}, 0.04) == pytest.approx(
        0.04 * scale + bias, abs=1e-12
    )


def test_every_form_vectorizes_and_exports_glsl():
    r, mu = np.meshgrid(np.linspace(0, 1, 5), np.linspace(0, 1, 7), indexing="ij")
    for name in FORM_NAMES:
        model = dfg_form(name)
        out = model.eval(model.start, {"r": r, "mu": mu})
        assert out.shape == (2, 5, 7) and np.all(np.isfinite(out))
        code = model.glsl(model.start)
        assert "out float scale" in code and "out float bias" in code
        assert model.citation


def test_op_counts_are_the_hand_counted_ones():
    # course notes: alpha = r*r (1); bias: 7*mu, 4*alpha, +, neg, exp2 (5); scale: 0.323*mu, +,
    # min, - 0.434, max, alpha*, 1 - bias, - (8) -> bias alone 6, everything 14
    notes = dfg_form("course-notes")
    assert notes.op_count("bias") == 6
    assert notes.op_count("scale") == 14
    assert notes.op_count() == 14


def test_unknown_form_is_rejected():
    with pytest.raises(ApproxlabError, match="'name' parameter of DFGForm"):
        dfg_form("karis-2014")

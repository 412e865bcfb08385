"""The sweep figures bin a randomized campaign's continuous parameters (companion.evaluation.plot_sweep)."""

from companion.evaluation.plot_sweep import BINS, MAX_CATEGORIES, _groups


def rows(values):
    return [{"controller": "contact", "params": {"speed_m_s": v}, "success": True} for v in values]


def test_few_distinct_values_stay_categories_and_many_are_binned():
    vals, by_ctrl, cat = _groups(rows([0.5, 1.0, 1.5, 1.0]), "speed_m_s")
    assert vals == [0.5, 1.0, 1.5] and len(by_ctrl["contact"]) == 4
    assert [cat(r) for r in rows([1.0])] == [1.0]
    many = [0.3 + 2.7 * k / 49 for k in range(50)]
    vals, by_ctrl, cat = _groups(rows(many) + [{"params": {"speed_m_s": "x"}}], "speed_m_s")
    assert len(many) > MAX_CATEGORIES and len(vals) == BINS and len(by_ctrl["contact"]) == 50
    cats = [cat(r) for r in rows(many)]
    assert set(cats) == set(vals) and cats == sorted(cats)  # every value in a bin, in order
    assert cat(rows([3.0])[0]) == vals[-1] and cat(rows([0.3])[0]) == vals[0]  # the ends included

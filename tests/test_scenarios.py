import pytest

from akhcfs_sumo.errors import ScenarioError
from akhcfs_sumo.scenarios import expand_scenarios, mixed_scenarios, parse_scenario


def test_counts_and_order():
    four = mixed_scenarios(4)
    assert len(four) == 15 and len(set(four)) == 15
    assert len(mixed_scenarios(3)) == 7
    assert "HHHH" not in four and "AAAA" in four and "HAAA" in four
    assert all(len(s) == 4 and "A" in s for s in four)


def test_all_expands_and_first_letter_is_first_follower():
    assert expand_scenarios("all") == mixed_scenarios(4)
    assert expand_scenarios("all", n_followers=3) == mixed_scenarios(3)
    assert expand_scenarios("haaa, AHHH") == ["HAAA", "AHHH"]


@pytest.mark.parametrize("bad", ["HXAA", "HHHH", "HHH", "HA", "AAAAA", "", "all5", "H A A"])
def test_invalid_scenarios_name_the_allowed_form(bad):
    with pytest.raises(ScenarioError, match=r"H \(human\) and A|no autonomous|no scenario"):
        expand_scenarios(bad)


def test_parse_is_case_insensitive():
    assert parse_scenario("haaa") == "HAAA"

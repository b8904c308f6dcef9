"""Verdicts of the paper table: a paper number against the spread of our runs."""

from __future__ import annotations

from rant.experiments.papertable import judge


def test_a_paper_number_inside_the_runs_spread_is_reproduced() -> None:
    assert judge(0.5, [0.4, 0.45, 0.5, 0.55, 0.6]).verdict == "reproduced"


def test_outside_the_spread_the_comparison_decides() -> None:
    ours_on, ours_off = [0.70, 0.72, 0.74], [0.80, 0.82, 0.84]
    # The paper: on 0.656 > off 0.339; ours: on < off -> contradicted.
    assert judge(0.656, ours_on, 0.339, ours_off).verdict == "contradicted"
    # The paper: coverage on 0.181 > off 0.146; ours on 0.40 > off 0.30 -> same direction.
    assert judge(0.181, [0.39, 0.40, 0.41], 0.146, [0.29, 0.30, 0.31]).verdict == "same direction"


def test_without_a_comparison_it_says_which_side() -> None:
    assert judge(0.133, [0.008, 0.009, 0.01]).verdict == "not reproduced (ours lower)"
    assert judge(0.085, [0.2, 0.25, 0.3]).verdict == "not reproduced (ours higher)"
    assert judge(0.1, []).verdict == "no runs"

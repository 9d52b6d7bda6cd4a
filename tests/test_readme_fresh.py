"""The README's results sections are the output of ``safemotion_app.readme`` on the committed
``results/*/metrics.json``: edit either and this fails until ``make readme`` is run."""

from __future__ import annotations

import copy

from safemotion_app.readme import ROOT, load_results, main, render


def test_readme_results_are_generated() -> None:
    assert main(["--check"]) == 0


def test_a_changed_result_changes_the_readme() -> None:
    text = (ROOT / "README.md").read_text()
    results = load_results()
    assert render(text, results) == text
    edited = copy.deepcopy(results)
    edited["pick_place_iiwa"]["controllers"]["ocp+qp"]["unsafe_samples"] += 7
    assert render(text, edited) != text

"""The claims table: records, verdicts of the fast live claims, the committed
``results/claims/`` against a fresh run (within tolerances that another CPU's rounding stays
inside), and a check fed bad data that must fail."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import pytest

from safemotion_app import claims
from safemotion_app.commands.reproduce import run_claims

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "results" / "claims"


@pytest.fixture(scope="module")
def fast() -> dict[int, dict]:
    return {r["id"]: r for r in run_claims(fast_only=True, quiet=True)}


@pytest.fixture(scope="module")
def committed() -> dict[int, dict]:
    path = COMMITTED / "claims.json"
    assert path.is_file(), f"{path} missing: run `make claims`"
    return {r["id"]: r for r in json.loads(path.read_text())["claims"]}


def _keys_ok(rec: dict) -> None:
    assert set(claims.KEYS) <= set(rec), rec.keys()
    assert rec["verdict"] in ("reproduced", "not reproduced", "not checked here")
    assert rec["numbers"]["checks"], rec["id"]
    for c in rec["numbers"]["checks"]:
        assert {"check", "value", "op", "threshold", "passed"} <= set(c)
    assert (rec["verdict"] == "reproduced") == all(c["passed"] for c in rec["numbers"]["checks"])


def test_every_record_has_the_keys(fast: dict, committed: dict) -> None:
    assert sorted(committed) == [cid for cid, _, _ in claims.CLAIMS]
    for rec in [*fast.values(), *committed.values()]:
        _keys_ok(rec)


@pytest.mark.parametrize("cid", [1, 2, 3, 7])
def test_fast_claims_reproduce(fast: dict, cid: int) -> None:
    assert fast[cid]["verdict"] == "reproduced", fast[cid]["reason"]


def test_fig6_claim_is_judged_on_both_numbers(fast: dict) -> None:
    """Claim 6 measures a lower mean m_u with minimisation; its verdict follows the end value
    too (measured: mean 3.5 % lower, end 1 % higher: not reproduced, see claims.md)."""
    n = fast[6]["numbers"]
    assert n["mean_reduction"] > 0
    names = [c["check"] for c in n["checks"]]
    assert any("end" in c for c in names) and any("mean" in c for c in names)


#: Below this magnitude a number is a rounding residual (claim 7's twist error of a sum of
#: products of O(1) terms, about 1e-15): its digits depend on the CPU's instruction paths
#: (FMA, SIMD width, the BLAS kernel numpy picks for it), e.g. 4.7e-15 written on one machine
#: and 7.4e-15 computed on another. Only that it is a residual is compared: both below this,
#: five orders of magnitude under the checks' 1e-9 thresholds.
RESIDUAL = 1e-10
#: Relative tolerance of every other number. The records keep 4 significant digits
#: (``claims._round``), so two runs whose unrounded values differ at rounding level can still
#: straddle a rounding boundary and differ by one unit of the 4th digit, at most 1e-3 of the
#: value; 2e-3 allows that and nothing a changed computation would produce.
REL = 2e-3


def number_differences(committed: Any, fresh: Any, path: str = "") -> list[str]:
    """Where ``fresh`` differs from ``committed`` beyond the tolerances above: structure,
    keys, texts, booleans and integers exactly (a check's name, operator, threshold, its
    verdict), floats within ``RESIDUAL`` / ``REL``. Empty when they agree."""
    if isinstance(committed, dict) and isinstance(fresh, dict):
        if committed.keys() != fresh.keys():
            return [f"{path}: keys {sorted(committed)} != {sorted(fresh)}"]
        out = []
        for k in committed:
            out += number_differences(committed[k], fresh[k], f"{path}.{k}")
        return out
    if isinstance(committed, list) and isinstance(fresh, list):
        if len(committed) != len(fresh):
            return [f"{path}: {len(committed)} items != {len(fresh)}"]
        out = []
        for i, (a, b) in enumerate(zip(committed, fresh, strict=True)):
            out += number_differences(a, b, f"{path}[{i}]")
        return out
    numeric = all(
        isinstance(x, int | float) and not isinstance(x, bool) for x in (committed, fresh)
    )
    if numeric and (isinstance(committed, float) or isinstance(fresh, float)):
        a, b = float(committed), float(fresh)
        if abs(a) < RESIDUAL and abs(b) < RESIDUAL:
            return []
        if math.isclose(a, b, rel_tol=REL, abs_tol=0.0):
            return []
        return [f"{path}: committed {a!r}, fresh {b!r} (tolerance {REL:g} relative)"]
    if type(committed) is not type(fresh) or committed != fresh:
        return [f"{path}: committed {committed!r}, fresh {fresh!r}"]
    return []


def test_committed_table_matches_a_fresh_run(fast: dict, committed: dict) -> None:
    """The fast claims computed now against the committed ``claims.json``: the same verdicts,
    checks and numbers within the tolerances above (a committed number is one machine's)."""
    for cid, rec in fast.items():
        assert committed[cid]["verdict"] == rec["verdict"], cid
        assert committed[cid]["computed"] == rec["computed"], cid
        assert not number_differences(committed[cid]["numbers"], rec["numbers"], str(cid))


def test_committed_table_is_the_committed_records() -> None:
    """``claims.md`` is rendered from ``claims.json`` (both committed: compared exactly)."""
    md = (COMMITTED / "claims.md").read_text()
    for rec in json.loads((COMMITTED / "claims.json").read_text())["claims"]:
        assert claims.markdown_row(rec) in md, f"claim {rec['id']}: claims.md is stale"


def test_the_tolerant_comparison_fails_where_it_must(committed: dict) -> None:
    """Rounding-level changes pass; a changed number, verdict or residual scale does not."""
    numbers = committed[7]["numbers"]
    noisy = copy.deepcopy(numbers)
    noisy["max_twist_error"] = 7.383e-15  # another CPU's rounding residual
    assert not number_differences(numbers, noisy)
    grown = copy.deepcopy(numbers)
    grown["max_twist_error"] = 1e-6  # no longer a rounding residual
    assert number_differences(numbers, grown)
    one = copy.deepcopy(committed[1]["numbers"])
    one["minima_kg"][0] *= 1 + 1e-3  # one unit of the 4th digit: rounding
    assert not number_differences(committed[1]["numbers"], one)
    one["minima_kg"][0] *= 1 + 1e-2
    assert number_differences(committed[1]["numbers"], one)
    flipped = copy.deepcopy(committed[1]["numbers"])
    flipped["checks"][0]["passed"] = not flipped["checks"][0]["passed"]
    assert number_differences(committed[1]["numbers"], flipped)
    counted = copy.deepcopy(committed[1]["numbers"])
    counted["checks"][0]["value"] += 1  # an integer count: exact
    assert number_differences(committed[1]["numbers"], counted)


def test_committed_metrics_claims_read_the_current_scenario(committed: dict) -> None:
    for cid in (4, 5, 9):
        assert "DIFFERS" not in committed[cid]["computed"], committed[cid]["computed"]
        assert "matches" in committed[cid]["computed"]


def test_fig5_claim_fed_bad_data_is_not_reproduced() -> None:
    data, _ = claims._committed_metrics("pick_place_iiwa")
    good = claims.claim_fig5_qualitative(copy.deepcopy(data))
    bad_data = copy.deepcopy(data)
    for s in bad_data["controllers"]["nominal"]["segments"]:
        s["unsafe_samples"] = 0  # a nominal controller that is never unsafe
    bad = claims.claim_fig5_qualitative(bad_data)
    assert bad["verdict"] == "not reproduced"
    assert "nominal unsafe samples" in bad["reason"]
    failed = [c["check"] for c in bad["numbers"]["checks"] if not c["passed"]]
    assert len(failed) > len([c for c in good["numbers"]["checks"] if not c["passed"]])


def test_fig5_visible_claim_fails_when_massmin_is_not_faster() -> None:
    """Claim 9 can fail: SMU + minimisation no faster than the SMU is not reproduced."""
    data, _ = claims._committed_metrics("paper1_fig5_iiwa")
    assert claims.claim_fig5_visible(copy.deepcopy(data))["verdict"] == "reproduced"
    smu = {s["name"]: s for s in data["controllers"]["smu"]["segments"]}
    for s in data["controllers"]["smu+massmin"]["segments"]:
        s["duration_s"] = smu[s["name"]]["duration_s"]
    bad = claims.claim_fig5_visible(data)
    assert bad["verdict"] == "not reproduced" and "shorter than smu" in bad["reason"]


def test_fig5_ratio_passes_when_the_data_show_the_papers_effect() -> None:
    """The quantitative check can pass: fed the paper's own 2.6 s / 1.2 s it reproduces."""
    seg = {"segments": [{"name": "1->2", "duration_s": 2.6}]}
    seg_mm = {"segments": [{"name": "1->2", "duration_s": 1.2}]}
    data = {n: {"controllers": {"smu": seg, "smu+massmin": seg_mm}}
            for n in ("pick_place_iiwa", "pick_place_panda")}  # fmt: skip
    rng = {n: {"m_min_kg": 1.0, "m_max_kg": 5.0} for n in data}
    assert claims.claim_fig5_quantitative(data, rng)["verdict"] == "reproduced"
    seg["segments"][0]["duration_s"] = 1.3
    assert claims.claim_fig5_quantitative(data, rng)["verdict"] == "not reproduced"


def test_check_compares_as_written() -> None:
    assert claims.check("x", 1.0, "<", 2.0)["passed"]
    assert not claims.check("x", 2.0, "<", 2.0)["passed"]
    rec = claims.record(0, "P1", "s", "st", "c", {"a": 1.23456}, [claims.check("x", 3, "==", 4)])
    assert rec["verdict"] == "not reproduced" and "x: 3 (needs == 4)" in rec["reason"]
    assert rec["numbers"]["a"] == 1.235


def test_cli_reproduce_fast_json(capsys: pytest.CaptureFixture[str], monkeypatch) -> None:
    from safemotion_app.cli import main
    from safemotion_app.commands import reproduce

    monkeypatch.setattr(reproduce, "run_claims", lambda fast_only, quiet: [])
    assert main(["reproduce", "--fast", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"claims": []}

"""The claims table (issue 16): records, verdicts of the fast live claims, the committed
``results/claims/`` against a fresh run, and a check fed bad data that must fail."""

from __future__ import annotations

import copy
import json
from pathlib import Path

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


def test_committed_table_matches_a_fresh_run(fast: dict, committed: dict) -> None:
    md = (COMMITTED / "claims.md").read_text()
    for cid, rec in fast.items():
        assert committed[cid]["verdict"] == rec["verdict"], cid
        assert committed[cid]["numbers"] == rec["numbers"], cid
        assert claims.markdown_row(rec) in md, f"claim {cid}: claims.md is stale: make claims"
    for cid, rec in committed.items():
        assert claims.markdown_row(rec) in md, cid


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

"""`geardyn validate --quick` (issue 6): every check passes or is a stated known difference;
the report, figures and summary.json are written and agree."""

import json

from geardyn_ros.cli import main


def test_validate_quick(tmp_path, capsys):
    out = tmp_path / "val"
    assert main(["validate", "--quick", "--out", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    summary = json.loads((out / "summary.json").read_text())
    checks = summary["checks"]
    assert len(checks) >= 30
    assert summary["counts"]["fail"] == 0
    assert {c["verdict"] for c in checks} <= {"pass", "differs"}
    for c in checks:  # every check carries its value, the paper's, a tolerance and a verdict
        assert c["value"] is not None
        assert c["paper"] is not None
        assert c["tolerance"]
        assert (c["verdict"] == "pass") == c["ok"]
        if c["verdict"] == "differs":
            assert c["known_difference"]  # said, and by how much
    lines = [p for p in printed if p.split()[:1] and p.split()[0] in ("PASS", "DIFFERS", "FAIL")]
    assert len(lines) == len(checks)  # one verdict line per check
    report = (out / "report.md").read_text()
    for sec in summary["sections"]:
        assert sec["title"] in report
        for fig in sec["figures"]:
            assert (out / fig).stat().st_size > 5000
            assert f"]({fig})" in report
    ids = {c["id"] for c in checks}
    for needed in ("fig11a", "fig5_h2", "fig8_ste", "table3_ii_a", "fig10_b", "fig13_sum_ii_b", "fig14_x",
                   "fig17_a", "fig18", "fig19_a", "fig20_21", "eq21_1", "oloa", "stepper_example_i",
                   "contact_hysteresis_band", "contact_softening", "contact_kept_equals_linear"):  # fmt: skip
        assert needed in ids

"""`armsync reproduce paper`: every claim computed, files written (one full run, ~40 s)."""

import json

import numpy as np
import pytest

from armsync.report.reproduce import PAPER_LAPLACIAN as PAPER_L  # the paper's L_A, as printed
from armsync.report.reproduce import reproduce_paper


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    return out, reproduce_paper(out, log=lambda _: None)


def test_files_and_figures_are_written(report):
    out, rep = report
    assert (out / "reproduce.md").read_text().count("|") > 50
    saved = json.loads((out / "reproduce.json").read_text())
    assert saved["claims"] == json.loads(json.dumps(rep["claims"]))
    for name in ("paper-fig4", "paper-fig5", "paper-continuous"):
        assert (out / name / "exact.nc").exists()
        assert (out / "figures" / f"{name}-exact-errors.png").exists()
    assert all((out / "figures").joinpath(p.split("/")[-1]).exists() for p in rep["figures"])


def test_a1_figure_is_recomputed_not_copied(report):
    _, rep = report
    row = next(c for c in rep["claims"] if c["claim"].startswith("A1"))
    k = np.diag([335.0] * 5 + [0.0])
    lam_min = np.linalg.eigvalsh(8 * 0.5 * (PAPER_L + PAPER_L.T) + k - 5 * np.eye(6))[0]
    assert f"{lam_min:.4f}" in row["measured"]
    assert row["verdict"] == "does not hold"


def test_every_simulated_claim_has_a_number_or_a_stop(report):
    _, rep = report
    sims = [c for c in rep["claims"] if "inverse]" in c["claim"]]
    assert len(sims) >= 3
    for c in sims:
        assert c["verdict"] in ("holds", "does not hold")
        assert ("max error" in c["measured"]) or ("run stops" in c["measured"])
    for name, variants in rep["runs"].items():
        for variant, m in variants.items():
            if variant != "exact":
                assert variants["exact"]["status"] == "singular"
            assert m["timings"]["compile_s"] >= 0 and m["timings"]["run_s"] > 0


def test_damped_reruns_run_under_both_forms_of_the_sliding_variable(report):
    out, rep = report
    for name, variants in rep["runs"].items():
        assert set(variants) == {"exact", "damped", "damped-reference"}, name
        forms = {v: json.loads((out / name / f"{v}-metrics.json").read_text())
                 for v in ("damped", "damped-reference")}
        assert all(m["status"] == "ok" for m in forms.values())
        # two laws, two answers: they differ, though not by much
        a, b = (f["overall"]["max_error_after_t0"] for f in forms.values())
        assert a != b and abs(a - b) < 0.5 * max(a, b)


def test_the_exact_runs_stop_where_the_law_uses_a_singular_inverse(report):
    """The stops are in work time, after legal rest-time passages (listed), not in rest."""
    out, rep = report
    text = (out / "reproduce.md").read_text()
    assert "## Passages through singular configurations" in text
    for name, variants in rep["runs"].items():
        m = variants["exact"]
        assert m["status"] == "singular" and "work time" in m["status_message"], name
        if name != "paper-continuous":
            assert m["overall"]["passages"] == 6  # every arm, in the first rest
            assert all(not p["work"] for p in m["singular_passages"])

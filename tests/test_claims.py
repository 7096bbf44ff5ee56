"""Claim verdicts on synthetic results: the rules, not our numbers."""
from experiments.claims import SIMULTANEOUS_HOLD, evaluate


def _seed(tt):
    return {"tables": {a: {"transient_time": v} for a, v in zip(("pitch", "roll", "yaw"), tt)}}


def _results(arx_seeds, rbf_seeds):
    return {"testbed": {"GainScheduledARX": {"simultaneous": {"per_seed": [_seed(s) for s in arx_seeds]}},
                        "RBFARXLQR": {"simultaneous": {"per_seed": [_seed(s) for s in rbf_seeds]}}}}


def _verdict(res, key):
    return next(c for c in evaluate(res) if c["key"] == key)


def test_a_transition_that_never_settles_counts_against_its_controller():
    # ARX never settles on yaw in one seed: RBF-ARX is then faster, not "not supported"
    c = _verdict(_results([(3, 3, None), (3, 3, 3)], [(4, 4, 4), (4, 4, 4)]), "wu-faster")
    assert c["verdict"] == "supported"
    assert f"counted as {SIMULTANEOUS_HOLD:g} s" in c["detail"]
    c = _verdict(_results([(3, 3, 3)], [(4, 4, None)]), "wu-faster")
    assert c["verdict"] == "not supported"


def test_missing_results_are_not_evaluated():
    assert all(c["verdict"] == "not evaluated" for c in evaluate({"testbed": {}}))


def test_the_claims_table_names_the_real_number_of_seeds():
    from experiments.claims import section

    claims = evaluate({"testbed": {}})
    for n, header, words in ((3, "verdict (3 seeds)", "on the three plant seeds of"),
                             (1, "verdict (1 seed)", "on the one plant seed of"),
                             (12, "verdict (12 seeds)", "on the 12 plant seeds of")):
        s = section(claims, [], n)
        assert s.tables[0].header[1] == header and words in s.paragraphs[0]
        assert s.tables[0].header[2] == "our numbers" + header[len("verdict"):]

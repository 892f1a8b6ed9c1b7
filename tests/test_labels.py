"""crossmap.markers.labels: the one rule a capture's labels find the rig's sites by."""

from crossmap.markers.labels import LabelLookup, label_key


def test_one_label_rule_without_case_or_separators():
    lookup = LabelLookup(["ULip_C", "LLip_C", "Corner_L"])
    assert [lookup(x) for x in ("ULip_C", "Actor1:ULip_C", "ULIPC", "ulip-c", "Sub:llip.c", "corner l")] == \
        [0, 0, 0, 0, 1, 2]
    assert lookup("Nose") is None and label_key("Actor1:U_Lip-C") == "ulipc"
    twins = LabelLookup(["a_b", "AB"])  # two names spelled alike: only exact labels reach them
    assert twins("a_b") == 0 and twins("AB") == 1 and twins("ab") is None

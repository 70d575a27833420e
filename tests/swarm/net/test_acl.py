"""The router's access control as written: what each common name is granted (the live check of
the same rules, with real clients, is tests/swarm/net/test_security.py)."""

from swarm.net import protocol as P
from swarm.net.acl import access_control

RUN = "r"


def grants(acl: dict, cn: str) -> list[dict]:
    """The rules that apply to a certificate with common name ``cn``."""
    subjects = {s["id"] for s in acl["subjects"] if cn in s["cert_common_names"]}
    ids = {r for p in acl["policies"] if subjects & set(p["subjects"]) for r in p["rules"]}
    return [r for r in acl["rules"] if r["id"] in ids]


def keys_for(acl: dict, cn: str, message: str, flow: str = "ingress") -> set[str]:
    return {k for r in grants(acl, cn) if message in r["messages"] and flow in r["flows"] for k in r["key_exprs"]}


def test_default_deny_and_each_role_puts_only_on_its_own_keys():
    acl = access_control(RUN, 3)
    assert acl["enabled"] and acl["default_permission"] == "deny"
    assert all(r["permission"] == "allow" for r in acl["rules"])
    for k in range(3):
        assert keys_for(acl, f"robot{k}", "put") == {f"{P.root(RUN)}/robot/{k}/**"}
        assert keys_for(acl, f"robot{k}", "liveliness_token") == {P.key_alive(RUN, f"robot{k}")}
        own = f"{P.root(RUN)}/robot/{k}/**"
        # its held queryable, and its publishers' caches (which answer on the keys it puts on)
        assert keys_for(acl, f"robot{k}", "declare_queryable") == {P.key_held(RUN, k), f"{own}/@adv/**"}
        assert keys_for(acl, f"robot{k}", "reply") == {P.key_held(RUN, k), own}
    assert keys_for(acl, "world", "put") == {f"{P.root(RUN)}/world/**"}
    assert keys_for(acl, "world", "liveliness_token") == {P.key_alive(RUN, "world")}
    for cn in ("recorder", "rogue", "viewer"):  # they only subscribe
        assert keys_for(acl, cn, "put") == set()
        assert keys_for(acl, cn, "declare_subscriber") == {f"{P.root(RUN)}/**"}
    assert keys_for(acl, "rogue", "query") == keys_for(acl, "viewer", "query") == set()
    # the recorder asks the publishers' caches (and nothing else) for what it missed
    assert keys_for(acl, "recorder", "query") == {f"{P.root(RUN)}/**/@adv/**"}
    assert keys_for(acl, "recorder", "liveliness_token") == {P.key_alive(RUN, "recorder")}
    assert keys_for(acl, "rogue", "liveliness_token") == set()
    assert grants(acl, "robot3") == [] and grants(acl, "stranger") == []  # not in this run: nothing


def test_a_relay_passes_its_robots_and_trusts_only_its_upstream():
    acl = access_control("*", 2, upstream="supervisor")
    assert keys_for(acl, "router", "put") == {"binswarm/*/robot/*/**"}
    assert keys_for(acl, "router", "liveliness_token") == {P.key_alive("*", "robot$*")}
    assert keys_for(acl, "supervisor", "put") == {"binswarm/*/**", "binswarm/*/**/@adv/**"}
    assert keys_for(acl, "robot1", "put") == {"binswarm/*/robot/1/**"}
    assert "supervisor" not in {cn for s in access_control(RUN, 2)["subjects"] for cn in s["cert_common_names"]}

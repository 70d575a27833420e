"""The router's access control for a secured run: Zenoh's ACL, default deny, by certificate
common name (see :mod:`swarm.net.credentials` for who holds which name).

What each role may do (every key below ``binswarm/<run>/``; the supervisor is the router's own
session, which the ACL does not filter):

- every member (world, recorder, robots, a relay router, the viewer, a rogue): subscribe to the
  run's keys and liveliness, and receive what is put there;
- ``robotK``: put on ``robot/K/**`` only, declare only ``alive/robotK``, serve and answer queries
  on ``robot/K/held`` only, and ask the world (config, state, moves) and its peers (held);
- ``world``: put on ``world/**``, declare ``alive/world``, serve and answer queries on ``world/**``;
- ``recorder``: subscribe, declare ``alive/recorder`` (the supervisor waits for it), and fetch
  from the publishers' caches what it missed;
- ``router`` (a relay on another host): what any robot may do, for the robots behind it; its own
  ACL holds each of them to its own keys where it connects;
- ``viewer`` (`launch --foxglove`): subscribe, and declare ``alive/viewer`` (the supervisor waits
  for it);
- ``rogue``: nothing but subscribe;
- on a relay router, the main router it connects to (common name ``supervisor``): anything.

Anything else, and anyone without a certificate of the run's CA, is refused.

A publisher's cache (swarm.net.transport) is a queryable under its key, on ``KEY/@adv/...``.
Wildcards do not match a chunk that starts with ``@``, so these rules name them (:func:`adv`):
the owner of a key serves its cache there, only the recorder may ask (with one wildcard for all
of them), and a cache answers on the key its message was put on.
"""

from __future__ import annotations

from swarm.net import protocol as P

READ_IN = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]
READ_OUT = ["put", "delete", "liveliness_token", "declare_subscriber", "declare_liveliness_subscriber",
            "declare_queryable"]


def adv(keys: list[str]) -> list[str]:
    """The keys of the caches of the publishers on ``keys``."""
    return [f"{k}/@adv/**" for k in keys]


def _rule(rid: str, messages: list[str], flows: list[str], keys: list[str]) -> dict:
    return {"id": rid, "messages": messages, "flows": flows, "permission": "allow", "key_exprs": keys}


def _writer(rid: str, run: str, puts: list[str], token: str, serves: list[str]) -> list[dict]:
    """A role's own keys: put there, hold its liveliness token, serve queries (and answer them),
    and serve its publishers' caches (asked with one wildcard by the recorder; a cache answers
    on the key the message was put on)."""
    return [_rule(f"{rid}-put", ["put", "delete"], ["ingress"], puts),
            _rule(f"{rid}-alive", ["liveliness_token"], ["ingress"], [token]),
            _rule(f"{rid}-serve", ["declare_queryable"], ["ingress"], serves + adv(puts)),
            _rule(f"{rid}-reply", ["reply"], ["ingress"], serves + puts),
            _rule(f"{rid}-asked", ["query"], ["egress"], serves + adv([f"{P.root(run)}/**"]))]


def asked_of_robots(run: str) -> list[str]:
    """What a robot may ask: the world's config, state and moves, and any robot's held token."""
    return [P.key_config(run), P.key_state(run), P.key_moves_query(run), P.key_held(run, "*")]


ALL = ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token",
       "declare_liveliness_subscriber", "liveliness_query"]


def access_control(run: str, robots: int, upstream: str | None = None) -> dict:
    """The ``access_control`` section of the router's config for ``run`` with ``robots`` robots.
    A relay router passes ``upstream``, the common name of the router it connects to, which may
    do anything in the run (its own ACL held every process on its side), and may serve ``run``
    ``*`` (any run)."""
    every = f"{P.root(run)}/**"
    rules = [_rule("read-in", READ_IN, ["ingress"], [every]),
             _rule("read-out", READ_OUT, ["egress"], [every, *adv([every])]),
             _rule("ask", ["query"], ["ingress"], asked_of_robots(run)),
             _rule("answered", ["reply"], ["egress"], asked_of_robots(run)),
             *_writer("world", run, [f"{P.root(run)}/world/**"], P.key_alive(run, "world"), [f"{P.root(run)}/world/**"]),
             _rule("recorder-alive", ["liveliness_token"], ["ingress"], [P.key_alive(run, "recorder")]),
             _rule("viewer-alive", ["liveliness_token"], ["ingress"], [P.key_alive(run, "viewer")]),
             _rule("recorder-fetch", ["query"], ["ingress"], adv([every])),
             _rule("recorder-fetched", ["reply"], ["egress"], [every]),
             *_writer("relay", run, [f"{P.root(run)}/robot/*/**"], P.key_alive(run, "robot$*"), [P.key_held(run, "*")])]
    subjects = [{"id": "members", "cert_common_names": ["world", "recorder", "router", "rogue", "viewer",
                                                        *(P.role_of_robot(k) for k in range(robots))]},
                {"id": "world", "cert_common_names": ["world"]},
                {"id": "recorder", "cert_common_names": ["recorder"]},
                {"id": "viewer", "cert_common_names": ["viewer"]},
                {"id": "router", "cert_common_names": ["router"]},
                {"id": "robots", "cert_common_names": ["router", *(P.role_of_robot(k) for k in range(robots))]}]
    policies = [{"rules": ["read-in", "read-out"], "subjects": ["members"]},
                {"rules": ["ask", "answered"], "subjects": ["robots"]},
                {"rules": ["world-put", "world-alive", "world-serve", "world-reply", "world-asked"], "subjects": ["world"]},
                {"rules": ["recorder-alive", "recorder-fetch", "recorder-fetched"], "subjects": ["recorder"]},
                {"rules": ["viewer-alive"], "subjects": ["viewer"]},
                {"rules": ["relay-put", "relay-alive", "relay-serve", "relay-reply", "relay-asked"], "subjects": ["router"]}]
    for k in range(robots):
        role = P.role_of_robot(k)
        own = _writer(role, run, [f"{P.root(run)}/robot/{k}/**"], P.key_alive(run, role), [P.key_held(run, k)])
        rules += own
        subjects.append({"id": role, "cert_common_names": [role]})
        policies.append({"rules": [r["id"] for r in own], "subjects": [role]})
    if upstream is not None:
        rules.append(_rule("upstream", ALL, ["ingress", "egress"], [every, *adv([every])]))
        subjects.append({"id": "upstream", "cert_common_names": [upstream]})
        policies.append({"rules": ["upstream"], "subjects": ["upstream"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.net import protocol as P

RUN = "test-run"
LIM = P.Limits((10, 12), 4, 50)


def roundtrip(msg, sender, key):
    payload = P.Encoder(RUN, sender).encode(msg)
    return P.decode(payload, RUN, key, LIM)


def obs(robot=1, cell=(0, 5)):
    r0, r1, c0, c1 = max(cell[0] - 1, 0), min(cell[0] + 2, 10), max(cell[1] - 1, 0), min(cell[1] + 2, 12)
    n = (r1 - r0) * (c1 - c0)
    return P.ObservationMsg(robot, 3, cell, (r0, r1, c0, c1), [False] * n, [(r1 - 1, c1 - 1)])


def test_every_message_roundtrips():
    q = np.linspace(-0.5, 0.4, 120).reshape(10, 12)
    searched = np.random.default_rng(0).random((10, 12)) < 0.5
    token = P.TokenMsg(3, 2, [1, 2, 0], [(1, 4, 4)], [(4, 4), (4, 5), (-1, 5)],
                       P.pack_float_grid(q), P.pack_bool_grid(searched), {"frontier_goals": [[1, 2]]})
    cases = [
        (obs(), "robot1", P.key_obs(RUN, 1)),
        (token, "robot1", P.key_token(RUN, 2)),
        (P.MoveMsg(1, 3, (4, 4), [(4, 4), (5, 5)], {"decide": 0.2}), "robot1", P.key_move(RUN, 1)),
        (P.MoveMsg(1, 3, (4, 4), [], {}, around=[2, 0], kept=[2]), "robot1", P.key_move(RUN, 1)),
        (obs(robot=2, cell=(5, 5)), "world", P.key_obs_served(RUN, 2)),
        (P.StepMsg(3, [(0, 0), (1, 1), (2, 2), (3, 3)], [True] * 4, 0.5), "world", P.key_step(RUN)),
        (P.DoneMsg({"steps": 3}), "world", P.key_done(RUN)),
        (P.SenseRequest(1, 3), "robot1", None),
    ]
    for msg, sender, key in cases:
        env = roundtrip(msg, sender, key)
        assert env.msg == msg and env.sender == sender and env.run == RUN
    got = roundtrip(token, "robot1", P.key_token(RUN, 2)).msg
    assert np.array_equal(P.unpack_float_grid(got.vbin_q, (10, 12), -0.5, 0.4), q)  # bit-exact
    assert np.array_equal(P.unpack_bool_grid(got.vbin_searched, (10, 12)), searched)


def test_sequence_counts_per_sender():
    enc = P.Encoder(RUN, "robot0")
    seqs = [P.decode(enc.encode(obs(0)), RUN).seq for _ in range(3)]
    assert seqs == [0, 1, 2]


def env(**over):
    base = {"v": 1, "kind": "obs", "run": RUN, "sender": "robot1", "seq": 0, "t": 1, "body": obs().body()}
    base.update(over)
    return msgpack.packb(base, use_bin_type=True)


BAD = {
    "not msgpack": b"\xc1\xff\x00garbage",
    "not a map": msgpack.packb([1, 2, 3]),
    "wrong version": env(v=99),
    "foreign run": env(run="other-run"),
    "unknown kind": env(kind="hello"),
    "wrong types": env(body={**obs().body(), "step": "three"}),
    "bool as int": env(body={**obs().body(), "robot": True}),
    "robot out of range": env(body={**obs().body(), "robot": 9}),
    "cell out of map": env(body={**obs().body(), "cell": [50, 5]}),
    "window not the cell's": env(body={**obs().body(), "window": [0, 3, 0, 3]}),
    "too few obstacle flags": env(body={**obs().body(), "obstacles": [False]}),
    "negative seq": env(seq=-1),
    "body missing": env(body=None),
    "oversized": b"\x00" * (P.MAX_PAYLOAD + 1),
}


@pytest.mark.parametrize("case", BAD)
def test_garbage_is_refused(case):
    with pytest.raises(P.ProtocolError):
        P.decode(BAD[case], RUN, P.key_obs(RUN, 1), LIM)


def test_spoofed_sender_and_keys_are_refused():
    payload = P.Encoder(RUN, "robot2").encode(obs(robot=1))
    with pytest.raises(P.ProtocolError, match="may not publish"):
        P.decode(payload, RUN, P.key_obs(RUN, 1), LIM)  # robot2 on robot1's key
    payload = P.Encoder(RUN, "robot1").encode(obs(robot=2, cell=(5, 5)))
    with pytest.raises(P.ProtocolError, match="about robot 2"):
        P.decode(payload, RUN, P.key_obs(RUN, 1), LIM)  # robot1 speaking for robot2
    payload = P.Encoder(RUN, "robot1").encode(P.StepMsg(0, [(0, 0)] * 4, [True] * 4, 0.0))
    with pytest.raises(P.ProtocolError, match="owned by world"):
        P.decode(payload, RUN, P.key_step(RUN), LIM)
    with pytest.raises(P.ProtocolError, match="not part"):
        P.decode(payload, RUN, f"binswarm/{RUN}/elsewhere", LIM)


def test_a_move_names_only_robots_gone_around():
    for around, kept in (([9], []), ([2], [3]), ("2", [])):
        body = {**P.MoveMsg(1, 3, (4, 4), []).body(), "around": around, "kept": kept}
        with pytest.raises(P.ProtocolError):
            P.MoveMsg.parse(body, LIM)
    assert "around" not in P.MoveMsg(1, 3, (4, 4), []).body()  # absent in the usual case


def test_served_replies_belong_to_the_world():
    payload = P.Encoder(RUN, "robot1").encode(obs(robot=1))
    with pytest.raises(P.ProtocolError, match="owned by world"):
        P.decode(payload, RUN, P.key_obs_served(RUN, 1), LIM)
    assert P.owner_of_key(RUN, P.key_state_served(RUN)) == "world"


def test_vbin_out_of_range_is_refused():
    bad = np.full((10, 12), 7.0)
    with pytest.raises(P.ProtocolError):
        P.unpack_float_grid(P.pack_float_grid(bad), (10, 12), -0.5, 0.4)
    with pytest.raises(P.ProtocolError):
        P.unpack_float_grid(b"\x00" * 7, (10, 12), -0.5, 0.4)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_never_crash(data):
    try:
        P.decode(data, RUN, P.key_obs(RUN, 1), LIM)
    except P.ProtocolError:
        pass


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.sampled_from(["robot", "step", "cell", "window", "obstacles", "targets"]),
                       st.one_of(st.integers(-5, 60), st.text(max_size=3), st.lists(st.integers(-2, 12), max_size=9),
                                 st.none(), st.booleans())))
def test_fuzzed_bodies_are_refused_or_valid(body):
    payload = msgpack.packb({"v": 1, "kind": "obs", "run": RUN, "sender": "robot1", "seq": 0, "t": 0, "body": body})
    try:
        msg = P.decode(payload, RUN, P.key_obs(RUN, 1), LIM).msg
    except P.ProtocolError:
        return
    assert 0 <= msg.cell[0] < 10 and 0 <= msg.cell[1] < 12

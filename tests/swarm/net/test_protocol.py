import msgpack
import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.net import protocol as P

RUN = "test-run"
LIM = P.Limits((10, 12), 4, 50)
SECRET = bytes(range(16))


def roundtrip(msg, sender, key, secret=None):
    payload = P.Encoder(RUN, sender, secret).encode(msg)
    return P.decode(payload, RUN, key, LIM, secret=secret)


def plain(msg) -> dict:
    """A message's body as the plain map on the wire."""
    return msgpack.unpackb(msgspec.msgpack.encode(msg))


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
        (token, "robot1", P.key_token(RUN, 1, 2)),
        (P.MoveMsg(1, 3, (4, 4), [(4, 4), (5, 5)], {"decide": 0.2}), "robot1", P.key_move(RUN, 1)),
        (P.MoveMsg(1, 3, (4, 4), [], {}, around=[2, 0], kept=[2]), "robot1", P.key_move(RUN, 1)),
        (obs(robot=2, cell=(5, 5)), "world", P.key_obs_served(RUN, 2)),
        (P.StepMsg(3, [(0, 0), (1, 1), (2, 2), (3, 3)], [True] * 4, 0.5), "world", P.key_step(RUN)),
        (P.DoneMsg({"steps": 3}), "world", P.key_done(RUN)),
        (P.SenseRequest(1, 3), "robot1", None),
        (P.SensedMsg(3, [obs(), obs(robot=2, cell=(5, 5))]), "world", P.key_sensed(RUN)),
        (P.MovesMsg(3, [P.MoveMsg(1, 3, (4, 4), [], {"rx_bytes": 12.0, "rx_msgs": 3.0})]), "world",
         P.key_moves_query(RUN)),
        (P.MoveMsg(1, 3, (4, 4), []), "world", P.key_move_served(RUN, 1)),
        (P.HeldMsg(2, 3, 1, 12.5, token), "robot2", P.key_held(RUN, 2)),
        (P.HeldMsg(1, 3, 2, 0.5, token), "robot1", P.key_held_served(RUN, 1)),
        (P.HeldMsg(0, 3, 0), "robot0", P.key_held(RUN, 0)),
    ]
    for msg, sender, key in cases:
        for secret in (None, SECRET):
            env = roundtrip(msg, sender, key, secret)
            assert env.msg == msg and env.sender == sender and env.run == RUN
    got = roundtrip(token, "robot1", P.key_token(RUN, 1, 2)).msg
    assert np.array_equal(P.unpack_float_grid(got.vbin_q, (10, 12), -0.5, 0.4), q)  # bit-exact
    assert np.array_equal(P.unpack_bool_grid(got.vbin_searched, (10, 12)), searched)


def test_sequence_counts_per_sender():
    enc = P.Encoder(RUN, "robot0")
    seqs = [P.decode(enc.encode(obs(0)), RUN).seq for _ in range(3)]
    assert seqs == [0, 1, 2]


# Written by the dict-and-packb encoder msgspec replaced (t = 1.7e18 ns, signed with SECRET): the
# bytes a recording holds. The move went around robot 2 and kept clear of no one: that encoder wrote
# "kept": [], msgspec leaves the empty list off; both decode to the same message.
OLD_MOVE = bytes.fromhex(
    "88a17601a46b696e64a46d6f7665a372756ea8746573742d72756ea673656e646572a6726f626f7431a373657100a174cf17979c"
    "fe362a0000a4626f647987a5726f626f7401a47374657003a463656c6c920404a4706174689292040492ff05a674696d696e6781"
    "a6646563696465cb3fd0000000000000a661726f756e649102a46b65707490a36d6163c41057d626df5e0bab076cbded958e5d2358")
OLD_STEP = bytes.fromhex(
    "88a17601a46b696e64a473746570a372756ea8746573742d72756ea673656e646572a5776f726c64a373657100a174cf17979cfe"
    "362a0000a4626f647986a47374657003a9706f736974696f6e7394920000920101920202920303a5616c69766594c3c3c2c3a863"
    "6f766572616765cb3fe0000000000000a566696e616cc2a772656675736564919202a86f63637570696564a36d6163c4108548ac"
    "8bfe84031209edf621d74a5cde")


def test_old_recordings_still_decode_and_verify(monkeypatch):
    move = P.decode(OLD_MOVE, RUN, P.key_move(RUN, 1), LIM, secret=SECRET).msg
    assert move == P.MoveMsg(1, 3, (4, 4), [(4, 4), (-1, 5)], {"decide": 0.25}, around=[2], kept=[])
    step = P.StepMsg(3, [(0, 0), (1, 1), (2, 2), (3, 3)], [True, True, False, True], 0.5, refused=[(2, "occupied")])
    assert P.decode(OLD_STEP, RUN, P.key_step(RUN), LIM, secret=SECRET).msg == step
    monkeypatch.setattr(P.time, "time_ns", lambda: 1_700_000_000_000_000_000)
    assert P.Encoder(RUN, "world", SECRET).encode(step) == OLD_STEP  # the same bytes, the same MAC
    raw = P.unpack_envelope(OLD_STEP)
    P.check_mac(raw, SECRET)  # what analyse does with the raw envelope


def test_a_mac_is_checked_wherever_it_sits():
    payload = P.Encoder(RUN, "world", SECRET).encode(P.DoneMsg({"steps": 3}))
    env = P.unpack_envelope(payload)
    moved = msgpack.packb({"mac": env.pop("mac"), **env}, use_bin_type=True)  # first, not last
    assert P.decode(moved, RUN, P.key_done(RUN), secret=SECRET).msg == P.DoneMsg({"steps": 3})
    forged = msgpack.packb({**env, "body": {**env["body"], "ok": False}, "mac": P.unpack_envelope(payload)["mac"]},
                           use_bin_type=True)
    flipped = payload[:-1] + bytes([payload[-1] ^ 1])
    for bad, secret, why in ((forged, SECRET, "bad signature"), (flipped, SECRET, "bad signature"),
                             (msgpack.packb(env, use_bin_type=True), SECRET, "unsigned"),
                             (payload, b"another key", "bad signature")):
        with pytest.raises(P.ProtocolError, match=why):
            P.decode(bad, RUN, P.key_done(RUN), secret=secret)


def env(**over):
    base = {"v": 1, "kind": "obs", "run": RUN, "sender": "robot1", "seq": 0, "t": 1, "body": plain(obs())}
    base.update(over)
    return msgpack.packb(base, use_bin_type=True)


BAD = {
    "not msgpack": b"\xc1\xff\x00garbage",
    "not a map": msgpack.packb([1, 2, 3]),
    "wrong version": env(v=99),
    "foreign run": env(run="other-run"),
    "unknown kind": env(kind="hello"),
    "wrong types": env(body={**plain(obs()), "step": "three"}),
    "bool as int": env(body={**plain(obs()), "robot": True}),
    "robot out of range": env(body={**plain(obs()), "robot": 9}),
    "cell out of map": env(body={**plain(obs()), "cell": [50, 5]}),
    "window not the cell's": env(body={**plain(obs()), "window": [0, 3, 0, 3]}),
    "too few obstacle flags": env(body={**plain(obs()), "obstacles": [False]}),
    "negative seq": env(seq=-1),
    "body missing": env(body=None),
    "oversized": b"\x00" * (P.MAX_PAYLOAD + 1),
    "trailing bytes": env() + b"\x00",
    "deep nesting": env(body={**plain(obs()), "x": 1})[:-1] + b"\x91" * 100_000 + b"\xc0",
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


def move_with(**body):
    return env(kind="move", body={**plain(P.MoveMsg(1, 3, (4, 4), [])), **body})


def test_a_move_names_only_robots_gone_around():
    for around, kept in (([9], []), ([2], [3]), ("2", [])):
        with pytest.raises(P.ProtocolError):
            P.decode(move_with(around=around, kept=kept), RUN, P.key_move(RUN, 1), LIM)
    assert "around" not in plain(P.MoveMsg(1, 3, (4, 4), []))  # absent in the usual case
    with pytest.raises(P.ProtocolError, match="timing"):
        P.decode(move_with(timing={"lunch": 1.0}), RUN, P.key_move(RUN, 1), LIM)


def test_chain_replies_are_checked():
    token = P.TokenMsg(3, 2, [1, 2, 0], [], [])
    for bad in (P.HeldMsg(1, 3, 1, 0.0, token),  # robot 1 holding a token addressed to robot 2
                P.HeldMsg(2, 3, 0, 0.0, token),  # a token at stage 0
                P.HeldMsg(2, 4, 1, 0.0, token)):  # another step's token
        with pytest.raises(P.ProtocolError, match="token"):
            roundtrip(bad, f"robot{bad.robot}", P.key_held(RUN, bad.robot))
    with pytest.raises(P.ProtocolError, match="sent a message about robot"):
        roundtrip(P.HeldMsg(2, 3, 0), "robot1", P.key_held(RUN, 1))
    with pytest.raises(P.ProtocolError, match="repeated"):
        roundtrip(P.SensedMsg(3, [obs(), obs()]), "world", P.key_sensed(RUN))
    with pytest.raises(P.ProtocolError, match="not of this step"):
        roundtrip(P.SensedMsg(4, [obs()]), "world", P.key_sensed(RUN))
    assert P.owner_of_key(RUN, P.key_held_served(RUN, 3)) == "robot3"


def test_tokens_go_on_their_senders_keys():
    """The router's ACL can pin a key its sender owns: a token robot 1 hands robot 2 is on robot 1's keys."""
    token = P.TokenMsg(3, 2, [1, 2, 0], [], [])
    assert P.owner_of_key(RUN, P.key_token(RUN, 1, 2)) == "robot1"
    assert P.decode(P.Encoder(RUN, "robot1").encode(token), RUN, P.key_token(RUN, 1, 2), LIM).msg == token
    with pytest.raises(P.ProtocolError, match="owned by robot1"):
        P.decode(P.Encoder(RUN, "robot3").encode(token), RUN, P.key_token(RUN, 1, 2), LIM)
    assert P.owner_of_key(RUN, P.key_token_legacy(RUN, 2)) == "*robot"  # recordings made before still read


def test_a_message_is_taken_once_and_in_order_per_key():
    fresh, enc = P.Freshness(), P.Encoder(RUN, "robot1", incarnation=5)
    first, second = (P.decode(enc.encode(P.SenseRequest(1, k)), RUN, None) for k in (1, 2))
    fresh.check("k", first)
    fresh.check("k", second)
    for again in (first, second):  # played back, or twice
        with pytest.raises(P.ProtocolError, match="not newer"):
            fresh.check("k", again)
    fresh.check("another key", first)
    restarted = P.decode(P.Encoder(RUN, "robot1", incarnation=6).encode(P.SenseRequest(1, 3)), RUN, None)
    assert restarted.seq == 0
    fresh.check("k", restarted)  # a restarted sender counts from 0 again, in a newer incarnation
    with pytest.raises(P.ProtocolError):
        fresh.check("k", second)  # and its old incarnation is over


def test_a_nonce_tells_runs_with_one_id_apart():
    payload = P.Encoder(RUN, "world", nonce=b"run-one!").encode(P.DoneMsg({"steps": 3}))
    assert P.decode(payload, RUN, P.key_done(RUN), nonce=b"run-one!").msg == P.DoneMsg({"steps": 3})
    for other in (b"run-two!", b""):
        with pytest.raises(P.ProtocolError, match="another run"):
            P.decode(payload, RUN, P.key_done(RUN), nonce=other)
    unstamped = P.Encoder(RUN, "world").encode(P.DoneMsg({"steps": 3}))
    with pytest.raises(P.ProtocolError, match="another run"):
        P.decode(unstamped, RUN, P.key_done(RUN), nonce=b"run-one!")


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


# ------------------------------------------------------------------------------ properties

H, W, N, K = 10, 12, 4, 50
robots = st.integers(0, N - 1)
steps = st.integers(0, K)
cells = st.tuples(st.integers(0, H - 1), st.integers(0, W - 1))
near_cells = st.tuples(st.integers(-8, H + 7), st.integers(-8, W + 7))  # planned paths may leave the map
finite = st.floats(allow_nan=False, allow_infinity=False)
text = st.text(max_size=8)
ints = st.integers(-2**63, 2**64 - 1)  # what msgpack can carry


def jsonish(depth: int = 3):
    leaf = st.one_of(st.none(), st.booleans(), ints, finite, text)
    if depth == 0:
        return leaf
    inner = jsonish(depth - 1)
    return st.one_of(leaf, st.lists(inner, max_size=3), st.dictionaries(text, inner, max_size=3))


docs = st.dictionaries(text, jsonish(), max_size=4)


@st.composite
def observations(draw, robot=robots):
    r, c = draw(cells)
    r0, r1, c0, c1 = max(r - 1, 0), min(r + 2, H), max(c - 1, 0), min(c + 2, W)
    flags = draw(st.lists(st.booleans(), min_size=(r1 - r0) * (c1 - c0), max_size=(r1 - r0) * (c1 - c0)))
    flags[(r - r0) * (c1 - c0) + (c - c0)] = False
    targets = draw(st.lists(st.tuples(st.integers(r0, r1 - 1), st.integers(c0, c1 - 1)), max_size=9))
    return P.ObservationMsg(draw(robot), draw(steps), (r, c), (r0, r1, c0, c1), flags, targets)


@st.composite
def tokens(draw):
    vbin = draw(st.booleans())
    q = draw(st.lists(st.floats(-0.5, 0.4), min_size=H * W, max_size=H * W))
    seen = draw(st.lists(st.booleans(), min_size=H * W, max_size=H * W))
    decided = draw(st.lists(st.tuples(robots, st.integers(0, H - 1), st.integers(0, W - 1)), max_size=N))
    return P.TokenMsg(draw(steps), draw(robots), list(draw(st.permutations(range(N)))), decided,
                      draw(st.lists(near_cells, max_size=20)), P.pack_float_grid(np.array(q)) if vbin else None,
                      P.pack_bool_grid(np.array(seen)) if vbin else None, draw(docs))


@st.composite
def moves(draw, robot=robots):
    around = draw(st.lists(robots, max_size=N, unique=True))
    kept = draw(st.lists(st.sampled_from(around), unique=True)) if around else []
    timing = draw(st.dictionaries(st.sampled_from(P.MoveMsg.TIMING_KEYS), finite))
    path = draw(st.lists(near_cells, max_size=64))
    return P.MoveMsg(draw(robot), draw(steps), draw(cells), path, timing, around, kept)


def exactly(n, of):
    return st.lists(of, min_size=n, max_size=n)


BITS, FLOATS = (H * W + 7) // 8, H * W * 8  # sizes of a packed bool grid and a float grid of the map
bits, floats64 = st.binary(min_size=BITS, max_size=BITS), st.binary(min_size=FLOATS, max_size=FLOATS)


KINDS = {  # name -> (strategy of valid messages, sender, key)
    "config": (st.builds(P.RunConfig, text, st.just(H), st.just(W), st.just(N), steps, st.integers(0, 2**32), text,
                         exactly(N, cells), docs, finite), "world", P.key_config(RUN)),
    "sense?": (st.builds(P.SenseRequest, robots, steps), "robot1", None),
    "obs": (observations(st.just(1)), "robot1", P.key_obs(RUN, 1)),
    "served obs": (observations(), "world", P.key_obs_served(RUN, 2)),
    "token": (tokens(), "robot3", P.key_token(RUN, 3, 0)),
    "move": (moves(st.just(1)), "robot1", P.key_move(RUN, 1)),
    "step": (st.builds(P.StepMsg, steps, exactly(N, cells), exactly(N, st.booleans()), finite, st.booleans(),
                       st.lists(st.tuples(robots, text), max_size=3)), "world", P.key_step(RUN)),
    "state": (st.builds(P.StateMsg, steps, bits, bits, floats64, exactly(N, st.integers(-1, 7))), "world",
              P.key_state_served(RUN)),
    "done": (st.builds(P.DoneMsg, docs, st.booleans(), text, st.lists(st.dictionaries(text, finite), max_size=3)),
             "world", P.key_done(RUN)),
}


@pytest.mark.parametrize("name", sorted(KINDS))
@settings(max_examples=30, deadline=None)
@given(data=st.data(), secret=st.sampled_from([None, SECRET]))
def test_every_kind_roundtrips(name, data, secret):
    strategy, sender, key = KINDS[name]
    msg = data.draw(strategy)
    env = roundtrip(msg, sender, key, secret)
    assert env.msg == msg and env.kind == msg.KIND and env.sender == sender


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300), st.sampled_from([None, SECRET]))
def test_random_bytes_never_crash(data, secret):
    try:
        P.decode(data, RUN, P.key_obs(RUN, 1), LIM, secret=secret)
    except P.ProtocolError:
        pass


@settings(max_examples=300, deadline=None)
@given(st.data(), st.sampled_from([None, SECRET]))
def test_damaged_payloads_never_crash(data, secret):
    strategy, sender, key = KINDS[data.draw(st.sampled_from(sorted(KINDS)))]
    payload = bytearray(P.Encoder(RUN, sender, secret).encode(data.draw(strategy)))
    for i in data.draw(st.lists(st.integers(0, len(payload) - 1), max_size=4)):
        payload[i] = data.draw(st.integers(0, 255))
    try:
        P.decode(bytes(payload[:data.draw(st.integers(1, len(payload)))]), RUN, key, LIM, secret=secret)
    except P.ProtocolError:
        pass


scalars = st.one_of(st.none(), st.booleans(), ints, st.floats(), st.text(max_size=4), st.binary(max_size=16))


def containers(inner):
    return st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=4), inner, max_size=4),
                     st.dictionaries(ints, inner, max_size=2))


anything = st.recursive(scalars, containers, max_leaves=12)


@st.composite
def fuzzed_bodies(draw):
    """(name in KINDS, its wire kind, a valid body with some fields replaced by anything or dropped)."""
    name = draw(st.sampled_from(sorted(KINDS)))
    msg = draw(KINDS[name][0])
    body = plain(msg)
    for field in draw(st.lists(st.sampled_from(sorted(body)), max_size=3, unique=True)):
        if draw(st.booleans()):
            body[field] = draw(anything)
        else:
            del body[field]
    return name, msg.KIND, body


@settings(max_examples=400, deadline=None)
@given(fuzzed_bodies(), st.sampled_from([LIM, P.Limits()]),
       st.dictionaries(st.sampled_from(["v", "kind", "run", "sender", "seq", "t"]), anything, max_size=1))
def test_fuzzed_messages_are_refused_or_sound(case, limits, header):
    name, kind, body = case
    _, sender, key = KINDS[name]
    wire = {"v": 1, "kind": kind, "run": RUN, "sender": sender, "seq": 0, "t": 0, "body": body, **header}
    try:
        msg = P.decode(msgpack.packb(wire, use_bin_type=True), RUN, key, limits).msg
    except P.ProtocolError:
        return
    assert msgspec.convert(plain(msg), type(msg)) == msg  # well typed: survives a strict conversion


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.sampled_from(["robot", "step", "cell", "window", "obstacles", "targets"]),
                       st.one_of(st.integers(-5, 60), st.text(max_size=3), st.lists(st.integers(-2, 12), max_size=9),
                                 st.none(), st.booleans())), st.sampled_from([LIM, P.Limits()]))
def test_fuzzed_observations_are_refused_or_valid(body, limits):
    payload = msgpack.packb({"v": 1, "kind": "obs", "run": RUN, "sender": "robot1", "seq": 0, "t": 0, "body": body})
    try:
        msg = P.decode(payload, RUN, P.key_obs(RUN, 1), limits).msg
    except P.ProtocolError:
        return
    assert limits.shape is None or (0 <= msg.cell[0] < 10 and 0 <= msg.cell[1] < 12)
    r0, r1, c0, c1 = msg.window
    assert not msg.obstacles[(msg.cell[0] - r0) * (c1 - c0) + (msg.cell[1] - c0)]  # row-major over the window

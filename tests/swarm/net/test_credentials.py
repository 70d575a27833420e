"""The run's CA and certificates: what they admit, where they are written, how a wrong one is told."""

import json
import os
import stat
import time

import pytest
import zenoh

from swarm.net import protocol as P
from swarm.net.acl import access_control
from swarm.net.credentials import Authority, CredentialError, Credentials, common_name, load_cert, verifier
from swarm.net.transport import ConnectError, free_port, open_session


@pytest.fixture
def ca_dir(tmp_path):
    d = tmp_path / "ca"
    ca = Authority.new()
    ca.save(d)
    for role in ("robot1", "robot3", "world"):
        ca.issue(role).write(d)
    ca.issue("supervisor", ("127.0.0.1",)).write(d)
    return d


def mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_keys_are_private_and_certificates_name_their_role(ca_dir):
    assert mode(ca_dir) == 0o700
    assert mode(ca_dir / "ca.key") == mode(ca_dir / "robot1.key") == 0o600
    cert = load_cert((ca_dir / "robot1.pem").read_bytes())
    assert common_name(cert) == "robot1"
    Authority.load(ca_dir).check(cert, "robot1")
    creds = Credentials.of(ca_dir, "robot1")
    assert set(creds.certificates()) == {"ca", "robot1", "robot3", "world", "supervisor"}
    assert all("PRIVATE" not in pem for pem in creds.certificates().values())
    tls = creds.tls(listening=False)
    assert tls["enable_mtls"] and "connect_private_key" in tls and "listen_private_key" not in tls
    assert "PRIVATE" not in json.dumps(tls)  # paths, never the key itself


def test_wrong_credentials_are_one_line(ca_dir, tmp_path):
    other = tmp_path / "other"
    Authority.new().save(other)
    Authority.new().issue("robot1").write(other)  # a certificate of yet another CA
    (other / "robot3.pem").write_bytes((ca_dir / "robot3.pem").read_bytes())
    (other / "robot3.key").write_bytes((ca_dir / "robot1.key").read_bytes())  # not its key
    cases = [(tmp_path / "nowhere", "robot1", "does not exist"), (ca_dir, "robot2", "no certificate for robot2"),
             (other, "robot1", "not issued by this run's CA"), (ca_dir, "robot 1", "role"),
             (other, "robot3", "not issued by this run's CA")]
    for d, role, why in cases:
        with pytest.raises(CredentialError) as e:
            Credentials.of(d, role)
        assert why in str(e.value) and "\n" not in str(e.value)
    (ca_dir / "robot9.pem").write_bytes((ca_dir / "robot1.pem").read_bytes())
    (ca_dir / "robot9.key").write_bytes((ca_dir / "robot1.key").read_bytes())
    with pytest.raises(CredentialError, match="for 'robot1', not 'robot9'"):
        Credentials.of(ca_dir, "robot9")
    with pytest.raises(CredentialError, match="no key here"):
        Authority.load(ca_dir, need_key=False).issue("robot4")


def test_a_signature_is_its_senders(ca_dir):
    creds = Credentials.of(ca_dir, "robot1")
    enc = P.Encoder("r", "robot1", signer=creds.signer(), nonce=b"12345678", incarnation=7)
    payload = enc.encode(P.SenseRequest(1, 2))
    assert P.verify_signature(payload, verifier(load_cert((ca_dir / "robot1.pem").read_bytes())))
    assert not P.verify_signature(payload, verifier(load_cert((ca_dir / "robot3.pem").read_bytes())))
    tampered = payload.replace(P.Encoder("r", "robot1").encode(P.SenseRequest(1, 2))[-3:], b"\x01\x02\x03")
    assert not P.verify_signature(tampered, verifier(load_cert((ca_dir / "robot1.pem").read_bytes())))
    env = P.decode(payload, "r", None, nonce=b"12345678")  # a signed envelope is still a valid one
    assert (env.sender, env.incarnation, env.msg) == ("robot1", 7, P.SenseRequest(1, 2))
    with pytest.raises(P.ProtocolError, match="another run"):
        P.decode(payload, "r", None, nonce=b"87654321")


@pytest.fixture
def router(ca_dir):
    port = free_port()
    ep = f"tls/127.0.0.1:{port}"
    session = open_session("router", listen=[ep], creds=Credentials.of(ca_dir, "supervisor"),
                           acl=access_control("r", 4))
    yield ep
    session.close()


def test_only_holders_of_a_run_certificate_join(router, ca_dir, tmp_path):
    ok = open_session("client", connect=[router], creds=Credentials.of(ca_dir, "robot1"), connect_timeout_ms=3000)
    ok.close()
    other = tmp_path / "other"
    ca2 = Authority.new()
    ca2.save(other)
    ca2.issue("robot1").write(other)
    with pytest.raises(ConnectError) as e:  # credentials of another CA altogether
        open_session("client", connect=[router], creds=Credentials.of(other, "robot1"), connect_timeout_ms=1500)
    assert "the router's certificate is not from the CA" in str(e.value) and "\n" not in str(e.value)
    (other / "ca.pem").write_bytes((ca_dir / "ca.pem").read_bytes())  # the run's CA, a certificate of another
    with pytest.raises(ConnectError) as e:
        open_session("client", connect=[router], creds=Credentials.of(other, "robot1", check=False),
                     connect_timeout_ms=1500)
    assert "the certificate of 'robot1' was not issued by this run's CA" in str(e.value)
    plain = router.replace("tls/", "tcp/")
    with pytest.raises(ConnectError):  # no TLS at all
        open_session("client", connect=[plain], connect_timeout_ms=1500)
    conf = {"mode": "client", "connect": {"endpoints": [router], "timeout_ms": 1500},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
            "transport": {"link": {"tls": {"root_ca_certificate": str(ca_dir / "ca.pem")}}}}
    with pytest.raises(zenoh.ZError):  # TLS, but no client certificate
        zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))


def test_no_router_is_told_apart(ca_dir):
    ep = f"tls/127.0.0.1:{free_port()}"
    with pytest.raises(ConnectError, match="no router answers there"):
        open_session("client", connect=[ep], creds=Credentials.of(ca_dir, "robot1"), connect_timeout_ms=500)


def test_the_acl_holds_each_role_to_its_own_keys(router, ca_dir):
    """Through the run's router: what robot 3's certificate may not put or declare reaches nobody;
    what it may, reaches an observer at once."""
    Authority.load(ca_dir).issue("rogue").write(ca_dir)
    run = "r"
    observer = open_session("client", connect=[router], creds=Credentials.of(ca_dir, "rogue"))
    insider = open_session("client", connect=[router], creds=Credentials.of(ca_dir, "robot3"))
    seen: list[str] = []
    alive: list[str] = []
    observer.declare_subscriber(P.key_all(run), lambda s: seen.append(str(s.key_expr)))
    observer.liveliness().declare_subscriber(P.key_alive_all(run), lambda s: alive.append(str(s.key_expr)),
                                             history=True)
    time.sleep(0.5)
    denied = [P.key_move(run, 1), P.key_token(run, 1, 2), P.key_step(run), P.key_done(run), P.key_config(run)]
    for key in denied:
        insider.put(key, b"forged")
    tokens = [insider.liveliness().declare_token(P.key_alive(run, role)) for role in ("robot1", "world")]
    insider.put(P.key_move(run, 3), b"its own")
    own = insider.liveliness().declare_token(P.key_alive(run, "robot3"))
    deadline = time.monotonic() + 3
    while (P.key_move(run, 3) not in seen or P.key_alive(run, "robot3") not in alive) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    assert seen == [P.key_move(run, 3)] and alive == [P.key_alive(run, "robot3")]
    for t in (*tokens, own):
        t.undeclare()
    insider.close()
    observer.close()


def test_only_the_recorder_fetches_from_the_publishers_caches(router, ca_dir):
    """A recorder that joins late gets what robot 3 published before (its publisher's cache);
    any other member asking the caches the same way is refused by the router."""
    from swarm.net.recorder import RecorderProcess
    from swarm.net.transport import declare_publisher

    authority = Authority.load(ca_dir)
    for role in ("recorder", "rogue"):
        authority.issue(role).write(ca_dir)
    run = "r"
    robot = open_session("client", connect=[router], creds=Credentials.of(ca_dir, "robot3"))
    pub = declare_publisher(robot, P.key_move(run, 3), 100)
    encoder = P.Encoder(run, "robot3")
    sent = [encoder.encode(P.EndMsg("stopped")) for _ in range(11)]  # any envelope: it carries its send time
    for payload in sent[:10]:
        pub.put(payload)
    sessions = {role: open_session("client", connect=[router], creds=Credentials.of(ca_dir, role))
                for role in ("recorder", "rogue", "robot1")}
    listeners = {role: RecorderProcess(s, run) for role, s in sessions.items()}
    for rec in listeners.values():
        rec.listen()
    deadline = time.monotonic() + 3
    while listeners["recorder"].inbox.qsize() < 10 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)

    def moves(rec: RecorderProcess) -> list[bytes]:
        out = []
        while not rec.inbox.empty():
            s = rec.inbox.get_nowait()
            if s.key == P.key_move(run, 3):
                out.append(s.data)
        return out
    assert moves(listeners["recorder"]) == sent[:10]
    assert listeners["recorder"].recovered == 10  # logged at their publish time, not at their late arrival
    assert moves(listeners["rogue"]) == [] and moves(listeners["robot1"]) == []
    pub.put(sent[10])  # what is put from now on reaches every member that subscribes
    time.sleep(0.3)
    assert all(moves(rec) == [sent[10]] for rec in listeners.values())
    for s in (*sessions.values(), robot):
        s.close()

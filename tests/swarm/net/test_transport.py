"""The session settings every process of a swarm shares: the lease, from the swarm's size."""

import pytest

from swarm.net import transport as T


def test_the_lease_is_a_second_and_grows_with_a_large_swarm():
    assert T.lease_for(4) == T.lease_for(40) == 1000
    assert T.lease_for(128) == 3200 and T.lease_for(64) == 1600


def test_the_lease_comes_from_the_environment_checked(monkeypatch):
    monkeypatch.delenv(T.LEASE_ENV, raising=False)
    assert T.lease_ms() == T.LEASE_MS
    monkeypatch.setenv(T.LEASE_ENV, "3200")
    assert T.lease_ms() == 3200
    assert T.session_config("client", connect=["tcp/127.0.0.1:1"]).get_json("transport/link/tx/lease") == "3200"
    assert T.session_config("router", lease=1600).get_json("transport/link/tx/lease") == "1600"  # the supervisor's
    for bad in ("abc", "50", "99999", "-1"):
        monkeypatch.setenv(T.LEASE_ENV, bad)
        with pytest.raises(ValueError, match=T.LEASE_ENV):
            T.lease_ms()

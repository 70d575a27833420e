import base64

import pytest
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.net.credentials import Authority, CredentialError, Credentials
from swarm.net.signing import EnvelopeSigner, KeyFormatError, digest, seed_of_pem


def pem_of(key, password: bytes | None = None) -> bytes:
    crypt = serialization.BestAvailableEncryption(password) if password else serialization.NoEncryption()
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, crypt)


@settings(max_examples=40, deadline=None)
@given(st.binary(min_size=0, max_size=20_000))
def test_libsodium_signs_as_cryptography_does(data):
    """The robots sign with libsodium what the tools verify with cryptography: the same Ed25519
    signature over the same digest, from the key file `swarm credentials` writes."""
    key = Ed25519PrivateKey.generate()
    signature = EnvelopeSigner.from_pem(pem_of(key)).sign(data)
    assert signature == key.sign(digest(data))
    key.public_key().verify(signature, digest(data))  # raises if not


@pytest.mark.parametrize("pem,why", [
    (b"not a key", "not a PEM private key"),
    (b"-----BEGIN PRIVATE KEY-----\n!!!!\n-----END PRIVATE KEY-----\n", "not base64"),
    (pem_of(ec.generate_private_key(ec.SECP256R1())), "not an Ed25519 key"),
    (pem_of(Ed25519PrivateKey.generate(), b"secret"), "not a PEM private key"),  # ENCRYPTED PRIVATE KEY
    (b"-----BEGIN PRIVATE KEY-----\n" + base64.b64encode(b"\x30" * 48) + b"\n-----END PRIVATE KEY-----\n",
     "not an Ed25519 key"),
])
def test_a_key_that_is_not_an_ed25519_pkcs8_one_is_refused(pem, why):
    with pytest.raises(KeyFormatError, match=why):
        seed_of_pem(pem)


def test_a_bad_key_file_is_one_line_for_the_user(tmp_path):
    ca = Authority.new()
    ca.save(tmp_path)
    ca.issue("robot1").write(tmp_path)
    creds = Credentials.of(tmp_path, "robot1")
    assert len(creds.signer().sign(b"x")) == 64
    (tmp_path / "robot1.key").write_bytes(pem_of(ec.generate_private_key(ec.SECP256R1())))
    with pytest.raises(CredentialError, match=r"robot1.key: not an Ed25519 key$"):
        Credentials(tmp_path, "robot1").signer()

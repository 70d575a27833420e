"""What signs a live process's envelopes: Ed25519 over the SHA-256 of their bytes, with the key of
the process's certificate (swarm.net.credentials makes and checks the certificates).

Every message is signed as it is sent, so signing sits on every hop of the decision chain and in
every process of the swarm. libsodium (through PyNaCl) signs faster than cryptography's OpenSSL
binding, and a process that signs with it never loads cryptography, a large library (README,
"Speed", has the figures). Ed25519 signatures are deterministic: both libraries give the same
bytes, so recordings verify as before.
"""

from __future__ import annotations

import base64
import binascii
import hashlib

from nacl.signing import SigningKey

#: An Ed25519 private key in PKCS#8 DER (RFC 8410) is this prefix and then the 32-byte seed.
PKCS8_ED25519 = bytes.fromhex("302e020100300506032b657004220420")
PEM_BEGIN, PEM_END = b"-----BEGIN PRIVATE KEY-----", b"-----END PRIVATE KEY-----"


class KeyFormatError(ValueError):
    """Not an unencrypted Ed25519 private key in PEM (PKCS#8), the form `swarm credentials` writes."""


def seed_of_pem(pem: bytes) -> bytes:
    """The 32-byte seed of an Ed25519 private key written as PKCS#8 PEM."""
    lines = pem.strip().splitlines()
    if len(lines) < 3 or lines[0].strip() != PEM_BEGIN or lines[-1].strip() != PEM_END:
        raise KeyFormatError("not a PEM private key")
    try:
        der = base64.b64decode(b"".join(line.strip() for line in lines[1:-1]), validate=True)
    except binascii.Error:
        raise KeyFormatError("a PEM private key that is not base64") from None
    if len(der) != len(PKCS8_ED25519) + 32 or not der.startswith(PKCS8_ED25519):
        raise KeyFormatError("not an Ed25519 key")
    return der[len(PKCS8_ED25519):]


def digest(data: bytes) -> bytes:
    """What is signed: SHA-256 of the envelope. Ed25519 hashes its message twice with SHA-512;
    hashing once with SHA-256 first (in hardware here) keeps a large token's signature near a
    small message's."""
    return hashlib.sha256(data).digest()


class EnvelopeSigner:
    """Signs a process's envelopes (what :class:`swarm.net.protocol.Encoder` appends as ``sig``)."""

    def __init__(self, seed: bytes) -> None:
        self._key = SigningKey(seed)

    @classmethod
    def from_pem(cls, pem: bytes) -> "EnvelopeSigner":
        return cls(seed_of_pem(pem))

    def sign(self, data: bytes) -> bytes:
        return self._key.sign(digest(data)).signature

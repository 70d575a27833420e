"""Who may be on a run's bus: a certificate authority and one certificate per process.

Every process of a secured run holds an Ed25519 key and a certificate whose common name is its
role (``world``, ``robot3``, ``recorder``, ``supervisor``, ``router``), issued by the run's CA.
Zenoh's mutual TLS admits only holders of such a certificate, and the router's access control
(:mod:`swarm.net.acl`) grants each common name its own keys. The same key signs every message
the process sends (:class:`swarm.net.signing.EnvelopeSigner`, used by
:class:`swarm.net.protocol.Encoder`), so a recording, which keeps only the certificates, shows who
said what. cryptography (X.509) is imported only where certificates are made or checked: a robot
only reads the paths here and signs with libsodium.

A directory of credentials holds ``ca.pem`` (public), ``ca.key`` (only where certificates are
issued), and ``ROLE.pem`` / ``ROLE.key`` per process. Directories are made 0700 and key files
0600; nothing here puts key material on a command line, in the environment or on the bus.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from typing import TYPE_CHECKING

from swarm.net.signing import EnvelopeSigner, KeyFormatError, digest

if TYPE_CHECKING:  # cryptography is imported where certificates are made or checked, not in a robot
    from cryptography import x509
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

CA_CERT, CA_KEY = "ca.pem", "ca.key"
ROLE = re.compile(r"^(world|supervisor|recorder|router|rogue|viewer|robot\d{1,5})$")
VALID_DAYS = 30


class CredentialError(ValueError):
    """Credentials that are missing, unreadable, or do not belong together; str() is one line."""


def check_role(role: str) -> str:
    if not ROLE.fullmatch(role):
        raise CredentialError(f"role {role!r}: expected world, supervisor, recorder, router, rogue, viewer or robotK")
    return role


def private_dir(path: str | os.PathLike) -> Path:
    """``path`` as a directory only its owner can enter (made if missing)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise CredentialError(f"{p} is not a directory")
    try:
        p.mkdir(mode=0o700, parents=True, exist_ok=True)
        os.chmod(p, 0o700)
    except OSError as e:
        raise CredentialError(f"cannot use {p} for credentials: {e.strerror}") from None
    if not p.is_dir():
        raise CredentialError(f"{p} is not a directory")
    return p


def _write(path: Path, data: bytes, mode: int) -> None:
    """Write ``data`` so that the file never exists with a wider mode than ``mode``."""
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode)
    try:
        os.write(fd, data)
    finally:
        os.close(fd)
    os.chmod(tmp, mode)
    os.replace(tmp, path)


def _read(path: Path, what: str) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise CredentialError(f"no {what} at {path}") from None
    except OSError as e:
        raise CredentialError(f"cannot read {what} {path}: {e.strerror}") from None


def _name(common: str) -> "x509.Name":
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common)])


def _builder(subject: str, issuer: "x509.Name", key: Ed25519PrivateKey) -> "x509.CertificateBuilder":
    """A certificate for ``subject``'s ``key``, valid from a few minutes ago (clocks differ) for
    ``VALID_DAYS``; the caller adds its extensions and signs."""
    import datetime as dt

    from cryptography import x509

    now = dt.datetime.now(dt.timezone.utc)
    return (x509.CertificateBuilder().subject_name(_name(subject)).issuer_name(issuer)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=VALID_DAYS)))


def _key_pem(key: Ed25519PrivateKey) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _load_key(path: Path, what: str, public: object = None) -> Ed25519PrivateKey:
    """The Ed25519 private key at ``path``; with ``public``, it must be that public key's."""
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

    key = serialization.load_pem_private_key(_read(path, what), None)
    if not isinstance(key, Ed25519PrivateKey) or (public is not None and key.public_key() != public):
        raise CredentialError(f"{path} is not the {what}" if public is not None else f"{path} is not an Ed25519 key")
    return key


@dataclass(frozen=True)
class Identity:
    """One process's certificate and private key (PEM)."""

    role: str
    cert_pem: bytes
    key_pem: bytes

    def write(self, directory: str | os.PathLike) -> None:
        d = private_dir(directory)
        _write(d / f"{self.role}.pem", self.cert_pem, 0o644)
        _write(d / f"{self.role}.key", self.key_pem, 0o600)


@dataclass(frozen=True)
class Authority:
    """A certificate authority: signs the certificates of one run (or of a multi-host setup)."""

    cert: x509.Certificate
    key: Ed25519PrivateKey | None  # None: can check, cannot issue

    @classmethod
    def new(cls, name: str = "binswarm run CA") -> "Authority":
        from cryptography import x509
        from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

        key = Ed25519PrivateKey.generate()
        cert = (_builder(name, _name(name), key)
                .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
                .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                             content_commitment=False, key_encipherment=False, data_encipherment=False,
                                             key_agreement=False, encipher_only=False, decipher_only=False),
                               critical=True)
                .sign(key, None))
        return cls(cert, key)

    @classmethod
    def load(cls, directory: str | os.PathLike, need_key: bool = True) -> "Authority":
        d = Path(directory)
        cert = load_cert(_read(d / CA_CERT, "CA certificate"), d / CA_CERT)
        key = _load_key(d / CA_KEY, f"key of {d / CA_CERT}", cert.public_key()) if need_key else None
        return cls(cert, key)

    @property
    def cert_pem(self) -> bytes:
        from cryptography.hazmat.primitives import serialization

        return self.cert.public_bytes(serialization.Encoding.PEM)

    def save(self, directory: str | os.PathLike) -> None:
        d = private_dir(directory)
        _write(d / CA_CERT, self.cert_pem, 0o644)
        if self.key is not None:
            _write(d / CA_KEY, _key_pem(self.key), 0o600)

    def issue(self, role: str, hosts: tuple[str, ...] = ()) -> Identity:
        """A certificate for ``role`` (its common name). ``hosts``: the IP addresses or names a
        listening process (a router) is reached at, which a connecting TLS client checks."""
        if self.key is None:
            raise CredentialError("this CA has no key here: certificates are issued where `swarm credentials init` ran")
        check_role(role)
        import ipaddress

        from cryptography import x509
        from cryptography.hazmat.primitives import serialization
        from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey
        from cryptography.x509.oid import ExtendedKeyUsageOID

        key = Ed25519PrivateKey.generate()
        names: list[x509.GeneralName] = []
        for h in hosts:
            try:
                names.append(x509.IPAddress(ipaddress.ip_address(h)))
            except ValueError:
                names.append(x509.DNSName(h))
        builder = (_builder(role, self.cert.subject, key)
                   .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                   .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.CLIENT_AUTH,
                                                         ExtendedKeyUsageOID.SERVER_AUTH]), critical=False))
        if names:
            builder = builder.add_extension(x509.SubjectAlternativeName(names), critical=False)
        cert = builder.sign(self.key, None)
        return Identity(role, cert.public_bytes(serialization.Encoding.PEM), _key_pem(key))

    def check(self, cert: x509.Certificate, role: str | None = None) -> None:
        """CredentialError unless ``cert`` was issued by this CA (for ``role``, when given)."""
        try:
            cert.verify_directly_issued_by(self.cert)
        except Exception:  # cryptography raises ValueError, TypeError or InvalidSignature
            raise CredentialError(f"the certificate of {common_name(cert)!r} was not issued by this run's CA") from None
        if role is not None and common_name(cert) != role:
            raise CredentialError(f"the certificate is for {common_name(cert)!r}, not {role!r}")


def load_cert(data: bytes, where: object = "certificate") -> "x509.Certificate":
    from cryptography import x509

    try:
        return x509.load_pem_x509_certificate(data)
    except ValueError:
        raise CredentialError(f"{where} is not a PEM certificate") from None


def common_name(cert: "x509.Certificate") -> str:
    from cryptography.x509.oid import NameOID

    names = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(names[0].value) if names else ""


class EnvelopeVerifier:
    """Checks what :class:`swarm.net.signing.EnvelopeSigner` signed, with the public key of a certificate."""

    def __init__(self, key: Ed25519PublicKey) -> None:
        self.key = key

    def verify(self, signature: bytes, data: bytes) -> None:
        """Raises (cryptography's InvalidSignature) unless ``signature`` is over ``data``."""
        self.key.verify(signature, digest(data))


def verifier(cert: "x509.Certificate") -> EnvelopeVerifier:
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PublicKey

    key = cert.public_key()
    if not isinstance(key, Ed25519PublicKey):
        raise CredentialError(f"the certificate of {common_name(cert)!r} is not an Ed25519 one")
    return EnvelopeVerifier(key)


@dataclass(frozen=True)
class Credentials:
    """Where one process finds its credentials: ``DIR/ca.pem``, ``DIR/ROLE.pem``, ``DIR/ROLE.key``."""

    directory: Path
    role: str

    @classmethod
    def of(cls, directory: str | os.PathLike, role: str, check: bool = True) -> "Credentials":
        """The files are there (and with ``check``, belong together: the certificate is the CA's,
        for ``role``, and the key is its), so that a wrong one is one line before any connection.
        A robot skips the check, which needs the x509 machinery (a dozen MB of memory); if its
        connection fails, :func:`swarm.net.transport.diagnose` runs it."""
        creds = cls(Path(directory), check_role(role))
        if not creds.directory.is_dir():
            raise CredentialError(f"credentials directory {creds.directory} does not exist")
        for path, what in ((creds.ca, "CA certificate"), (creds.cert, f"certificate for {role}"),
                           (creds.key, f"key for {role}")):
            if not path.is_file():
                raise CredentialError(f"no {what} at {path}")
        if check:
            creds.check()
        return creds

    def check(self) -> None:
        """CredentialError unless the CA, the certificate and the key belong together."""
        cert = load_cert(_read(self.cert, f"certificate for {self.role}"), self.cert)
        Authority.load(self.directory, need_key=False).check(cert, self.role)
        _load_key(self.key, f"key of {self.cert}", cert.public_key())

    @property
    def ca(self) -> Path:
        return self.directory / CA_CERT

    @property
    def cert(self) -> Path:
        return self.directory / f"{self.role}.pem"

    @property
    def key(self) -> Path:
        return self.directory / f"{self.role}.key"

    def signer(self) -> EnvelopeSigner:
        """What signs this process's envelopes, with its certificate's key."""
        try:
            return EnvelopeSigner.from_pem(_read(self.key, f"key for {self.role}"))
        except KeyFormatError as e:
            raise CredentialError(f"{self.key}: {e}") from None

    def tls(self, listening: bool, connecting: bool = True) -> dict:
        """Zenoh's ``transport.link.tls`` section for this process (file paths, never the keys):
        mutual TLS with this run's CA, on the listening side, the connecting one, or both (a relay
        router)."""
        out: dict = {"root_ca_certificate": str(self.ca), "enable_mtls": True, "verify_name_on_connect": True}
        for side, used in (("listen", listening), ("connect", connecting)):
            if used:
                out[f"{side}_certificate"], out[f"{side}_private_key"] = str(self.cert), str(self.key)
        return out

    def certificates(self) -> dict[str, str]:
        """Every certificate in the directory (role -> PEM), the CA's as "ca": public material."""
        out = {"ca": self.ca.read_text()}
        for p in sorted(self.directory.glob("*.pem")):
            if p.name != CA_CERT and ROLE.fullmatch(p.stem):
                out[p.stem] = p.read_text()
        return out
